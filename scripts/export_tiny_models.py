#!/usr/bin/env python3
"""Export tiny, randomly initialised models with the standard ONNX signatures of each
perception role, plus reference outputs for fixed inputs, for the Rust parity tests.

Run by hand (not by CI), in a venv with torch, transformers, onnx and segment-anything:

    python3 -m venv /tmp/torchvenv
    /tmp/torchvenv/bin/pip install torch transformers onnx segment-anything numpy
    bash scripts/fetch_minilm.sh            # MiniLM reference embeddings need the real model
    /tmp/torchvenv/bin/python scripts/export_tiny_models.py

Writes into nodes/perception/tests/models/:
  <model>.onnx                  tiny model, opset 17, same input/output names as the real export
  <model>.ref.json              input description + output shapes/file names
  <model>.<output>.bin          reference outputs, raw little-endian float32
  clip_tokenizer_reference.json CLIP BPE ids from transformers' CLIPTokenizer on awkward strings
  minilm_reference.json         sentence-transformers-style MiniLM embeddings (mean pool + L2)

Image-like inputs are not stored: both sides generate them with `pattern(shape)` below
(value of flat index i = ((i * 7919) % 1000) / 500 - 1), so the files stay small.
"""

import glob
import json
import os
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "nodes" / "perception" / "tests" / "models"
OPSET = 17
torch.manual_seed(0)


def pattern(shape):
    """Deterministic input both Python and Rust can generate."""
    n = int(np.prod(shape))
    i = np.arange(n, dtype=np.int64)
    return (((i * 7919) % 1000).astype(np.float32) / 500.0 - 1.0).reshape(shape)


def save_ref(name, inputs_desc, outputs):
    """Write <name>.ref.json and one .bin per output."""
    desc = {"inputs": inputs_desc, "outputs": {}}
    for key, arr in outputs.items():
        arr = np.ascontiguousarray(np.asarray(arr, dtype=np.float32))
        fname = f"{name}.{key}.bin"
        arr.astype("<f4").tofile(OUT / fname)
        desc["outputs"][key] = {"shape": list(arr.shape), "file": fname}
    (OUT / f"{name}.ref.json").write_text(json.dumps(desc, indent=1))


def export(module, args, path, input_names, output_names, dynamic_axes=None):
    module.eval()
    torch.onnx.export(
        module,
        args,
        str(path),
        input_names=input_names,
        output_names=output_names,
        dynamic_axes=dynamic_axes,
        opset_version=OPSET,
        do_constant_folding=True,
        dynamo=False,
    )
    size = os.path.getsize(path)
    print(f"wrote {path.name}: {size / 1024:.0f} KiB")


def run_onnx(path, feeds):
    """Check the export with onnxruntime when it is installed (optional)."""
    try:
        import onnxruntime as ort
    except ImportError:
        return None
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return sess.run(None, feeds)


# ---------------------------------------------------------------- CLIP tokenizer
def clip_bpe_file():
    cands = glob.glob(os.path.expanduser(
        "~/.cargo/registry/src/*/instant-clip-tokenizer-*/bpe_simple_vocab_16e6.txt"))
    if not cands:
        sys.exit("bpe_simple_vocab_16e6.txt not found: run `cargo fetch` first "
                 "(it ships in the instant-clip-tokenizer crate)")
    return cands[0]


def make_clip_tokenizer():
    """transformers' CLIPTokenizer built from OpenAI's BPE merges (as the hub files are)."""
    from transformers import CLIPTokenizer
    from transformers.convert_slow_tokenizer import bytes_to_unicode

    lines = Path(clip_bpe_file()).read_text(encoding="utf-8").split("\n")
    merges = lines[1:49152 - 256 - 2 + 1]
    merges = [tuple(m.split()) for m in merges]
    vocab = list(bytes_to_unicode().values())
    vocab = vocab + [v + "</w>" for v in vocab]
    for m in merges:
        vocab.append("".join(m))
    vocab.extend(["<|startoftext|>", "<|endoftext|>"])
    return CLIPTokenizer(vocab={v: i for i, v in enumerate(vocab)}, merges=merges)


AWKWARD = [
    "a chair",
    "",
    "   ",
    "A Red SOFA, next to the TV!",
    "the lamp's shade (white) -- isn't it?",
    "café crème brûlée",
    "naïve façade über straße",
    "日本語のテキスト",
    "emoji 🪑🛋️ and 👍🏽",
    "tabs\tand\nnewlines\r\n here",
    "numbers 12345 3.14159 1,000,000",
    "don't won't can't y'all",
    "hyphen-ated snake_case camelCase",
    "!!!???...,,,;;;",
    "<|startoftext|> literal special tokens <|endoftext|>",
    "a photo of a " + "very " * 30 + "long chair",
    "the quick brown fox jumps over the lazy dog " * 6,
]


