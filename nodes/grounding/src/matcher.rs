//! Matching a description ("the couches") to object instances. The built-in [`LabelMatcher`]
//! normalises synonyms and plurals; a text-embedding matcher plugs in through [`Matcher`].

use crate::scene::SceneObject;
use serde::{Deserialize, Serialize};

/// Scores how well a description fits each object; higher is better, in [0, 1].
///
/// The resolver keeps the objects scoring at least [`Matcher::threshold`] and within
/// [`Matcher::margin`] of the best one, so "chair" picks the chairs and not the office chairs
/// when the scene has both.
pub trait Matcher: Send + Sync {
    /// One score per object, same order as `objects`.
    fn scores(&self, description: &str, objects: &[SceneObject]) -> Vec<f32>;
    /// Minimum score of a match.
    fn threshold(&self) -> f32;
    /// Objects scoring within this of the best are all candidates.
    fn margin(&self) -> f32 {
        0.05
    }
}

/// Label matching with synonym and plural normalisation; deterministic and instant.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LabelMatcher {
    /// Minimum score of a match (see [`LabelMatcher::score`] for the scale).
    pub threshold: f32,
    /// Taken off a normalised-equal label that is not the very word used ("door" for
    /// "doors", "sofa" for "couch"): above the margin, the literal label wins when both exist.
    pub variant_penalty: f32,
}

impl Default for LabelMatcher {
    fn default() -> Self {
        LabelMatcher { threshold: 0.5, variant_penalty: 0.08 }
    }
}

impl LabelMatcher {
    /// Score of one description against one label: 1.0 same normalised phrase; 0.9 the label
    /// ends the description ("brown chair" / "chair"); 0.7 the description ends the label
    /// ("chair" / "office chair"); 0.6 same head noun; else 0.
    pub fn score(description: &str, label: &str) -> f32 {
        let d = normalize_phrase(description);
        let l = normalize_phrase(label);
        score_normalized(&d, &l)
    }
}

fn score_normalized(d: &str, l: &str) -> f32 {
    if d.is_empty() || l.is_empty() {
        return 0.0;
    }
    if d == l {
        return 1.0;
    }
    let dw: Vec<&str> = d.split(' ').collect();
    let lw: Vec<&str> = l.split(' ').collect();
    if dw.ends_with(&lw) {
        return 0.9;
    }
    if lw.ends_with(&dw) {
        return 0.7;
    }
    if dw.last() == lw.last() {
        return 0.6;
    }
    0.0
}

impl Matcher for LabelMatcher {
    fn scores(&self, description: &str, objects: &[SceneObject]) -> Vec<f32> {
        let d = normalize_phrase(description);
        let raw = description.trim().to_lowercase();
        objects
            .iter()
            .map(|o| {
                let s = score_normalized(&d, &normalize_phrase(&o.label));
                // The very label ("doors" for "doors") ranks above its plural/synonym variants.
                if s >= 1.0 && o.label.trim().to_lowercase() != raw {
                    s - self.variant_penalty
                } else {
                    s
                }
            })
            .collect()
    }

    fn threshold(&self) -> f32 {
        self.threshold
    }
}

/// Words dropped from a description before matching.
const FILLER: &[&str] = &["the", "a", "an", "this", "that", "these", "those", "one", "some", "any"];

/// Whole-phrase synonyms, after singularisation: (variant, canonical).
const PHRASE_SYNONYMS: &[(&str, &str)] = &[
    ("couch", "sofa"),
    ("settee", "sofa"),
    ("television", "tv"),
    ("telly", "tv"),
    ("tv screen", "tv"),
    ("television set", "tv"),
    ("tv set", "tv"),
    ("refrigerator", "fridge"),
    ("mini refrigerator", "mini fridge"),
    ("trashcan", "trash can"),
    ("trash bin", "trash can"),
    ("garbage can", "trash can"),
    ("garbage bin", "trash can"),
    ("waste bin", "trash can"),
    ("wastebasket", "trash can"),
    ("dustbin", "trash can"),
    ("recycling bin", "trash can"),
    ("night stand", "nightstand"),
    ("bedside table", "nightstand"),
    ("bookcase", "bookshelf"),
    ("book shelf", "bookshelf"),
    ("computer monitor", "monitor"),
    ("computer screen", "monitor"),
    ("cupboard", "cabinet"),
    ("armchair", "armchair"),
    ("arm chair", "armchair"),
    ("sofa chair", "sofa chair"),
    ("ottoman", "ottoman"),
    ("loveseat", "sofa"),
    ("love seat", "sofa"),
    ("lamp shade", "lamp"),
    ("laptop computer", "laptop"),
    ("wc", "toilet"),
    ("rucksack", "backpack"),
];

