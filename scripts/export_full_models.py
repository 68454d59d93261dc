#!/usr/bin/env python3
"""Export the full, pretrained perception models to ONNX with the input/output names, ranks
and preprocessing contracts the Rust roles in nodes/perception/src expect (the same contracts
scripts/export_tiny_models.py reproduces with tiny random models for the parity tests).

UNTESTED HERE on the real checkpoints: this machine has no model hub access and no GPU. What was
checked (torch 2.15, transformers 5.27, onnxruntime 1.32): the script imports and `--help`
parses; the CLIP, DINOv2 and Grounding DINO paths ran end to end on tiny *local* checkpoints
(random weights written with `save_pretrained`), the SAM path on a tiny `segment_anything.Sam`
substituted for `sam_model_registry`, all with `--check` (onnxruntime vs torch <= 1e-5); the
external-data (> 2 GB) consolidation was exercised on a small model; and `o3dsim perceive` opened
and ran every exported graph in the Rust roles. The RAM path was not run (it needs the
recognize-anything package and checkpoint). Check every model once with
`o3dsim perceive <bag> --perception <your perception.yaml> --overlay out/` before building maps.

Venv (as for export_tiny_models.py, plus what each model needs):

    python3 -m venv /tmp/torchvenv
    /tmp/torchvenv/bin/pip install torch transformers onnx onnxruntime numpy segment-anything
    # RAM only: the recognize-anything package (https://github.com/xinyu1205/recognize-anything)

Examples (hub ids or local folders for the transformers models; .pth files for SAM and RAM):

    /tmp/torchvenv/bin/python scripts/export_full_models.py --out models \
        --clip laion/CLIP-ViT-H-14-laion2B-s32B-b79K \
        --dinov2 facebook/dinov2-base \
        --sam-checkpoint sam_vit_h_4b8939.pth --sam-type vit_h \
        --gdino IDEA-Research/grounding-dino-tiny \
        --ram-checkpoint ram_swin_large_14m.pth

Writes one folder per role under --out (`clip_image/`, `clip_text/`, `dinov2/`, `sam/`,
`grounding_dino/`, `tagger/`), each `<name>.onnx` plus `<name>.onnx.data` when the weights
exceed ONNX's 2 GB protobuf limit (keep the two files together), and `perception.models.yaml`:
the perception.yaml keys to paste, with absolute paths.
"""

import argparse
import shutil
import sys
import tempfile
import types
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import export_tiny_models as tiny  # noqa: E402  (export(), pattern(), run_onnx(), GridSample fix)


# ---------------------------------------------------------------- helpers
def export_to(module, args, path, input_names, output_names, dynamic_axes=None):
    """tiny.export into a scratch folder, then one .onnx (+ one .onnx.data when > 2 GB)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=path.parent) as scratch:
        tmp = Path(scratch) / path.name
        with torch.no_grad():
            tiny.export(module, args, tmp, input_names, output_names, dynamic_axes)
        extra = [p for p in Path(scratch).iterdir() if p.name != path.name]
        if extra:  # the exporter wrote the weights as one file per tensor: gather them
            import onnx
            model = onnx.load(str(tmp))  # loads the external tensors from `scratch`
            data = path.name + ".data"
            onnx.save_model(model, str(path), save_as_external_data=True,
                            all_tensors_to_one_file=True, location=data, size_threshold=1024)
            print(f"  weights in {data} ({(path.parent / data).stat().st_size / 2**30:.2f} GiB)")
        else:
            shutil.move(str(tmp), str(path))
    return path


def check(path, feeds, reference, names):
    """With --check: run onnxruntime (CPU) on `feeds` and print the largest difference."""
    outs = tiny.run_onnx(path, {k: np.asarray(v) for k, v in feeds.items()})
    if outs is None:
        print("  check skipped: onnxruntime not installed")
        return
    for name, got, want in zip(names, outs, reference):
        want = np.asarray(want, dtype=np.float32)
        finite = np.isfinite(want)
        diff = float(np.max(np.abs(got[finite] - want[finite]))) if finite.any() else 0.0
        print(f"  check {name}: shape {list(got.shape)}, max |onnx - torch| = {diff:.2e}")


def describe(path):
    """Print the graph's inputs and outputs (what the Rust role will check)."""
    try:
        import onnxruntime as ort
    except ImportError:
        return
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    for kind, ports in (("in ", sess.get_inputs()), ("out", sess.get_outputs())):
        for p in ports:
            print(f"  {kind} {p.name:18s} {p.type:16s} {p.shape}")