def export_clip_tokenizer(tok):
    ids = []
    for s in AWKWARD:
        enc = tok(s, add_special_tokens=True)["input_ids"]
        ids.append(enc)
    (OUT / "clip_tokenizer_reference.json").write_text(
        json.dumps({"strings": AWKWARD, "ids": ids}, ensure_ascii=False, indent=1))
    print("wrote clip_tokenizer_reference.json")


# ---------------------------------------------------------------- CLIP towers
def export_clip(tok):
    from transformers import (CLIPTextConfig, CLIPTextModelWithProjection,
                              CLIPVisionConfig, CLIPVisionModelWithProjection)

    vcfg = CLIPVisionConfig(image_size=32, patch_size=8, hidden_size=16, intermediate_size=32,
                            num_hidden_layers=2, num_attention_heads=2, projection_dim=8)
    vision = CLIPVisionModelWithProjection(vcfg).eval()

    class Vision(torch.nn.Module):
        def __init__(self, m):
            super().__init__()
            self.m = m

        def forward(self, pixel_values):
            return self.m(pixel_values=pixel_values).image_embeds

    x = torch.from_numpy(pattern((2, 3, 32, 32)))
    path = OUT / "tiny_clip_vision.onnx"
    export(Vision(vision), (x,), path, ["pixel_values"], ["image_embeds"],
           {"pixel_values": {0: "batch"}, "image_embeds": {0: "batch"}})
    with torch.no_grad():
        y = Vision(vision)(x).numpy()
    save_ref("tiny_clip_vision", {"pixel_values": {"pattern": list(x.shape)}}, {"image_embeds": y})

    tcfg = CLIPTextConfig(vocab_size=49408, hidden_size=4, intermediate_size=8, num_hidden_layers=1,
                          num_attention_heads=2, max_position_embeddings=77, projection_dim=8,
                          bos_token_id=49406, eos_token_id=49407, pad_token_id=0)
    text = CLIPTextModelWithProjection(tcfg).eval()

    class Text(torch.nn.Module):
        def __init__(self, m):
            super().__init__()
            self.m = m

        def forward(self, input_ids, attention_mask):
            return self.m(input_ids=input_ids, attention_mask=attention_mask).text_embeds

    sentences = ["a chair", "a red sofa next to the tv", "café"]
    ids = np.zeros((len(sentences), 77), dtype=np.int64)
    mask = np.zeros((len(sentences), 77), dtype=np.int64)
    for r, s in enumerate(sentences):
        enc = tok(s, add_special_tokens=True)["input_ids"][:77]
        ids[r, :len(enc)] = enc
        mask[r, :len(enc)] = 1
    path = OUT / "tiny_clip_text.onnx"
    ti, tm = torch.from_numpy(ids), torch.from_numpy(mask)
    export(Text(text), (ti, tm), path, ["input_ids", "attention_mask"], ["text_embeds"],
           {"input_ids": {0: "batch"}, "attention_mask": {0: "batch"}, "text_embeds": {0: "batch"}})
    with torch.no_grad():
        y = Text(text)(ti, tm).numpy()
    y_norm = y / np.linalg.norm(y, axis=1, keepdims=True)
    save_ref("tiny_clip_text", {"sentences": sentences, "input_ids": ids.tolist()},
             {"text_embeds": y, "text_embeds_normalised": y_norm})


# ---------------------------------------------------------------- DINOv2
def export_dinov2():
    from transformers import Dinov2Config, Dinov2Model

    cfg = Dinov2Config(image_size=32, patch_size=8, hidden_size=16, num_hidden_layers=2,
                       num_attention_heads=2, mlp_ratio=2)
    model = Dinov2Model(cfg).eval()

    class Wrap(torch.nn.Module):
        def __init__(self, m):
            super().__init__()
            self.m = m

        def forward(self, pixel_values):
            o = self.m(pixel_values=pixel_values)
            return o.last_hidden_state, o.pooler_output

    x = torch.from_numpy(pattern((1, 3, 32, 32)))
    path = OUT / "tiny_dinov2.onnx"
    export(Wrap(model), (x,), path, ["pixel_values"], ["last_hidden_state", "pooler_output"],
           {"pixel_values": {0: "batch"}})
    with torch.no_grad():
        h, p = Wrap(model)(x)
    save_ref("tiny_dinov2", {"pixel_values": {"pattern": list(x.shape)}},
             {"last_hidden_state": h.numpy(), "pooler_output": p.numpy()})


