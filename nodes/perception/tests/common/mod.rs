//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// The tiny-model folder.
pub fn models_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests").join("models")
}

/// Panics with a clear message unless ONNX Runtime is where the crate looks for it.
pub fn require_ort() {
    let p = perception::runtime::ort_library_path();
    assert!(
        p.exists(),
        "ONNX Runtime library not found at {} — run `bash scripts/fetch_onnxruntime.sh` or set ORT_DYLIB_PATH",
        p.display()
    );
}

/// Reads a tiny model's `.ref.json`.
pub fn read_ref(name: &str) -> serde_json::Value {
    let p = models_dir().join(format!("{name}.ref.json"));
    let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&text).expect("valid ref json")
}

/// Reads one reference output: (shape, values).
pub fn read_output(reference: &serde_json::Value, key: &str) -> (Vec<usize>, Vec<f32>) {
    let o = &reference["outputs"][key];
    let shape: Vec<usize> =
        o["shape"].as_array().expect("shape").iter().map(|v| v.as_u64().expect("dim") as usize).collect();
    let file = models_dir().join(o["file"].as_str().expect("file"));
    let bytes = std::fs::read(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
    let vals: Vec<f32> = bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    assert_eq!(vals.len(), shape.iter().product::<usize>(), "{key}: size mismatch");
    (shape, vals)
}

/// Max-norm relative error `max|a-b| / max|b|`, treating equal infinities as equal.
pub fn rel_err(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len(), "length mismatch");
    let mut num = 0.0f32;
    let mut den = 0.0f32;
    for (x, y) in a.iter().zip(b) {
        if y.is_infinite() {
            assert_eq!(x, y, "infinite reference value not reproduced");
            continue;
        }
        num = num.max((x - y).abs());
        den = den.max(y.abs());
    }
    num / den.max(1e-12)
}

/// Rows scaled to unit norm.
pub fn normalise_rows(v: &[f32], dim: usize) -> Vec<f32> {
    v.chunks(dim)
        .flat_map(|r| {
            let n = r.iter().map(|x| x * x).sum::<f32>().sqrt();
            r.iter().map(move |x| x / n).collect::<Vec<_>>()
        })
        .collect()
}

/// The export script's input pattern as an array of the given shape.
pub fn pattern4(shape: [usize; 4]) -> ndarray::Array4<f32> {
    let n = shape.iter().product();
    ndarray::Array4::from_shape_vec(shape, perception::preprocess::test_pattern(n)).expect("shape")
}

/// The MiniLM folder, panicking with a clear message when it is absent.
pub fn require_minilm() -> PathBuf {
    let d = perception::text::default_minilm_dir();
    assert!(
        d.join("model.safetensors").is_file(),
        "MiniLM not found in {} — run `bash scripts/fetch_minilm.sh` or set O3DSIM_MINILM_DIR",
        d.display()
    );
    d
}