def stub_torchvision():
    """segment_anything imports torchvision at module level; the parts used here do not need it."""
    if "torchvision" in sys.modules:
        return
    try:
        import torchvision  # noqa: F401
        return
    except ImportError:
        pass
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


# ---------------------------------------------------------------- CLIP (image + text towers)
def clip_tower_config(name, which):
    """The tower's config from a full CLIPModel checkpoint, with the checkpoint's projection_dim
    (a sub-config alone may carry the default 512, which would re-initialise the projection)."""
    from transformers import AutoConfig

    full = AutoConfig.from_pretrained(name)
    if getattr(full, "model_type", "") != "clip":
        return full
    sub = full.vision_config if which == "vision" else full.text_config
    sub.projection_dim = full.projection_dim
    return sub


def export_clip(name, out, do_check):
    """clip_image: pixel_values [N,3,S,S] -> image_embeds [N,D];
    clip_text: input_ids, attention_mask [N,77] -> text_embeds [N,D]."""
    from transformers import CLIPTextModelWithProjection, CLIPVisionModelWithProjection

    vision = CLIPVisionModelWithProjection.from_pretrained(name, config=clip_tower_config(name, "vision")).float().eval()

    class Vision(torch.nn.Module):
        def __init__(self, m):
            super().__init__()
            self.m = m

        def forward(self, pixel_values):
            return self.m(pixel_values=pixel_values).image_embeds

    s = vision.config.image_size
    x = torch.from_numpy(tiny.pattern((2, 3, s, s)))
    p = export_to(Vision(vision), (x,), out / "clip_image" / "clip_image.onnx", ["pixel_values"],
                  ["image_embeds"], {"pixel_values": {0: "batch"}, "image_embeds": {0: "batch"}})
    describe(p)
    if do_check:
        with torch.no_grad():
            check(p, {"pixel_values": x.numpy()}, [Vision(vision)(x).numpy()], ["image_embeds"])
    del vision

    text = CLIPTextModelWithProjection.from_pretrained(name, config=clip_tower_config(name, "text")).float().eval()

    class Text(torch.nn.Module):
        def __init__(self, m):
            super().__init__()
            self.m = m

        def forward(self, input_ids, attention_mask):
            return self.m(input_ids=input_ids, attention_mask=attention_mask).text_embeds

    ctx = text.config.max_position_embeddings  # 77
    # <|startoftext|> a chair <|endoftext|>, zero padded, as perception::text::ClipTokenizer does.
    ids = torch.zeros((2, ctx), dtype=torch.long)
    ids[0, :4] = torch.tensor([49406, 320, 4269, 49407])
    ids[1, :3] = torch.tensor([49406, 320, 49407])
    mask = (ids != 0).long()
    p = export_to(Text(text), (ids, mask), out / "clip_text" / "clip_text.onnx",
                  ["input_ids", "attention_mask"], ["text_embeds"],
                  {"input_ids": {0: "batch"}, "attention_mask": {0: "batch"}, "text_embeds": {0: "batch"}})
    describe(p)
    if do_check:
        with torch.no_grad():
            check(p, {"input_ids": ids.numpy(), "attention_mask": mask.numpy()},
                  [Text(text)(ids, mask).numpy()], ["text_embeds"])
    return {"clip_image": {"model_path": str(out / "clip_image" / "clip_image.onnx"),
                           "input_size_px": s, "resize_px": s},
            "clip_text": {"model_path": str(p), "context_length": ctx}}


# ---------------------------------------------------------------- DINOv2
def export_dinov2(name, out, do_check, size=224):
    """pixel_values [N,3,224,224] -> last_hidden_state [N,1+P,D], pooler_output [N,D]."""
    from transformers import Dinov2Model

    model = Dinov2Model.from_pretrained(name).float().eval()

    class Wrap(torch.nn.Module):
        def __init__(self, m):
            super().__init__()
            self.m = m

        def forward(self, pixel_values):
            o = self.m(pixel_values=pixel_values)
            return o.last_hidden_state, o.pooler_output

    x = torch.from_numpy(tiny.pattern((1, 3, size, size)))
    p = export_to(Wrap(model), (x,), out / "dinov2" / "dinov2.onnx", ["pixel_values"],
                  ["last_hidden_state", "pooler_output"], {"pixel_values": {0: "batch"}})
    describe(p)
    if do_check:
        with torch.no_grad():
            h, pool = Wrap(model)(x)
        check(p, {"pixel_values": x.numpy()}, [h.numpy(), pool.numpy()], ["last_hidden_state", "pooler_output"])
    return {"dinov2": {"model_path": str(p), "input_size_px": size, "resize_px": 256}}


