//! Calibration of the text space's "no match" threshold with the real all-MiniLM-L6-v2 model
//! (`O3DSIM_MINILM_DIR`): every phrase of `tests/data/calibration.tsv` is ranked against its
//! label set (instance embedding = MiniLM of the label, as the map builder stores it), and for a
//! sweep of thresholds the test prints the false-match rate on negatives (places / room parts,
//! absent objects) and the miss rate on positives (synonyms, paraphrases: a miss is no match or
//! a wrong label), with and without the place rule, for the tuning and the held-back rows.
//! Then it asserts the default's rates through `clip_query::query`.
//! Run: `cargo test --workspace --exclude o3dsim_fuzz --test calibration -- --nocapture`.
//! Only the MiniLM text space is calibrated here: no CLIP text weights are available.

#![cfg(feature = "node")]

#[path = "common/calibration_set.rs"]
mod calibration_set;

use std::collections::HashMap;

use calibration_set::{labels, rows, Row, Split};
use clip_query::{Candidate, EmbeddingSpace, Encoder, QueryParams, TextEmbedder};

/// One row's full ranking (threshold 0, every label kept), with and without the place rule.
struct Ranked {
    /// (label, similarity, score) best score first, place rule off.
    open: Vec<(String, f32, f32)>,
    /// The same with the place rule on (only labels headed by the place, for a place query).
    guarded: Vec<(String, f32, f32)>,
}

/// The label chosen at threshold `t` (as `clip_query::finish` chooses: the first entry in score
/// order whose similarity passes), or `None` when nothing passes.
fn chosen(ranked: &[(String, f32, f32)], t: f32) -> Option<&str> {
    ranked.iter().find(|(_, s, _)| *s >= t).map(|(l, _, _)| l.as_str())
}

/// Whether `row` is answered wrongly with `pick`: a negative that matched, or a positive that
/// did not match one of its labels.
fn wrong(row: &Row, pick: Option<&str>) -> bool {
    match pick {
        None => !row.is_negative(),
        Some(l) => !row.expected.iter().any(|e| e == l),
    }
}

#[derive(Default, Clone, Copy)]
struct Rates {
    places: (usize, usize),
    absent: (usize, usize),
    positives: (usize, usize),
}

impl Rates {
    fn add(&mut self, row: &Row, bad: bool) {
        let slot = match row.kind.as_str() {
            "place" if row.is_negative() => &mut self.places,
            "absent" => &mut self.absent,
            _ if row.is_negative() => &mut self.absent,
            _ => &mut self.positives,
        };
        slot.0 += bad as usize;
        slot.1 += 1;
    }
    fn pct(v: (usize, usize)) -> f64 {
        if v.1 == 0 {
            0.0
        } else {
            100.0 * v.0 as f64 / v.1 as f64
        }
    }
    fn negatives(&self) -> (usize, usize) {
        (self.places.0 + self.absent.0, self.places.1 + self.absent.1)
    }
}

fn rates(rows: &[Row], ranked: &[Ranked], split: Split, guard: bool, t: f32) -> Rates {
    let mut r = Rates::default();
    for (row, rk) in rows.iter().zip(ranked) {
        if row.split == split {
            r.add(row, wrong(row, chosen(if guard { &rk.guarded } else { &rk.open }, t)));
        }
    }
    r
}

