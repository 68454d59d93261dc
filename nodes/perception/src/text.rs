//! Text encoders: the CLIP text tower (ONNX + CLIP BPE) and the all-MiniLM-L6-v2 sentence
//! encoder (candle BERT over safetensors), behind one [`TextEncoder`] trait that the query
//! side (clip_query) also uses.

use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor as CTensor};
use candle_nn::VarBuilder;
use candle_transformers::models::bert::{BertModel, Config as BertConfig};
use ndarray::Array2;
use unicode_normalization::UnicodeNormalization;

use crate::error::{PerceptionError, Result};
use crate::preprocess::l2_normalise;
use crate::runtime::{take, InputArray, OrtModel, PortSpec, SessionOptions};

/// Turns strings into L2-normalised embeddings of one embedding space.
pub trait TextEncoder: Send + Sync {
    /// Embeds each text; every returned vector has unit L2 norm.
    fn embed(&self, texts: &[&str]) -> Result<Vec<Vec<f32>>>;
    /// Name of the embedding space ("clip", "minilm"): vectors of different spaces must not
    /// be compared.
    fn space(&self) -> &str;
}

/// A shared encoder is an encoder: one loaded model serves every map version a node follows.
impl<T: TextEncoder + ?Sized> TextEncoder for std::sync::Arc<T> {
    fn embed(&self, texts: &[&str]) -> Result<Vec<Vec<f32>>> {
        (**self).embed(texts)
    }
    fn space(&self) -> &str {
        (**self).space()
    }
}

/// A boxed encoder is an encoder (the pipeline holds its configured one as `Box<dyn _>`).
impl<T: TextEncoder + ?Sized> TextEncoder for Box<T> {
    fn embed(&self, texts: &[&str]) -> Result<Vec<Vec<f32>>> {
        (**self).embed(texts)
    }
    fn space(&self) -> &str {
        (**self).space()
    }
}

/// An encoder that embeds each distinct text once: map building asks for the same few labels
/// every frame (MiniLM took ~25 ms of a ground-truth frame re-embedding them), a node for the
/// same phrases again and again. At most `max_entries` texts are kept; past that the cache
/// starts over (the label set of a map is far smaller).
pub struct CachedTextEncoder<T> {
    inner: T,
    cache: std::sync::Mutex<std::collections::HashMap<String, Vec<f32>>>,
    max_entries: usize,
}

impl<T: TextEncoder> CachedTextEncoder<T> {
    /// Default bound on the number of cached texts.
    pub const DEFAULT_MAX_ENTRIES: usize = 4096;

    /// Wraps `inner` with a cache of at most [`Self::DEFAULT_MAX_ENTRIES`] texts.
    pub fn new(inner: T) -> Self {
        Self::with_capacity(inner, Self::DEFAULT_MAX_ENTRIES)
    }

    /// Wraps `inner` with a cache of at most `max_entries` texts (at least 1).
    pub fn with_capacity(inner: T, max_entries: usize) -> Self {
        Self { inner, cache: std::sync::Mutex::new(std::collections::HashMap::new()), max_entries: max_entries.max(1) }
    }

    /// The wrapped encoder.
    pub fn inner(&self) -> &T {
        &self.inner
    }

    /// Number of texts cached now.
    pub fn cached(&self) -> usize {
        self.cache.lock().map_or(0, |c| c.len())
    }
}