# ---------------------------------------------------------------- SAM (segment-anything checkpoint)
def export_sam(checkpoint, sam_type, out, do_check):
    """encoder: image [1,3,1024,1024] (SAM-normalised) -> image_embeddings [1,256,64,64];
    decoder: segment-anything's export_onnx_model.py contract (single mask)."""
    stub_torchvision()
    import torch.nn.functional as F
    from segment_anything import sam_model_registry
    from segment_anything.utils.onnx import SamOnnxModel

    sam = sam_model_registry[sam_type](checkpoint=checkpoint).eval()

    class Encoder(torch.nn.Module):
        def __init__(self, m):
            super().__init__()
            self.m = m

        def forward(self, image):
            return self.m.image_encoder(image)

    s = sam.image_encoder.img_size
    x = torch.from_numpy(tiny.pattern((1, 3, s, s)))
    enc = export_to(Encoder(sam), (x,), out / "sam" / "sam_encoder.onnx", ["image"], ["image_embeddings"])
    describe(enc)
    with torch.no_grad():
        emb = Encoder(sam)(x)
    if do_check:
        check(enc, {"image": x.numpy()}, [emb.numpy()], ["image_embeddings"])

    # The upstream mask_postprocessing fix (as in export_tiny_models.py): int64 slicing keeps the
    # output size dynamic instead of baking the dummy orig_im_size into the graph.
    def mask_postprocessing(self, masks, orig_im_size):
        masks = F.interpolate(masks, size=(self.img_size, self.img_size), mode="bilinear", align_corners=False)
        prepadded = self.resize_longest_image_size(orig_im_size, self.img_size).to(torch.int64)
        masks = masks[..., : prepadded[0], : prepadded[1]]
        orig = orig_im_size.to(torch.int64)
        return F.interpolate(masks, size=(orig[0], orig[1]), mode="bilinear", align_corners=False)

    SamOnnxModel.mask_postprocessing = mask_postprocessing
    onnx_model = SamOnnxModel(sam, return_single_mask=True)
    e = sam.prompt_encoder.image_embedding_size
    dummy = {
        "image_embeddings": emb,
        "point_coords": torch.tensor([[[100.0, 120.0], [500.0, 400.0]]]),
        "point_labels": torch.tensor([[2.0, 3.0]]),
        "mask_input": torch.zeros(1, 1, 4 * e[0], 4 * e[1]),
        "has_mask_input": torch.tensor([0.0]),
        "orig_im_size": torch.tensor([720.0, 1280.0]),
    }
    dec = export_to(onnx_model, tuple(dummy.values()), out / "sam" / "sam_decoder.onnx", list(dummy.keys()),
                    ["masks", "iou_predictions", "low_res_masks"],
                    {"point_coords": {1: "num_points"}, "point_labels": {1: "num_points"}})
    describe(dec)
    if do_check:
        with torch.no_grad():
            masks, iou, low = onnx_model(*dummy.values())
        check(dec, {k: v.numpy() for k, v in dummy.items()}, [masks.numpy(), iou.numpy(), low.numpy()],
              ["masks", "iou_predictions", "low_res_masks"])
    return {"sam": {"encoder_path": str(enc), "decoder_path": str(dec), "input_size_px": s}}


