//! The clutter layout style: what issue 15 asks of it, checked over many seeds.

use synth::layout::{generate_layout, LayoutStyle};

#[test]
fn standard_style_is_the_default_layout() {
    for seed in [1, 2, 7] {
        assert_eq!(LayoutStyle::Standard.generate(seed), generate_layout(seed));
        assert_eq!(synth::SynthConfig::default().layout, LayoutStyle::Standard);
    }
}

#[test]
fn clutter_dining_sets_have_four_to_eight_chairs_pushed_in_close() {
    for seed in 0..40 {
        let a = LayoutStyle::Clutter.generate(seed);
        assert_eq!(a, LayoutStyle::Clutter.generate(seed), "seed {seed} not deterministic");
        let table = a.objects.iter().find(|o| o.label == "table").expect("a dining table");
        let (tlo, thi) = a.object_aabb_m(table);
        // Dining chairs: those whose box overlaps the table's in the floor plane.
        let chairs: Vec<_> = a
            .objects
            .iter()
            .filter(|o| o.label == "chair")
            .map(|o| a.object_aabb_m(o))
            .filter(|(lo, hi)| lo[0] < thi[0] && hi[0] > tlo[0] && lo[1] < thi[1] && hi[1] > tlo[1])
            .collect();
        assert!((4..=8).contains(&chairs.len()), "seed {seed}: {} dining chairs", chairs.len());
        // Each chair along a long side has a neighbour whose box is about 10 cm away at most (seats
        // 1–9 cm apart by construction; the boxes move by up to 2 cm with the chairs' x and yaw
        // jitter).
        let ty = 0.5 * (tlo[1] + thi[1]);
        for (i, (lo, hi)) in chairs.iter().enumerate() {
            if (0.5 * (lo[1] + hi[1]) - ty).abs() < 0.2 {
                continue; // a chair at a table end
            }
            let nearest = chairs
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, (l, h))| {
                    let gx = (l[0] - hi[0]).max(lo[0] - h[0]).max(0.0);
                    let gy = (l[1] - hi[1]).max(lo[1] - h[1]).max(0.0);
                    gx.hypot(gy)
                })
                .fold(f64::INFINITY, f64::min);
            assert!(nearest < 0.12, "seed {seed}: chair {i} is {nearest:.3} m from its nearest neighbour");
        }
        for label in ["sofa", "desk", "shelf", "tv"] {
            assert!(a.objects.iter().any(|o| o.label == label), "seed {seed}: no {label}");
        }
    }
}