impl<T: TextEncoder> TextEncoder for CachedTextEncoder<T> {
    fn embed(&self, texts: &[&str]) -> Result<Vec<Vec<f32>>> {
        // A poisoned lock only means another thread panicked mid-insert: the map is still whole.
        let mut cache = self.cache.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        let mut missing: Vec<&str> = texts.iter().copied().filter(|t| !cache.contains_key(*t)).collect();
        missing.sort_unstable();
        missing.dedup();
        let mut fresh: std::collections::HashMap<&str, Vec<f32>> = std::collections::HashMap::new();
        if !missing.is_empty() {
            let vecs = self.inner.embed(&missing)?;
            if vecs.len() != missing.len() {
                return Err(PerceptionError::BadInput(format!(
                    "text encoder returned {} embeddings for {} texts",
                    vecs.len(),
                    missing.len()
                )));
            }
            if cache.len() + missing.len() > self.max_entries {
                cache.clear();
            }
            for (t, v) in missing.iter().zip(vecs) {
                if cache.len() < self.max_entries {
                    cache.insert((*t).to_string(), v.clone());
                }
                fresh.insert(t, v);
            }
        }
        Ok(texts.iter().map(|t| fresh.get(t).or_else(|| cache.get(*t)).cloned().unwrap_or_default()).collect())
    }
    fn space(&self) -> &str {
        self.inner.space()
    }
}

/// CLIP's byte-level BPE tokenizer (OpenAI vocabulary), matching transformers'
/// `CLIPTokenizer`: NFC, whitespace collapsed, lower case, `<|startoftext|>` ... `<|endoftext|>`.
pub struct ClipTokenizer {
    inner: instant_clip_tokenizer::Tokenizer,
}

impl std::fmt::Debug for ClipTokenizer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ClipTokenizer")
    }
}

impl Default for ClipTokenizer {
    fn default() -> Self {
        Self::new()
    }
}

const CLIP_SOT: &str = "<|startoftext|>";
const CLIP_EOT: &str = "<|endoftext|>";

impl ClipTokenizer {
    /// Builds the tokenizer from the vocabulary bundled with `instant-clip-tokenizer`.
    pub fn new() -> Self {
        Self { inner: instant_clip_tokenizer::Tokenizer::new() }
    }

    /// Id of `<|startoftext|>` (49406).
    pub fn start_id(&self) -> u32 {
        u32::from(self.inner.start_of_text().to_u16())
    }

    /// Id of `<|endoftext|>` (49407).
    pub fn end_id(&self) -> u32 {
        u32::from(self.inner.end_of_text().to_u16())
    }

    /// Token ids of `text` framed by start and end tokens, without padding or truncation.
    /// Literal `<|startoftext|>` / `<|endoftext|>` in the text map to their special ids.
    pub fn encode(&self, text: &str) -> Vec<u32> {
        let mut ids = vec![self.start_id()];
        let mut rest = text;
        while let Some((pos, len, id)) = self.next_special(rest) {
            self.encode_plain(&rest[..pos], &mut ids);
            ids.push(id);
            rest = &rest[pos + len..];
        }
        self.encode_plain(rest, &mut ids);
        ids.push(self.end_id());
        ids
    }

    fn next_special(&self, text: &str) -> Option<(usize, usize, u32)> {
        [(CLIP_SOT, self.start_id()), (CLIP_EOT, self.end_id())]
            .iter()
            .filter_map(|(pat, id)| text.find(pat).map(|pos| (pos, pat.len(), *id)))
            .min_by_key(|(pos, _, _)| *pos)
    }

    fn encode_plain(&self, text: &str, ids: &mut Vec<u32>) {
        let normalised: String = text.nfc().collect();
        let collapsed = normalised.split_whitespace().collect::<Vec<_>>().join(" ");
        let mut tokens = Vec::new();
        self.inner.encode(&collapsed, &mut tokens);
        ids.extend(tokens.into_iter().map(|t| u32::from(t.to_u16())));
    }

    /// Ids padded with 0 (and an attention mask) to `context_length`; over-long texts are cut
    /// and keep the end token last, as CLIP's `tokenize(truncate=True)` does.
    pub fn encode_padded(&self, text: &str, context_length: usize) -> (Vec<i64>, Vec<i64>) {
        let mut ids = self.encode(text);
        if ids.len() > context_length && context_length > 0 {
            ids.truncate(context_length);
            if let Some(last) = ids.last_mut() {
                *last = self.end_id();
            }
        }
        let mut padded = vec![0i64; context_length];
        let mut mask = vec![0i64; context_length];
        for (i, id) in ids.iter().enumerate().take(context_length) {
            padded[i] = i64::from(*id);
            mask[i] = 1;
        }
        (padded, mask)
    }
}