#[test]
fn minilm_no_match_threshold() {
    let dir = perception::text::default_minilm_dir();
    let minilm = perception::text::MiniLmEncoder::open(&dir).unwrap_or_else(|e| {
        panic!(
            "MiniLM not usable in {} ({e}): run `bash scripts/fetch_minilm.sh` or set O3DSIM_MINILM_DIR",
            dir.display()
        )
    });
    let encoder = Encoder(Box::new(minilm));
    let rows = rows();
    assert!(rows.len() >= 200, "calibration set too small: {}", rows.len());

    // Label embeddings per label set; phrase embeddings in one batch.
    let mut sets: HashMap<String, (Vec<String>, Vec<Vec<f32>>)> = HashMap::new();
    for row in &rows {
        if !sets.contains_key(&row.label_set) {
            let l = labels(&row.label_set);
            for e in &row.expected {
                assert!(l.contains(e), "'{}': expected label '{e}' is not in the {} set", row.phrase, row.label_set);
            }
            let texts: Vec<&str> = l.iter().map(String::as_str).collect();
            let emb = encoder.embed_texts(&texts).expect("embed labels");
            sets.insert(row.label_set.clone(), (l, emb));
        }
        let l = &sets[&row.label_set].0;
        for e in &row.expected {
            assert!(l.contains(e), "'{}': expected label '{e}' is not in the {} set", row.phrase, row.label_set);
        }
        if row.is_negative() && row.kind == "absent" {
            let norm = row.phrase.trim_start_matches("the ").trim_start_matches("a ").trim_start_matches("an ");
            assert!(!l.iter().any(|x| x == norm), "absent object '{}' is a label of {}", row.phrase, row.label_set);
        }
    }
    let phrases: Vec<&str> = rows.iter().map(|r| r.phrase.as_str()).collect();
    let q = encoder.embed_texts(&phrases).expect("embed phrases");

    let full = |guard: bool| QueryParams {
        text_threshold: 0.0,
        max_results: 0,
        places_by_label_only: guard,
        ..QueryParams::default()
    };
    let ranked: Vec<Ranked> = rows
        .iter()
        .zip(&q)
        .map(|(row, qe)| {
            let (l, e) = &sets[&row.label_set];
            let cands: Vec<Candidate<'_>> = l
                .iter()
                .zip(e)
                .enumerate()
                .map(|(i, (l, e))| Candidate { id: i as u32, label: l, embedding: Some(e) })
                .collect();
            let list = |guard: bool| {
                clip_query::rank(&row.phrase, qe, EmbeddingSpace::Text, &cands, &full(guard))
                    .expect("rank")
                    .ranked
                    .into_iter()
                    .map(|r| (r.label, r.similarity, r.score))
                    .collect()
            };
            Ranked { open: list(false), guarded: list(true) }
        })
        .collect();

    // The sweep.
    println!(
        "MiniLM (all-MiniLM-L6-v2) text space, {} rows; wrong = negative matched / positive not matched to its label",
        rows.len()
    );
    println!("thr   | rule  | tune: place FM  absent FM  all-neg FM  pos miss | held: place FM  absent FM  all-neg FM  pos miss");
    // Hundredths as integers over 100, so 0.57 here is the same f32 as the literal 0.57.
    let thresholds: Vec<f32> = (45..=75).map(|k| k as f32 / 100.0).collect();
    for &t in &thresholds {
        for guard in [false, true] {
            let a = rates(&rows, &ranked, Split::Tune, guard, t);
            let b = rates(&rows, &ranked, Split::Held, guard, t);
            println!(
                "{t:.3} | {} | {:>12.1}% {:>9.1}% {:>10.1}% {:>8.1}% | {:>12.1}% {:>9.1}% {:>10.1}% {:>8.1}%",
                if guard { "place" } else { "none " },
                Rates::pct(a.places),
                Rates::pct(a.absent),
                Rates::pct(a.negatives()),
                Rates::pct(a.positives),
                Rates::pct(b.places),
                Rates::pct(b.absent),
                Rates::pct(b.negatives()),
                Rates::pct(b.positives),
            );
        }
    }
    // The tuning rows' choice: fewest wrong answers (false matches + misses) with the place rule,
    // ties toward the higher threshold (a false match drives the robot to the wrong thing, a
    // miss makes it say so and ask).
    let wrong_count = |t: f32| {
        let r = rates(&rows, &ranked, Split::Tune, true, t);
        r.negatives().0 + r.positives.0
    };
    let best =
        thresholds.iter().copied().fold(thresholds[0], |b, t| if wrong_count(t) <= wrong_count(b) { t } else { b });
    println!(
        "tuning rows' choice: {best:.2} ({} wrong of {})",
        wrong_count(best),
        rows.iter().filter(|r| r.split == Split::Tune).count()
    );
    // Counts behind the rates (places include the referit rows that must match "wall"/"floor"/"ceiling").
    let a = rates(&rows, &ranked, Split::Tune, true, 0.5);
    let b = rates(&rows, &ranked, Split::Held, true, 0.5);
    println!(
        "rows: tune {} place negatives, {} absent, {} positives; held {} / {} / {}",
        a.places.1, a.absent.1, a.positives.1, b.places.1, b.absent.1, b.positives.1
    );

    // The default, through the real query() path (encoder included).
    let params = QueryParams::default();
    let t = params.text_threshold;
    println!("\ndefault text_threshold {t:.3}, place rule {}: rows answered wrongly", params.places_by_label_only);
    let mut by_split: HashMap<Split, Rates> = HashMap::new();
    let mut place_fm = Vec::new();
    for (row, rk) in rows.iter().zip(&ranked) {
        let (l, e) = &sets[&row.label_set];
        let cands: Vec<Candidate<'_>> = l
            .iter()
            .zip(e)
            .enumerate()
            .map(|(i, (l, e))| Candidate { id: i as u32, label: l, embedding: Some(e) })
            .collect();
        let o = clip_query::query(&row.phrase, EmbeddingSpace::Text, &encoder, &cands, &params).expect("query");
        let pick = o.best().map(|b| b.label.as_str());
        assert_eq!(pick, chosen(&rk.guarded, t), "'{}': query() and the sweep disagree", row.phrase);
        let bad = wrong(row, pick);
        by_split.entry(row.split).or_default().add(row, bad);
        if bad {
            let top = rk.open.first().map(|(l, s, _)| format!("{l} {s:.4}")).unwrap_or_default();
            println!(
                "  {:?} {} {:<10} '{}' -> {} (want {}; best by similarity alone: {top})",
                row.split,
                row.label_set,
                row.kind,
                row.phrase,
                pick.unwrap_or("no match"),
                if row.is_negative() { "no match".to_string() } else { row.expected.join("|") },
            );
            if row.kind == "place" {
                place_fm.push(row.phrase.clone());
            }
        }
    }

    // Places and room parts never match furniture, in either half.
    assert!(place_fm.is_empty(), "place phrases answered wrongly at the default: {place_fm:?}");
    // Floors a little looser than measured (docs/grounding_calibration.md): the default must keep
    // both error kinds low on the tuning rows and on the held-back rows.
    let mut per_set: Vec<(String, Split, Rates)> = Vec::new();
    for (row, rk) in rows.iter().zip(&ranked) {
        let k = match per_set.iter().position(|(s, sp, _)| *s == row.label_set && *sp == row.split) {
            Some(k) => k,
            None => {
                per_set.push((row.label_set.clone(), row.split, Rates::default()));
                per_set.len() - 1
            }
        };
        per_set[k].2.add(row, wrong(row, chosen(&rk.guarded, t)));
    }
    per_set.sort_by(|a, b| (&a.0, a.1).cmp(&(&b.0, b.1)));
    for (set, split, r) in &per_set {
        println!(
            "  {set:<8} {split:?}: place FM {}/{}, absent FM {}/{}, positives missed {}/{}",
            r.places.0, r.places.1, r.absent.0, r.absent.1, r.positives.0, r.positives.1
        );
    }
    let mut by_split: Vec<(Split, Rates)> = by_split.into_iter().collect();
    by_split.sort_by_key(|(s, _)| *s);
    for (split, r) in &by_split {
        let (neg, pos) = (Rates::pct(r.negatives()), Rates::pct(r.positives));
        println!("{split:?}: negatives falsely matched {neg:.1}%, positives missed {pos:.1}%");
        assert!(neg <= 8.0, "{split:?}: false-match rate on negatives {neg:.1}% > 8%");
        assert!(pos <= 20.0, "{split:?}: miss rate on positives {pos:.1}% > 20%");
    }
    // Without the place rule, no threshold that keeps the positives would reject the places:
    // the rule is what makes "the kitchen" an honest "no match".
    let open = rates(&rows, &ranked, Split::Tune, false, t);
    assert!(open.places.0 > 0, "the place rule no longer matters at {t}: revisit docs/grounding_calibration.md");
}
