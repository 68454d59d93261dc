//! The real CenterNet detector on the real living-room frames, through the whole pipeline
//! built from `params/perception.yaml` (CenterNet + depth-refined box masks + MiniLM).

mod common;

use std::path::{Path, PathBuf};

use perception::{Perceiver, PerceptionParams};

fn data_dir() -> PathBuf {
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/livingroom1");
    assert!(
        d.join("image").is_dir(),
        "test data folder {} is absent: this test needs ../shared/data/livingroom1 beside the repository",
        d.display()
    );
    d
}

fn load_depth_m(path: &Path) -> Option<Vec<f32>> {
    let img = image::open(path).ok()?.into_luma16();
    Some(img.pixels().map(|p| p.0[0] as f32 / 1000.0).collect())
}

#[test]
fn centernet_finds_chair_and_tv_in_livingroom1() {
    common::require_ort();
    common::require_minilm();
    let dir = data_dir();
    let params_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../params/perception.yaml");
    let params = PerceptionParams::from_yaml_file(&params_path).expect("params");
    let perceiver = Perceiver::from_params(params).expect("pipeline from params/perception.yaml");
    let mut frames: Vec<PathBuf> = std::fs::read_dir(dir.join("image"))
        .expect("image dir")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "jpg"))
        .collect();
    frames.sort();
    assert!(frames.len() > 100, "expected ~211 frames, found {}", frames.len());
    let frames: Vec<&PathBuf> = frames.iter().step_by(3).collect();
    let (mut with_chair, mut with_tv) = (0usize, 0usize);
    for f in &frames {
        let rgb = image::open(f).expect("jpg").into_rgb8();
        let (w, h) = rgb.dimensions();
        let depth = load_depth_m(&dir.join("depth").join(f.file_name().unwrap()).with_extension("png"));
        let dets = perceiver.perceive(rgb.as_raw(), w, h, depth.as_deref()).expect("perceive");
        for d in &dets {
            assert_eq!((d.mask.width, d.mask.height), (w, h));
            assert!(d.mask.count() > 0, "{}: empty mask for {}", f.display(), d.label);
            assert!(d.bbox_px[0] >= 0.0 && d.bbox_px[1] >= 0.0 && d.bbox_px[2] <= w as f32 && d.bbox_px[3] <= h as f32);
            // Mask pixels lie inside the box.
            for (i, on) in d.mask.bits.iter().enumerate() {
                if *on {
                    let (x, y) = ((i % w as usize) as f32, (i / w as usize) as f32);
                    assert!(
                        x + 1.0 >= d.bbox_px[0] && x <= d.bbox_px[2] && y + 1.0 >= d.bbox_px[1] && y <= d.bbox_px[3]
                    );
                }
            }
            let t = d.text.as_ref().expect("MiniLM label embedding");
            assert_eq!(t.len(), 384);
        }
        if dets.iter().any(|d| d.label == "chair") {
            with_chair += 1;
        }
        if dets.iter().any(|d| d.label == "tv") {
            with_tv += 1;
        }
    }
    let n = frames.len();
    eprintln!("chair in {with_chair}/{n} frames, tv in {with_tv}/{n}");
    assert!(with_chair * 2 > n, "chair in only {with_chair} of {n} frames");
    assert!(with_tv >= 2, "tv in only {with_tv} of {n} frames");
    assert!(with_tv * 2 < n, "tv in {with_tv} of {n} frames: it is on the wall in only some");
}

/// A writer into a shared buffer, for the log lines of one test.
#[derive(Clone, Default)]
struct LogBuffer(std::sync::Arc<std::sync::Mutex<Vec<u8>>>);

impl std::io::Write for LogBuffer {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.lock().map_err(|_| std::io::Error::other("poisoned"))?.extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[test]
fn cuda_asked_for_on_a_cpu_library_falls_back_to_the_cpu_with_a_warning_and_the_same_boxes() {
    use perception::detector::{CenterNet, Detector};
    use perception::runtime::{provider_available, ExecutionProviderKind, SessionOptions};
    common::require_ort();
    let dir = data_dir();
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/models/centernet");
    let (model, labels) = (models.join("centernet_mobilenetv3_coco80.onnx"), models.join("labels.txt"));
    let cpu = CenterNet::open(&model, &labels, 512, 0.25, SessionOptions::threads(1)).expect("cpu session");
    assert_eq!(cpu.provider(), ExecutionProviderKind::Cpu);
    let cuda_in_library = provider_available(ExecutionProviderKind::Cuda).expect("provider list");
    let logs = LogBuffer::default();
    let writer = logs.clone();
    let subscriber = tracing_subscriber::fmt().with_writer(move || writer.clone()).with_ansi(false).finish();
    let asked = SessionOptions { execution_provider: ExecutionProviderKind::Cuda, ..SessionOptions::threads(1) };
    let gpu = tracing::subscriber::with_default(subscriber, || CenterNet::open(&model, &labels, 512, 0.25, asked))
        .expect("a working session although CUDA was asked for");
    let log = String::from_utf8(logs.0.lock().expect("log").clone()).expect("utf-8 log");
    if cuda_in_library {
        // A GPU build of ONNX Runtime (scripts/fetch_onnxruntime.sh --gpu): CUDA, or the CPU after a
        // failed registration (no GPU), which warns.
        assert!(gpu.provider() == ExecutionProviderKind::Cuda || log.contains("falling back to the CPU"), "{log}");
    } else {
        assert_eq!(gpu.provider(), ExecutionProviderKind::Cpu);
        assert!(
            log.contains("WARN") && log.contains("CUDAExecutionProvider") && log.contains("falling back to the CPU"),
            "{log}"
        );
    }
    for frame in ["00000.jpg", "00060.jpg", "00120.jpg"] {
        let rgb = image::open(dir.join("image").join(frame)).expect("jpg").into_rgb8();
        let a = cpu.detect(&rgb, &[]).expect("cpu detect");
        let b = gpu.detect(&rgb, &[]).expect("fallback detect");
        assert!(!a.is_empty(), "{frame}: CenterNet sees something");
        if gpu.provider() == ExecutionProviderKind::Cpu {
            assert_eq!(a, b, "{frame}: the CPU fallback gives the CPU session's boxes");
        } else {
            assert_eq!(a.len(), b.len(), "{frame}: same boxes on the GPU");
        }
    }
}