/// The CLIP text tower as exported by transformers (`input_ids` [+ `attention_mask`] →
/// `text_embeds`), fed by [`ClipTokenizer`].
#[derive(Debug)]
pub struct ClipTextEncoder {
    model: OrtModel,
    tokenizer: ClipTokenizer,
    context_length: usize,
}

impl ClipTextEncoder {
    /// Opens the ONNX text tower; `context_length` is CLIP's 77 unless the export is fixed to
    /// another length (then the export's length wins).
    pub fn open(path: &Path, context_length: usize, session: impl Into<SessionOptions> + Copy) -> Result<Self> {
        let model = OrtModel::open(
            "clip_text",
            path,
            &[PortSpec::new("input_ids", 2)],
            &[PortSpec::new("text_embeds", 2)],
            session,
        )?;
        let declared = model.input_shape("input_ids").and_then(|s| s.get(1).copied()).unwrap_or(-1);
        let context_length = if declared > 0 { declared as usize } else { context_length.max(2) };
        Ok(Self { model, tokenizer: ClipTokenizer::new(), context_length })
    }

    /// Runs the tower on already tokenised, padded ids (`[N, context_length]`).
    pub fn embed_ids(&self, ids: Array2<i64>, mask: Array2<i64>) -> Result<Vec<Vec<f32>>> {
        let mut inputs = vec![("input_ids", InputArray::I64(ids.into_dyn()))];
        if self.model.has_input("attention_mask") {
            inputs.push(("attention_mask", InputArray::I64(mask.into_dyn())));
        }
        let mut out = self.model.run(inputs, &["text_embeds"])?;
        let emb = take(&mut out, &self.model, "text_embeds")?;
        let emb =
            emb.into_dimensionality::<ndarray::Ix2>().map_err(|e| self.model.mismatch(format!("text_embeds: {e}")))?;
        Ok(emb
            .outer_iter()
            .map(|row| {
                let mut v = row.to_vec();
                l2_normalise(&mut v);
                v
            })
            .collect())
    }
}

impl TextEncoder for ClipTextEncoder {
    fn embed(&self, texts: &[&str]) -> Result<Vec<Vec<f32>>> {
        if texts.is_empty() {
            return Ok(Vec::new());
        }
        let n = texts.len();
        let l = self.context_length;
        let mut ids = Array2::<i64>::zeros((n, l));
        let mut mask = Array2::<i64>::zeros((n, l));
        for (r, t) in texts.iter().enumerate() {
            let (i, m) = self.tokenizer.encode_padded(t, l);
            for c in 0..l {
                ids[[r, c]] = i[c];
                mask[[r, c]] = m[c];
            }
        }
        self.embed_ids(ids, mask)
    }

    fn space(&self) -> &str {
        "clip"
    }
}

/// Where the MiniLM model folder is looked for: `$O3DSIM_MINILM_DIR`, else
/// [`crate::runtime::data_path`]`("minilm")` (`$O3DSIM_HOME/minilm`; filled by
/// `scripts/fetch_minilm.sh`).
pub fn default_minilm_dir() -> PathBuf {
    match std::env::var_os("O3DSIM_MINILM_DIR") {
        Some(d) if !d.is_empty() => PathBuf::from(d),
        _ => crate::runtime::data_path("minilm"),
    }
}

/// all-MiniLM-L6-v2 sentence encoder run by candle's BERT on CPU, with
/// sentence-transformers' mean pooling over real tokens and L2 normalisation.
pub struct MiniLmEncoder {
    model: BertModel,
    tokenizer: tokenizers::Tokenizer,
    device: Device,
    max_tokens: usize,
}

impl std::fmt::Debug for MiniLmEncoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MiniLmEncoder").field("max_tokens", &self.max_tokens).finish()
    }
}

const MINILM_ROLE: &str = "minilm";