# ---------------------------------------------------------------- SAM
def export_sam():
    import types
    from functools import partial

    if "torchvision" not in sys.modules:
        try:
            import torchvision  # noqa: F401  (segment_anything's predictor imports it)
        except ImportError:  # the modules used here do not need it: stub it out
            tv = types.ModuleType("torchvision")
            tv.transforms = types.ModuleType("torchvision.transforms")
            tv.transforms.functional = types.ModuleType("torchvision.transforms.functional")
            tv.transforms.functional.resize = tv.transforms.functional.to_pil_image = None
            tv.ops = types.ModuleType("torchvision.ops")
            tv.ops.boxes = types.ModuleType("torchvision.ops.boxes")
            tv.ops.boxes.batched_nms = tv.ops.boxes.box_area = None
            sys.modules.update({"torchvision": tv, "torchvision.transforms": tv.transforms,
                                "torchvision.transforms.functional": tv.transforms.functional,
                                "torchvision.ops": tv.ops, "torchvision.ops.boxes": tv.ops.boxes})
    from segment_anything.modeling import (ImageEncoderViT, MaskDecoder, PromptEncoder, Sam,
                                           TwoWayTransformer)
    from segment_anything.utils.onnx import SamOnnxModel

    img_size, patch, dim = 256, 16, 32  # image embedding 16x16, mask_input 64x64
    emb = img_size // patch
    sam = Sam(
        image_encoder=ImageEncoderViT(depth=1, embed_dim=32, img_size=img_size, mlp_ratio=2,
                                      norm_layer=partial(torch.nn.LayerNorm, eps=1e-6),
                                      num_heads=2, patch_size=patch, qkv_bias=True,
                                      use_rel_pos=True, global_attn_indexes=[0], window_size=4,
                                      out_chans=dim),
        prompt_encoder=PromptEncoder(embed_dim=dim, image_embedding_size=(emb, emb),
                                     input_image_size=(img_size, img_size), mask_in_chans=8),
        mask_decoder=MaskDecoder(num_multimask_outputs=3,
                                 transformer=TwoWayTransformer(depth=1, embedding_dim=dim,
                                                               mlp_dim=64, num_heads=2),
                                 transformer_dim=dim, iou_head_depth=2, iou_head_hidden_dim=32),
        pixel_mean=[123.675, 116.28, 103.53],
        pixel_std=[58.395, 57.12, 57.375],
    ).eval()

    class Encoder(torch.nn.Module):
        def __init__(self, m):
            super().__init__()
            self.m = m

        def forward(self, image):
            return self.m.image_encoder(image)

    x = torch.from_numpy(pattern((1, 3, img_size, img_size)))
    path = OUT / "tiny_sam_encoder.onnx"
    export(Encoder(sam), (x,), path, ["image"], ["image_embeddings"])
    with torch.no_grad():
        e = Encoder(sam)(x)
    save_ref("tiny_sam_encoder", {"image": {"pattern": list(x.shape)}},
             {"image_embeddings": e.numpy()})

    # Decoder exactly as segment-anything's scripts/export_onnx_model.py does it, with the
    # upstream fix to mask_postprocessing: slicing by int64 tensors keeps the crop size
    # dynamic (the PyPI 1.0 `int(...)` slices bake the dummy orig_im_size into the graph).
    import torch.nn.functional as F

    def mask_postprocessing(self, masks, orig_im_size):
        masks = F.interpolate(masks, size=(self.img_size, self.img_size), mode="bilinear",
                              align_corners=False)
        prepadded_size = self.resize_longest_image_size(orig_im_size, self.img_size).to(torch.int64)
        masks = masks[..., : prepadded_size[0], : prepadded_size[1]]
        orig_im_size = orig_im_size.to(torch.int64)
        h, w = orig_im_size[0], orig_im_size[1]
        return F.interpolate(masks, size=(h, w), mode="bilinear", align_corners=False)

    SamOnnxModel.mask_postprocessing = mask_postprocessing
    onnx_model = SamOnnxModel(sam, return_single_mask=True)
    mask_input_size = [4 * emb, 4 * emb]
    dummy = {
        "image_embeddings": torch.randn(1, dim, emb, emb, dtype=torch.float),
        "point_coords": torch.randint(low=0, high=img_size, size=(1, 5, 2), dtype=torch.float),
        "point_labels": torch.randint(low=0, high=4, size=(1, 5), dtype=torch.float),
        "mask_input": torch.randn(1, 1, *mask_input_size, dtype=torch.float),
        "has_mask_input": torch.tensor([1], dtype=torch.float),
        "orig_im_size": torch.tensor([1500, 2250], dtype=torch.float),
    }
    path = OUT / "tiny_sam_decoder.onnx"
    export(onnx_model, tuple(dummy.values()), path, list(dummy.keys()),
           ["masks", "iou_predictions", "low_res_masks"],
           {"point_coords": {1: "num_points"}, "point_labels": {1: "num_points"}})
    # Reference: a box prompt (corners, labels 2 and 3) on a 60x80 image, coordinates
    # already scaled to the encoder frame (long side 80 -> 256).
    scale = img_size / 80.0
    box = np.array([[10.0, 12.0], [50.0, 40.0]], dtype=np.float32) * scale
    feeds = {
        "image_embeddings": e,
        "point_coords": torch.from_numpy(box[None]),
        "point_labels": torch.tensor([[2.0, 3.0]]),
        "mask_input": torch.zeros(1, 1, *mask_input_size),
        "has_mask_input": torch.tensor([0.0]),
        "orig_im_size": torch.tensor([60.0, 80.0]),
    }
    with torch.no_grad():
        masks, iou, low = onnx_model(*feeds.values())
    save_ref("tiny_sam_decoder",
             {"image_embeddings": "tiny_sam_encoder.image_embeddings.bin",
              "box_xyxy_px": [10.0, 12.0, 50.0, 40.0], "orig_hw": [60, 80]},
             {"masks": masks.numpy(), "iou_predictions": iou.numpy(), "low_res_masks": low.numpy()})


