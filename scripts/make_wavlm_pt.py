#!/usr/bin/env python3
"""Writes the PyTorch-format WavLM fixtures of crates/ug-models/tests/golden/wavlm/ from the
golden safetensors models, without needing torch: the files follow torch.save's zip layout
(archive/data.pkl, archive/data/N, archive/version, archive/byteorder), with tensors pickled as
torch._utils._rebuild_tensor_v2 over persistent FloatStorage records, as torch itself writes.

- base_like.microsoft.pt: Microsoft's WavLM-Large.pt layout, {"cfg": {...}, "model": state
  dict in the original unilm names};
- large_like.hub/pytorch_model.bin + config.json: a model-hub folder, state dict with
  weight_g / weight_v names.

Run from the repository root: python3 scripts/make_wavlm_pt.py
"""
import collections
import json
import pickle
import struct
import sys
import types
import zipfile
from pathlib import Path

OUT = Path("crates/ug-models/tests/golden/wavlm")

# Stand-ins for the torch globals the pickle names, so the stock pickler can write them.
torch = types.ModuleType("torch")
utils = types.ModuleType("torch._utils")
sys.modules["torch"], sys.modules["torch._utils"] = torch, utils


def _rebuild_tensor_v2(*args):
    raise NotImplementedError


_rebuild_tensor_v2.__module__ = "torch._utils"
utils._rebuild_tensor_v2 = _rebuild_tensor_v2
torch._utils = utils


class FloatStorage:
    pass


FloatStorage.__module__ = "torch"
torch.FloatStorage = FloatStorage


class Storage:
    def __init__(self, key, numel):
        self.key, self.numel = key, numel


class Tensor:
    def __init__(self, key, shape):
        self.key, self.shape = key, shape

    def __reduce__(self):
        numel, stride = 1, []
        for d in reversed(self.shape):
            stride.insert(0, numel)
            numel *= d
        storage = Storage(self.key, numel)
        return (_rebuild_tensor_v2, (storage, 0, tuple(self.shape), tuple(stride), False, collections.OrderedDict()))


class Pickler(pickle.Pickler):
    def persistent_id(self, obj):
        if isinstance(obj, Storage):
            return ("storage", FloatStorage, obj.key, "cpu", obj.numel)
        return None


def read_safetensors(path):
    b = path.read_bytes()
    n = struct.unpack("<Q", b[:8])[0]
    header = json.loads(b[8 : 8 + n])
    out = {}
    for k, v in header.items():
        if k == "__metadata__":
            continue
        start, end = v["data_offsets"]
        assert v["dtype"] == "F32"
        out[k] = (v["shape"], b[8 + n + start : 8 + n + end])
    return out


def save(path, obj_of, tensors):
    """obj_of(make_tensor) builds the object; tensors maps names to (shape, bytes)."""
    records = {}

    def make(name):
        key = str(len(records))
        shape, data = tensors[name]
        records[key] = data
        return Tensor(key, shape)

    obj = obj_of(make)
    import io

    buf = io.BytesIO()
    Pickler(buf, protocol=2).dump(obj)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as z:
        z.writestr("archive/data.pkl", buf.getvalue())
        z.writestr("archive/byteorder", "little")
        for key, data in records.items():
            z.writestr(f"archive/data/{key}", data)
        z.writestr("archive/version", "3\n")


def to_microsoft(k):
    k = k.replace("encoder.pos_conv_embed.conv.parametrizations.weight.original0", "encoder.pos_conv.0.weight_g")
    k = k.replace("encoder.pos_conv_embed.conv.parametrizations.weight.original1", "encoder.pos_conv.0.weight_v")
    k = k.replace("encoder.pos_conv_embed.conv.", "encoder.pos_conv.0.")
    if k.startswith("feature_extractor.conv_layers."):
        n, tail = k[len("feature_extractor.conv_layers.") :].split(".", 1)
        # Group norm (the Base layout) sits at index 2 of the layer's Sequential.
        tail = tail.replace("conv.", "0.").replace("layer_norm.", "2.")
        return f"feature_extractor.conv_layers.{n}.{tail}"
    if k == "masked_spec_embed":
        return "mask_emb"
    for a, b in [("feature_projection.layer_norm.", "layer_norm."), ("feature_projection.projection.", "post_extract_proj.")]:
        if k.startswith(a):
            return b + k[len(a) :]
    if k.startswith("encoder.layers."):
        for a, b in [
            (".attention.gru_rel_pos_linear.", ".self_attn.grep_linear."),
            (".attention.gru_rel_pos_const", ".self_attn.grep_a"),
            (".attention.rel_attn_embed.", ".self_attn.relative_attention_bias."),
            (".attention.", ".self_attn."),
            (".final_layer_norm.", ".FINAL."),
            (".layer_norm.", ".self_attn_layer_norm."),
            (".FINAL.", ".final_layer_norm."),
            (".feed_forward.intermediate_dense.", ".fc1."),
            (".feed_forward.output_dense.", ".fc2."),
        ]:
            k = k.replace(a, b)
    return k


def main():
    base = read_safetensors(OUT / "base_like.model.safetensors")
    cfg = json.loads((OUT / "base_like.config.json").read_text())
    ms = {to_microsoft(k): v for k, v in base.items()}
    conv = " + ".join(f"[({d},{k},{s})]" for d, k, s in zip(cfg["conv_dim"], cfg["conv_kernel"], cfg["conv_stride"]))
    ms_cfg = {
        "extractor_mode": "default",
        "encoder_layers": cfg["num_hidden_layers"],
        "encoder_embed_dim": cfg["hidden_size"],
        "encoder_ffn_embed_dim": cfg["intermediate_size"],
        "encoder_attention_heads": cfg["num_attention_heads"],
        "activation_fn": "gelu",
        "layer_norm_first": False,
        "conv_feature_layers": conv,
        "conv_bias": cfg["conv_bias"],
        "feature_grad_mult": 1.0,
        "normalize": False,
        "dropout": 0.1,
        "conv_pos": cfg["num_conv_pos_embeddings"],
        "conv_pos_groups": cfg["num_conv_pos_embedding_groups"],
        "relative_position_embedding": True,
        "num_buckets": cfg["num_buckets"],
        "max_distance": cfg["max_bucket_distance"],
        "gru_rel_pos": True,
    }
    save(
        OUT / "base_like.microsoft.pt",
        lambda t: {"cfg": ms_cfg, "model": collections.OrderedDict((k, t(k)) for k in sorted(ms))},
        ms,
    )

    large = read_safetensors(OUT / "large_like.model.safetensors")
    hub = {
        k.replace("parametrizations.weight.original0", "weight_g").replace("parametrizations.weight.original1", "weight_v"): v
        for k, v in large.items()
    }
    folder = OUT / "large_like.hub"
    folder.mkdir(exist_ok=True)
    (folder / "config.json").write_text((OUT / "large_like.config.json").read_text())
    save(folder / "pytorch_model.bin", lambda t: collections.OrderedDict((k, t(k)) for k in sorted(hub)), hub)
    print("wrote", OUT / "base_like.microsoft.pt", "and", folder)


if __name__ == "__main__":
    main()
