//! Places and room parts ("the kitchen", "the corner of the room", "the ceiling"): queries whose
//! head noun names where things are, not a thing.
//!
//! Embedding similarity cannot tell them from furniture: all-MiniLM-L6-v2 puts "the kitchen" at
//! cosine 0.56 of "cabinet" and "the room" near "nightstand", above any threshold that still
//! lets "something to sit on" reach "chair" (docs/grounding_calibration.md). So a query whose
//! head noun is one of [`PLACE_NOUNS`] is compared only with instances whose label has the same
//! head noun (a map with a "wall" or "shower wall" instance answers "the wall"); it never
//! matches a furniture instance by similarity.

/// Head nouns of places and room parts: rooms, parts of a room's shell, and generic place words.
///
/// Deliberately absent: words that are also furniture or fixtures in the label sets (`closet`,
/// `toilet`, `stairs`, `window`, `door`, `counter`, `bar`), which keep their embedding match.
pub const PLACE_NOUNS: &[&str] = &[
    // Rooms and parts of a home.
    "room",
    "kitchen",
    "kitchenette",
    "bathroom",
    "restroom",
    "washroom",
    "bedroom",
    "hallway",
    "hall",
    "corridor",
    "lobby",
    "foyer",
    "entryway",
    "entrance",
    "exit",
    "doorway",
    "office",
    "garage",
    "basement",
    "cellar",
    "attic",
    "balcony",
    "porch",
    "patio",
    "terrace",
    "pantry",
    "lounge",
    "den",
    "nursery",
    "studio",
    "landing",
    "stairwell",
    "house",
    "home",
    "apartment",
    "flat",
    "building",
    "garden",
    "yard",
    // The room's shell.
    "wall",
    "floor",
    "ceiling",
    "ground",
    "roof",
    // Generic places in a room.
    "corner",
    "middle",
    "center",
    "centre",
    "side",
    "end",
    "edge",
    "area",
    "space",
    "place",
    "spot",
    "location",
    "position",
    "zone",
    "region",
    "interior",
    "inside",
    "outside",
];

/// Words that end a head noun phrase: prepositions and relative pronouns ("the corner *of* the
/// room" has head "corner", "the wall *behind* the sofa" has head "wall").
const PHRASE_BREAKS: &[&str] = &[
    "of", "in", "on", "at", "by", "near", "next", "behind", "beside", "besides", "between", "under", "below", "above",
    "over", "with", "without", "from", "to", "toward", "towards", "into", "onto", "across", "along", "around",
    "inside", "outside", "opposite", "that", "which", "who", "where", "closest", "nearest", "farthest", "furthest",
    "left", "right", "for",
];

/// Determiners and politeness words dropped before finding the head noun.
const SKIP: &[&str] = &["the", "a", "an", "this", "that", "these", "those", "my", "our", "your", "its", "please"];

/// English plural to singular for the place nouns ("corners" → "corner", "hallways" → "hallway").
fn singular(word: &str) -> &str {
    if PLACE_NOUNS.contains(&word) {
        return word;
    }
    for suffix in ["es", "s"] {
        if let Some(stem) = word.strip_suffix(suffix) {
            if PLACE_NOUNS.contains(&stem) {
                return stem;
            }
        }
    }
    word
}

/// The head noun of a noun phrase, lower case and singular for place nouns: the last word before
/// the first preposition or relative pronoun, after determiners are dropped ("the living room" →
/// "room", "kitchen cabinets" → "cabinets", "the corner of the room" → "corner"). `None` for a
/// phrase without words.
pub fn head_noun(phrase: &str) -> Option<String> {
    let lower = phrase.to_lowercase();
    let words: Vec<&str> = lower
        .split(|c: char| !(c.is_alphanumeric() || c == '\''))
        .map(|w| w.trim_end_matches("'s").trim_matches('\''))
        .filter(|w| !w.is_empty() && !SKIP.contains(w))
        .collect();
    // "inside"/"outside" alone are places; after a noun they break the phrase.
    let end = words.iter().skip(1).position(|w| PHRASE_BREAKS.contains(w)).map_or(words.len(), |p| p + 1);
    words[..end].last().map(|w| singular(w).to_string())
}

/// The place noun heading `phrase`, if its head noun is one of [`PLACE_NOUNS`] ("the kitchen" →
/// `Some("kitchen")`, "the kitchen cabinet" → `None`).
pub fn place_head(phrase: &str) -> Option<&'static str> {
    let head = head_noun(phrase)?;
    PLACE_NOUNS.iter().copied().find(|p| *p == head)
}

/// Whether an instance labelled `label` may answer a query headed by the place noun `place`: its
/// label's head noun is that place ("wall" and "shower wall" for "wall", not "floor lamp" for
/// "floor").
pub fn label_is_place(label: &str, place: &str) -> bool {
    head_noun(label).is_some_and(|h| h == place)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heads() {
        assert_eq!(head_noun("the living room").as_deref(), Some("room"));
        assert_eq!(head_noun("Kitchen cabinets").as_deref(), Some("cabinets"));
        assert_eq!(head_noun("the corner of the room").as_deref(), Some("corner"));
        assert_eq!(head_noun("the room's far corner").as_deref(), Some("corner"));
        assert_eq!(head_noun("the wall behind the sofa").as_deref(), Some("wall"));
        assert_eq!(head_noun("the corners").as_deref(), Some("corner"));
        assert_eq!(head_noun("  the  "), None);
        assert_eq!(place_head("the kitchen"), Some("kitchen"));
        assert_eq!(place_head("the CEILING"), Some("ceiling"));
        assert_eq!(place_head("the floor lamp"), None);
        assert_eq!(place_head("kitchen counter"), None);
        assert_eq!(place_head("the bathroom door"), None);
        assert_eq!(place_head("the chair in the kitchen"), None);
        assert_eq!(place_head("outside"), Some("outside"));
        assert!(label_is_place("shower wall", "wall"));
        assert!(label_is_place("Walls", "wall"));
        assert!(!label_is_place("floor lamp", "floor"));
        assert!(!label_is_place("kitchen cabinet", "kitchen"));
    }
}