impl MiniLmEncoder {
    /// Loads `config.json`, `model.safetensors` and `tokenizer.json` from `dir`.
    pub fn open(dir: &Path) -> Result<Self> {
        let need = |name: &str| -> Result<PathBuf> {
            let p = dir.join(name);
            if p.is_file() {
                Ok(p)
            } else {
                Err(PerceptionError::ModelMissing { role: MINILM_ROLE, path: p })
            }
        };
        let config_path = need("config.json")?;
        let weights = need("model.safetensors")?;
        let tok_path = need("tokenizer.json")?;
        let config_text = std::fs::read_to_string(&config_path)
            .map_err(|source| PerceptionError::Io { path: config_path.clone(), source })?;
        let config: BertConfig = serde_json::from_str(&config_text).map_err(|e| PerceptionError::ModelMismatch {
            role: MINILM_ROLE,
            path: config_path.clone(),
            detail: format!("not a BERT config: {e}"),
        })?;
        let device = Device::Cpu;
        let candle_err = |e: candle_core::Error| PerceptionError::Candle { role: MINILM_ROLE, message: e.to_string() };
        // SAFETY: the weights file is memory-mapped read-only and not modified while mapped.
        let vb =
            unsafe { VarBuilder::from_mmaped_safetensors(&[&weights], DType::F32, &device) }.map_err(candle_err)?;
        let model = BertModel::load(vb, &config).map_err(|e| PerceptionError::ModelMismatch {
            role: MINILM_ROLE,
            path: weights.clone(),
            detail: format!("weights do not fit the BERT config: {e}"),
        })?;
        let mut tokenizer = tokenizers::Tokenizer::from_file(&tok_path)
            .map_err(|e| PerceptionError::Tokenizer { path: tok_path.clone(), message: e.to_string() })?;
        tokenizer.with_padding(None);
        let max_tokens = 256.min(config.max_position_embeddings);
        tokenizer
            .with_truncation(Some(tokenizers::TruncationParams { max_length: max_tokens, ..Default::default() }))
            .map_err(|e| PerceptionError::Tokenizer { path: tok_path.clone(), message: e.to_string() })?;
        tracing::info!(dir = %dir.display(), "loaded MiniLM");
        Ok(Self { model, tokenizer, device, max_tokens })
    }

    /// Loads from [`default_minilm_dir`].
    pub fn open_default() -> Result<Self> {
        Self::open(&default_minilm_dir())
    }

    fn embed_batch(&self, texts: &[&str]) -> std::result::Result<Vec<Vec<f32>>, String> {
        let encodings = texts
            .iter()
            .map(|t| self.tokenizer.encode(*t, true).map_err(|e| e.to_string()))
            .collect::<std::result::Result<Vec<_>, _>>()?;
        let len = encodings.iter().map(|e| e.get_ids().len()).max().unwrap_or(0).clamp(1, self.max_tokens);
        let n = texts.len();
        let mut ids = vec![0u32; n * len];
        let mut mask = vec![0u32; n * len];
        for (r, e) in encodings.iter().enumerate() {
            for (c, (&id, &m)) in e.get_ids().iter().zip(e.get_attention_mask()).take(len).enumerate() {
                ids[r * len + c] = id;
                mask[r * len + c] = m;
            }
        }
        let s = |e: candle_core::Error| e.to_string();
        let ids_t = CTensor::from_vec(ids, (n, len), &self.device).map_err(s)?;
        let mask_t = CTensor::from_vec(mask, (n, len), &self.device).map_err(s)?;
        let types_t = ids_t.zeros_like().map_err(s)?;
        let hidden = self.model.forward(&ids_t, &types_t, Some(&mask_t)).map_err(s)?;
        let mask_f = mask_t.to_dtype(DType::F32).map_err(s)?.unsqueeze(2).map_err(s)?;
        let summed = hidden.broadcast_mul(&mask_f).map_err(s)?.sum(1).map_err(s)?;
        let counts = mask_f.sum(1).map_err(s)?.clamp(1e-9f32, f32::MAX).map_err(s)?;
        let pooled = summed.broadcast_div(&counts).map_err(s)?;
        let rows: Vec<Vec<f32>> = pooled.to_vec2().map_err(s)?;
        Ok(rows
            .into_iter()
            .map(|mut v| {
                l2_normalise(&mut v);
                v
            })
            .collect())
    }
}