# ---------------------------------------------------------------- Grounding DINO (transformers)
def export_grounding_dino(name, out, do_check, height, width):
    """img [1,3,H,W] (ImageNet-normalised), input_ids/attention_mask/position_ids/token_type_ids
    [1,L], text_token_mask [1,L,L] -> logits [1,Q,256], boxes [1,Q,4] (cxcywh, normalised).
    The text mask and position ids are graph inputs, as in export_tiny_models.py."""
    import transformers.models.grounding_dino.modeling_grounding_dino as gd
    from transformers import AutoTokenizer, GroundingDinoForObjectDetection

    model = GroundingDinoForObjectDetection.from_pretrained(name).float().eval()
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

    input_ids = torch.tensor([[101, 3242, 1012, 2694, 1012, 102]], dtype=torch.long)  # [CLS] chair . tv . [SEP]
    text_token_mask, position_ids = orig(input_ids, torch.tensor([101, 102, 1012, 1029]))
    args = (torch.from_numpy(tiny.pattern((1, 3, height, width))), input_ids, torch.ones_like(input_ids),
            position_ids, torch.zeros_like(input_ids), text_token_mask)
    path = out / "grounding_dino" / "grounding_dino.onnx"
    gd.generate_masks_with_special_tokens_and_transfer_map = fed_masks
    try:
        export_to(Wrap(model), args, path,
                  ["img", "input_ids", "attention_mask", "position_ids", "token_type_ids", "text_token_mask"],
                  ["logits", "boxes"],
                  {"input_ids": {1: "num_tokens"}, "attention_mask": {1: "num_tokens"},
                   "position_ids": {1: "num_tokens"}, "token_type_ids": {1: "num_tokens"},
                   "text_token_mask": {1: "num_tokens", 2: "num_tokens"}})
        with torch.no_grad():
            ref = Wrap(model)(*args) if do_check else None
    finally:
        gd.generate_masks_with_special_tokens_and_transfer_map = orig
    if not (path.parent / (path.name + ".data")).exists():
        tiny.cast_grid_sample_grids_to_float(path)
    else:
        print("  note: weights > 2 GB, GridSample cast not applied (check the model loads in ORT)")
    describe(path)
    if do_check:
        feeds = dict(zip(["img", "input_ids", "attention_mask", "position_ids", "token_type_ids", "text_token_mask"],
                         [a.numpy() for a in args]))
        check(path, feeds, [ref[0].numpy(), ref[1].numpy()], ["logits", "boxes"])
    # The Rust side splits phrases on the bert-base-uncased ids of [CLS] [SEP] . ? (101 102
    # 1012 1029): keep the checkpoint's tokenizer only when it has that vocabulary (a folder
    # without tokenizer files can yield an empty default tokenizer).
    tok_dir = out / "grounding_dino" / "tokenizer"
    tok = ""
    try:
        t = AutoTokenizer.from_pretrained(name)
        if t.convert_tokens_to_ids(["[CLS]", "[SEP]", ".", "?"]) == [101, 102, 1012, 1029] and len(t) >= 30000:
            t.save_pretrained(str(tok_dir))
            tok = str(tok_dir / "tokenizer.json")
        else:
            print("  checkpoint tokenizer is not bert-base-uncased: not saved")
    except Exception as e:  # noqa: BLE001
        print(f"  no tokenizer ({e})")
    if not tok:
        print("  tokenizer_path left empty = the MiniLM folder's tokenizer.json (same vocabulary)")
    return {"detector": "grounding_dino",
            "grounding_dino": {"model_path": str(path), "tokenizer_path": tok, "input_height_px": height,
                               "input_width_px": width, "max_text_len": int(model.config.max_text_len)}}


# ---------------------------------------------------------------- RAM tagger (recognize-anything)
def export_ram(checkpoint, out, do_check, size, threshold, raw_logits):
    """image [1,3,384,384] (ImageNet-normalised) -> tag_logits [1,T], plus the tag list.
    RAM keeps a tag when sigmoid(logit) > its own class threshold; the Rust role has one global
    `tagger.threshold`. Unless --ram-raw-logits, the logits are shifted per class so that
    sigmoid(shifted) > `threshold` exactly when RAM would keep the tag (keep tagger.threshold at
    the same value)."""
    from ram.models import ram

    model = ram(pretrained=checkpoint, image_size=size, vit="swin_l").eval()
    cls_thr = model.class_threshold.detach().float().clamp(1e-6, 1 - 1e-6)
    shift = torch.zeros_like(cls_thr) if raw_logits else (
        torch.logit(torch.tensor(float(threshold))) - torch.logit(cls_thr))
    deleted = list(getattr(model, "delete_tag_index", []) or [])

    class Wrap(torch.nn.Module):
        def __init__(self, m):
            super().__init__()
            self.m = m
            self.register_buffer("shift", shift)
            drop = torch.zeros_like(shift)
            if deleted:
                drop[deleted] = -1e4
            self.register_buffer("drop", drop)

        def forward(self, image):  # RAM.generate_tag up to the logits
            m = self.m
            label_embed = torch.nn.functional.relu(m.wordvec_proj(m.label_embed))
            image_embeds = m.image_proj(m.visual_encoder(image))
            image_atts = torch.ones(image_embeds.size()[:-1], dtype=torch.long)
            label_embed = label_embed.unsqueeze(0).repeat(image_embeds.shape[0], 1, 1)
            tagging_embed = m.tagging_head(encoder_embeds=label_embed, encoder_hidden_states=image_embeds,
                                           encoder_attention_mask=image_atts, return_dict=False, mode="tagging")
            logits = m.fc(tagging_embed[0]).squeeze(-1)
            return logits + self.shift + self.drop

    x = torch.from_numpy(tiny.pattern((1, 3, size, size)))
    p = export_to(Wrap(model), (x,), out / "tagger" / "ram.onnx", ["image"], ["tag_logits"])
    tags = out / "tagger" / "ram_tags.txt"
    tags.write_text("\n".join(str(t) for t in model.tag_list) + "\n")
    describe(p)
    if do_check:
        with torch.no_grad():
            check(p, {"image": x.numpy()}, [Wrap(model)(x).numpy()], ["tag_logits"])
    return {"tagger": {"model_path": str(p), "tags_path": str(tags), "input_size_px": size, "threshold": threshold}}