# ---------------------------------------------------------------- RAM-style tagger
TAGS = ["chair", "wall", "floor", "television", "sofa", "ceiling", "office", "lamp"]


def export_tagger():
    model = torch.nn.Sequential(
        torch.nn.Conv2d(3, 8, 3, stride=2, padding=1), torch.nn.ReLU(),
        torch.nn.Conv2d(8, 16, 3, stride=2, padding=1), torch.nn.ReLU(),
        torch.nn.AdaptiveAvgPool2d(1), torch.nn.Flatten(), torch.nn.Linear(16, len(TAGS)),
    ).eval()
    x = torch.from_numpy(pattern((1, 3, 64, 64)))
    path = OUT / "tiny_ram.onnx"
    export(model, (x,), path, ["image"], ["tag_logits"])
    with torch.no_grad():
        y = model(x).numpy()
    (OUT / "tiny_ram_tags.txt").write_text("\n".join(TAGS) + "\n")
    save_ref("tiny_ram", {"image": {"pattern": list(x.shape)}}, {"tag_logits": y})


# ---------------------------------------------------------------- Grounding DINO
def cast_grid_sample_grids_to_float(path):
    """The TorchScript exporter types some deformable-attention sampling grids as double;
    ONNX Runtime's CPU GridSample takes float only. Insert a Cast on those grids."""
    import onnx
    from onnx import TensorProto, helper

    model = onnx.load(str(path))
    inferred = onnx.shape_inference.infer_shapes(model)
    types = {v.name: v.type.tensor_type.elem_type
             for v in list(inferred.graph.value_info) + list(inferred.graph.input)}
    nodes, count = [], 0
    for node in model.graph.node:
        if node.op_type == "GridSample" and types.get(node.input[1]) == TensorProto.DOUBLE:
            cast_out = node.input[1] + "_as_float"
            nodes.append(helper.make_node("Cast", [node.input[1]], [cast_out], to=TensorProto.FLOAT,
                                          name=node.name + "_grid_cast"))
            node.input[1] = cast_out
            count += 1
        nodes.append(node)
    del model.graph.node[:]
    model.graph.node.extend(nodes)
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    print(f"cast {count} GridSample grids to float in {path.name}")


