//! The embedding maths every crate shares (fusion's running means, the text query, the tests):
//! unit vectors and cosine similarity, with one rule for zero, non-finite and mismatched input.

/// `v` scaled to unit length; `None` when it is empty, zero or holds a non-finite value.
pub fn unit(v: &[f32]) -> Option<Vec<f32>> {
    if v.is_empty() || v.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let n = v.iter().map(|x| x * x).sum::<f32>().sqrt();
    (n > 1e-12 && n.is_finite()).then(|| v.iter().map(|x| x / n).collect())
}

/// Scales `v` to unit length in place; leaves it unchanged (and returns false) when it is zero
/// or not finite.
pub fn normalise(v: &mut [f32]) -> bool {
    let n = v.iter().map(|x| x * x).sum::<f32>().sqrt();
    let ok = n > 1e-12 && n.is_finite();
    if ok {
        v.iter_mut().for_each(|x| *x /= n);
    }
    ok
}

/// Cosine similarity in -1..=1; `None` when the lengths differ, a vector is empty or zero.
pub fn cosine(a: &[f32], b: &[f32]) -> Option<f32> {
    if a.len() != b.len() || a.is_empty() {
        return None;
    }
    let dot: f32 = a.iter().zip(b).map(|(x, y)| x * y).sum();
    let na: f32 = a.iter().map(|x| x * x).sum::<f32>().sqrt();
    let nb: f32 = b.iter().map(|x| x * x).sum::<f32>().sqrt();
    (na > 0.0 && nb > 0.0).then(|| (dot / (na * nb)).clamp(-1.0, 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_vectors_and_cosines() {
        assert_eq!(unit(&[3.0, 4.0]), Some(vec![0.6, 0.8]));
        assert_eq!(unit(&[0.0, 0.0]), None);
        assert_eq!(unit(&[f32::NAN, 1.0]), None);
        assert_eq!(unit(&[]), None);
        let mut v = [0.0, 2.0];
        assert!(normalise(&mut v) && v == [0.0, 1.0]);
        let mut z = [0.0, 0.0];
        assert!(!normalise(&mut z) && z == [0.0, 0.0]);
        assert_eq!(cosine(&[1.0, 0.0], &[2.0, 0.0]), Some(1.0));
        assert_eq!(cosine(&[1.0, 0.0], &[0.0, 3.0]), Some(0.0));
        assert_eq!(cosine(&[1.0], &[1.0, 0.0]), None);
        assert_eq!(cosine(&[0.0, 0.0], &[1.0, 0.0]), None);
    }
}