# ---------------------------------------------------------------- main
def write_params(out, parts):
    """perception.yaml keys for the exported models (paste under perception: ros__parameters:)."""
    import json
    lines = ["# Generated by scripts/export_full_models.py: paste under `perception: ros__parameters:`",
             "# in your perception.yaml (absolute paths, so the file's location does not matter)."]
    for key, value in parts.items():
        if isinstance(value, dict):
            lines.append(f"{key}:")
            lines += [f"  {k}: {json.dumps(v)}" for k, v in value.items()]
        else:
            lines.append(f"{key}: {value}")
    (out / "perception.models.yaml").write_text("\n".join(lines) + "\n")
    print(f"wrote {out / 'perception.models.yaml'}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("models"), help="output folder (default: models)")
    ap.add_argument("--clip", metavar="ID_OR_DIR",
                    help="transformers CLIP checkpoint, e.g. laion/CLIP-ViT-H-14-laion2B-s32B-b79K (both towers)")
    ap.add_argument("--dinov2", metavar="ID_OR_DIR", help="transformers DINOv2 checkpoint, e.g. facebook/dinov2-base")
    ap.add_argument("--sam-checkpoint", metavar="PTH",
                    help="segment-anything checkpoint, e.g. sam_vit_h_4b8939.pth (not the transformers SamModel)")
    ap.add_argument("--sam-type", default="vit_h", choices=["vit_h", "vit_l", "vit_b"], help="SAM variant (default vit_h)")
    ap.add_argument("--gdino", metavar="ID_OR_DIR",
                    help="transformers Grounding DINO checkpoint, e.g. IDEA-Research/grounding-dino-tiny")
    ap.add_argument("--gdino-size", type=int, nargs=2, default=[800, 1200], metavar=("H", "W"),
                    help="static input size of the Grounding DINO graph (default 800 1200)")
    ap.add_argument("--ram-checkpoint", metavar="PTH",
                    help="RAM checkpoint (recognize-anything), e.g. ram_swin_large_14m.pth")
    ap.add_argument("--ram-size", type=int, default=384, help="RAM input side (default 384)")
    ap.add_argument("--ram-threshold", type=float, default=0.68,
                    help="global tagger.threshold the per-class thresholds are folded into (default 0.68)")
    ap.add_argument("--ram-raw-logits", action="store_true",
                    help="export RAM's raw logits (the global tagger.threshold then replaces RAM's class thresholds)")
    ap.add_argument("--check", action="store_true",
                    help="compare onnxruntime (CPU) with torch on the dummy inputs (slow for ViT-H)")
    a = ap.parse_args(argv)
    if not any([a.clip, a.dinov2, a.sam_checkpoint, a.gdino, a.ram_checkpoint]):
        ap.error("nothing to export: give at least one of --clip, --dinov2, --sam-checkpoint, --gdino, --ram-checkpoint")
    out = a.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    parts = {}
    if a.clip:
        print(f"CLIP towers from {a.clip}")
        parts.update(export_clip(a.clip, out, a.check))
    if a.dinov2:
        print(f"DINOv2 from {a.dinov2}")
        parts.update(export_dinov2(a.dinov2, out, a.check))
    if a.sam_checkpoint:
        print(f"SAM {a.sam_type} from {a.sam_checkpoint}")
        parts.update(export_sam(a.sam_checkpoint, a.sam_type, out, a.check))
    if a.gdino:
        print(f"Grounding DINO from {a.gdino}")
        parts.update(export_grounding_dino(a.gdino, out, a.check, *a.gdino_size))
    if a.ram_checkpoint:
        print(f"RAM from {a.ram_checkpoint}")
        parts.update(export_ram(a.ram_checkpoint, out, a.check, a.ram_size, a.ram_threshold, a.ram_raw_logits))
    write_params(out, parts)


if __name__ == "__main__":
    main()