/// Single-word synonyms inside longer phrases ("leather couch" → "leather sofa").
const WORD_SYNONYMS: &[(&str, &str)] = &[
    ("couch", "sofa"),
    ("television", "tv"),
    ("telly", "tv"),
    ("refrigerator", "fridge"),
    ("trashcan", "trash can"),
    ("cupboard", "cabinet"),
    ("bookcase", "bookshelf"),
    ("nightstand", "nightstand"),
];

/// Lower-case, strip punctuation and determiners, singularise each word and map synonyms:
/// "The Couches" → "sofa", "kitchen cabinets" → "kitchen cabinet", "TV" → "tv".
pub fn normalize_phrase(text: &str) -> String {
    let lowered: String = text
        .chars()
        .map(|c| {
            if c.is_alphanumeric() {
                c.to_ascii_lowercase()
            } else if c == '\'' {
                '\0'
            } else {
                ' '
            }
        })
        .filter(|c| *c != '\0')
        .collect();
    let words: Vec<String> = lowered.split_whitespace().filter(|w| !FILLER.contains(w)).map(singularize).collect();
    let mut phrase = words.join(" ");
    if let Some((_, canon)) = PHRASE_SYNONYMS.iter().find(|(v, _)| *v == phrase) {
        phrase = (*canon).to_string();
    } else if words.len() > 1 {
        phrase = words
            .iter()
            .map(|w| {
                WORD_SYNONYMS.iter().find(|(v, _)| v == w).map(|(_, c)| (*c).to_string()).unwrap_or_else(|| w.clone())
            })
            .collect::<Vec<_>>()
            .join(" ");
        // A two-word synonym at the end ("white trash bin" → "white trash can").
        for (variant, canon) in PHRASE_SYNONYMS {
            if variant.contains(' ') && phrase.ends_with(&format!(" {variant}")) {
                let keep = phrase.len() - variant.len();
                phrase = format!("{}{}", &phrase[..keep], canon);
                break;
            }
        }
    }
    phrase
}

/// English plural → singular for the nouns of indoor scenes ("shelves", "boxes", "couches").
pub fn singularize(word: &str) -> String {
    const KEEP: &[&str] = &[
        "glass", "grass", "class", "bus", "cactus", "lens", "series", "clothes", "pants", "stairs", "blinds",
        "scissors", "dress", "chess", "mattress", "canvas", "this", "is", "was", "has", "its", "his", "as", "us",
        "across",
    ];
    const IRREGULAR: &[(&str, &str)] = &[
        ("shelves", "shelf"),
        ("knives", "knife"),
        ("leaves", "leaf"),
        ("people", "person"),
        ("feet", "foot"),
        ("children", "child"),
        ("mice", "mouse"),
    ];
    if word.len() <= 3 || KEEP.contains(&word) {
        return word.to_string();
    }
    if let Some((_, s)) = IRREGULAR.iter().find(|(p, _)| *p == word) {
        return (*s).to_string();
    }
    // Compounds of an irregular plural: "bookshelves" → "bookshelf".
    if let Some((p, s)) = IRREGULAR.iter().find(|(p, _)| word.ends_with(p)) {
        return format!("{}{}", &word[..word.len() - p.len()], s);
    }
    if let Some(stem) = word.strip_suffix("ies") {
        return format!("{stem}y");
    }
    for suffix in ["ches", "shes", "xes", "zes", "sses"] {
        if word.ends_with(suffix) {
            return word[..word.len() - 2].to_string();
        }
    }
    if word.ends_with("ss") || word.ends_with("us") || word.ends_with("is") {
        return word.to_string();
    }
    match word.strip_suffix('s') {
        Some(stem) => stem.to_string(),
        None => word.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn synonyms_and_plurals() {
        assert_eq!(normalize_phrase("The Couches"), "sofa");
        assert_eq!(normalize_phrase("television"), "tv");
        assert_eq!(normalize_phrase("the telly"), "tv");
        assert_eq!(normalize_phrase("TV"), "tv");
        assert_eq!(normalize_phrase("refrigerator"), "fridge");
        assert_eq!(normalize_phrase("kitchen cabinets"), "kitchen cabinet");
        assert_eq!(normalize_phrase("shelves"), "shelf");
        assert_eq!(normalize_phrase("boxes"), "box");
        assert_eq!(normalize_phrase("leather couch"), "leather sofa");
        assert_eq!(normalize_phrase("white trash bin"), "white trash can");
        assert_eq!(normalize_phrase("glass"), "glass");
    }

    #[test]
    fn score_tiers() {
        assert_eq!(LabelMatcher::score("couch", "sofa"), 1.0);
        assert_eq!(LabelMatcher::score("brown chair", "chair"), 0.9);
        assert_eq!(LabelMatcher::score("chair", "office chair"), 0.7);
        assert_eq!(LabelMatcher::score("brown chair", "office chair"), 0.6);
        assert_eq!(LabelMatcher::score("unicorn", "chair"), 0.0);
    }
}