impl TextEncoder for MiniLmEncoder {
    fn embed(&self, texts: &[&str]) -> Result<Vec<Vec<f32>>> {
        if texts.is_empty() {
            return Ok(Vec::new());
        }
        self.embed_batch(texts).map_err(|message| PerceptionError::Candle { role: MINILM_ROLE, message })
    }

    fn space(&self) -> &str {
        "minilm"
    }
}

#[cfg(test)]
mod cache_tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    /// Embeds a text as its length in a 2-vector and counts the texts it was asked for.
    struct Counting(AtomicUsize);

    impl TextEncoder for Counting {
        fn embed(&self, texts: &[&str]) -> Result<Vec<Vec<f32>>> {
            self.0.fetch_add(texts.len(), Ordering::SeqCst);
            Ok(texts.iter().map(|t| vec![t.len() as f32, 1.0]).collect())
        }
        fn space(&self) -> &str {
            "counting"
        }
    }

    #[test]
    fn each_distinct_text_is_embedded_once_and_answers_keep_their_order() {
        let enc = CachedTextEncoder::new(Counting(AtomicUsize::new(0)));
        let a = enc.embed(&["chair", "tv", "chair"]).expect("embed");
        assert_eq!(a, vec![vec![5.0, 1.0], vec![2.0, 1.0], vec![5.0, 1.0]]);
        assert_eq!(enc.inner().0.load(Ordering::SeqCst), 2, "duplicates in one call embedded once");
        for _ in 0..100 {
            enc.embed(&["tv", "chair"]).expect("embed");
        }
        assert_eq!(enc.inner().0.load(Ordering::SeqCst), 2, "later frames hit the cache");
        let b = enc.embed(&["sofa", "tv"]).expect("embed");
        assert_eq!(b, vec![vec![4.0, 1.0], vec![2.0, 1.0]]);
        assert_eq!((enc.inner().0.load(Ordering::SeqCst), enc.cached(), enc.space()), (3, 3, "counting"));
    }

    #[test]
    fn perceivers_built_sharing_a_text_encoder_hold_one_model_and_one_cache() {
        let enc: Box<dyn TextEncoder> = Box::new(Counting(AtomicUsize::new(0)));
        let shared: crate::SharedTextEncoder = std::sync::Arc::new(CachedTextEncoder::new(enc));
        let params = crate::PerceptionParams { detector: crate::DetectorKind::GroundTruth, ..Default::default() };
        let a = crate::Perceiver::from_params_sharing(params.clone(), Some(shared.clone())).expect("no model to load");
        let b = crate::Perceiver::from_params_sharing(params, a.shared_text()).expect("no model to load");
        let (ta, tb) = (a.shared_text().expect("text"), b.shared_text().expect("text"));
        assert!(std::sync::Arc::ptr_eq(&ta, &tb) && std::sync::Arc::ptr_eq(&ta, &shared));
        a.text_encoder().expect("text").embed(&["chair"]).expect("embed");
        b.text_encoder().expect("text").embed(&["chair"]).expect("embed");
        assert_eq!(shared.cached(), 1, "one cache: the second perceiver's label was a hit");
    }

    #[test]
    fn the_cache_is_bounded() {
        let enc = CachedTextEncoder::with_capacity(Counting(AtomicUsize::new(0)), 2);
        let texts: Vec<String> = (0..10).map(|i| "x".repeat(i + 1)).collect();
        for t in &texts {
            let v = enc.embed(&[t.as_str()]).expect("embed");
            assert_eq!(v, vec![vec![t.len() as f32, 1.0]]);
            assert!(enc.cached() <= 2, "{} cached", enc.cached());
        }
        // Asking for more texts at once than the bound still answers all of them.
        let all: Vec<&str> = texts.iter().map(String::as_str).collect();
        assert_eq!(enc.embed(&all).expect("embed").len(), 10);
        assert!(enc.cached() <= 2);
    }
}