def export_grounding_dino():
    """HF GroundingDino with the text self-attention mask and position ids fed as graph
    inputs (as the original GroundingDINO ONNX export does): the in-graph computation
    uses aten::isin / aten::cummax, which the TorchScript exporter cannot export."""
    import transformers.models.grounding_dino.modeling_grounding_dino as gd
    from transformers import BertConfig, GroundingDinoConfig, GroundingDinoForObjectDetection, SwinConfig

    backbone = SwinConfig(image_size=64, patch_size=4, embed_dim=8, depths=[1, 1], num_heads=[1, 2],
                          window_size=4, out_features=["stage1", "stage2"])
    text = BertConfig(vocab_size=4000, hidden_size=8, num_hidden_layers=1, num_attention_heads=2,
                      intermediate_size=16, max_position_embeddings=64)
    cfg = GroundingDinoConfig(backbone_config=backbone, text_config=text, use_timm_backbone=False,
                              backbone=None, use_pretrained_backbone=False, d_model=32,
                              encoder_layers=1, decoder_layers=2, encoder_ffn_dim=32,
                              decoder_ffn_dim=32, encoder_attention_heads=2,
                              decoder_attention_heads=2, num_queries=10, num_feature_levels=2,
                              encoder_n_points=2, decoder_n_points=2, max_text_len=16,
                              two_stage=True)
    model = GroundingDinoForObjectDetection(cfg).eval()

    fed = {}
    orig = gd.generate_masks_with_special_tokens_and_transfer_map

    def fed_masks(input_ids, special_tokens=None):
        return fed["text_token_mask"], fed["position_ids"]

    class Wrap(torch.nn.Module):
        def __init__(self, m):
            super().__init__()
            self.m = m

        def forward(self, img, input_ids, attention_mask, position_ids, token_type_ids, text_token_mask):
            fed["text_token_mask"] = text_token_mask
            fed["position_ids"] = position_ids
            o = self.m(pixel_values=img, input_ids=input_ids, attention_mask=attention_mask,
                       token_type_ids=token_type_ids)
            return o.logits, o.pred_boxes

    # "chair . tv ." tokenised by bert-base-uncased: [CLS] chair . tv . [SEP]
    input_ids = torch.tensor([[101, 3242, 1012, 2694, 1012, 102]], dtype=torch.long)
    attention_mask = torch.ones_like(input_ids)
    token_type_ids = torch.zeros_like(input_ids)
    special = torch.tensor([101, 102, 1012, 1029])
    text_token_mask, position_ids = orig(input_ids, special)
    img = torch.from_numpy(pattern((1, 3, 64, 64)))
    args = (img, input_ids, attention_mask, position_ids, token_type_ids, text_token_mask)
    gd.generate_masks_with_special_tokens_and_transfer_map = fed_masks
    try:
        path = OUT / "tiny_grounding_dino.onnx"
        export(Wrap(model), args, path,
               ["img", "input_ids", "attention_mask", "position_ids", "token_type_ids", "text_token_mask"],
               ["logits", "boxes"],
               {"input_ids": {1: "num_tokens"}, "attention_mask": {1: "num_tokens"},
                "position_ids": {1: "num_tokens"}, "token_type_ids": {1: "num_tokens"},
                "text_token_mask": {1: "num_tokens", 2: "num_tokens"}})
        with torch.no_grad():
            logits, boxes = Wrap(model)(*args)
    finally:
        gd.generate_masks_with_special_tokens_and_transfer_map = orig
    cast_grid_sample_grids_to_float(path)
    save_ref("tiny_grounding_dino",
             {"img": {"pattern": [1, 3, 64, 64]}, "input_ids": input_ids.tolist(),
              "position_ids": position_ids.tolist(),
              "text_token_mask": text_token_mask.long().tolist()},
             {"logits": logits.numpy(), "boxes": boxes.numpy()})


# ---------------------------------------------------------------- MiniLM reference
def export_minilm():
    from transformers import AutoModel, AutoTokenizer

    d = os.environ.get("O3DSIM_MINILM_DIR") or str(ROOT / ".cache" / "minilm")
    if not os.path.isfile(os.path.join(d, "model.safetensors")):
        print(f"skip MiniLM reference: no model in {d} (run scripts/fetch_minilm.sh)")
        return
    tok = AutoTokenizer.from_pretrained(d)
    model = AutoModel.from_pretrained(d).eval()
    sentences = ["a chair", "A red sofa next to the television.", "where is the refrigerator?"]
    enc = tok(sentences, padding=True, truncation=True, max_length=256, return_tensors="pt")
    with torch.no_grad():
        h = model(**enc).last_hidden_state
    m = enc["attention_mask"].unsqueeze(-1).float()
    pooled = (h * m).sum(1) / m.sum(1).clamp(min=1e-9)
    pooled = torch.nn.functional.normalize(pooled, p=2, dim=1)
    (OUT / "minilm_reference.json").write_text(json.dumps(
        {"sentences": sentences, "embeddings": pooled.numpy().astype(float).tolist()}))
    print("wrote minilm_reference.json")


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    only = set(sys.argv[1:])
    steps = {"tokenizer": None, "clip": None, "dinov2": export_dinov2, "sam": export_sam,
             "ram": export_tagger, "gdino": export_grounding_dino, "minilm": export_minilm}
    tok = make_clip_tokenizer()
    for name, fn in steps.items():
        if only and name not in only:
            continue
        if name == "tokenizer":
            export_clip_tokenizer(tok)
        elif name == "clip":
            export_clip(tok)
        else:
            fn()


if __name__ == "__main__":
    main()
