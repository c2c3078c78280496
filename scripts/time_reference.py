#!/usr/bin/env python3
"""Times the reference implementation's own code (YoungSeng/UnifiedGesture, commit 8a40541) on
the shapes `unigesture bench` uses, with random weights, so both columns of the speed table come
from one sitting on one machine. Needs PyTorch (installed by hand; never in CI) and an extracted
snapshot of the reference:

    python3 -m venv /tmp/tv && /tmp/tv/bin/pip install torch numpy scipy pyyaml easydict einops
    REF=<extracted snapshot> THREADS=2 [FIGURES=denoiser,train,wavlm,bvh] \
        /tmp/tv/bin/python scripts/time_reference.py [ZEGGS.bvh]

(the reference's model package imports yaml, easydict and einops at load time, and its BVH
utilities scipy).

Prints one JSON object per figure: {"figure", "ms", "runs"} (the median of the runs).
- denoiser step: `MDM` (`cross_local_attention3_style1`, latent 256, 8 layers, feed-forward 1024,
  4 heads, 363-d input, 1024-d audio, 6 seed frames), eval mode, 36 frames, batch 1 and 8;
- training step: the same model, batch 64, forward, the reference's MSE on x0, backward, AdamW;
- WavLM Large (the reference's `WavLM` class, WavLM-Large configuration), 10 s and 60 s of speech;
- BVH parse and forward kinematics of a take with the reference's loader
  (`utils/BVH_mod.load`; `Animation.positions_global` of `utils/BVH.load`'s animation).
"""
import json
import os
import statistics
import sys
import time
import types
from pathlib import Path

import numpy as np

REF = Path(os.environ.get("REF", "/tmp/ref")).resolve()
THREADS = int(os.environ.get("THREADS", "2"))
# Which groups of figures to time: any of denoiser, train, wavlm, bvh (default: all).
FIGURES = set(os.environ.get("FIGURES", "denoiser,train,wavlm,bvh").split(","))


def median_ms(f, runs, warmup=2):
    for _ in range(warmup):
        f()
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        f()
        times.append((time.perf_counter() - t) * 1e3)
    return statistics.median(times)


def report(figure, ms, runs):
    print(json.dumps({"figure": figure, "ms": round(ms, 3), "runs": runs}), flush=True)


def shims():
    for name, value in (("int", int), ("float", float), ("bool", bool)):
        if not hasattr(np, name):
            setattr(np, name, value)
    m = types.ModuleType("numpy.core.umath_tests")
    m.matrix_multiply = np.matmul
    sys.modules["numpy.core.umath_tests"] = m


def main():
    import torch
    torch.set_num_threads(THREADS)
    shims()
    os.chdir(REF / "diffusion_latent")
    sys.path[:0] = [str(REF / "diffusion_latent"), str(REF / "diffusion_latent/model"), str(REF / "utils")]
    from model.mdm import MDM
    torch.manual_seed(0)
    model = MDM(modeltype="", njoints=363, nfeats=1, translation=True, pose_rep="rot6d", glob=True, glob_rot=True,
                cond_mode="cross_local_attention3_style1", action_emb="tensor", audio_feat="wavlm", arch="trans_enc",
                latent_dim=256, ff_size=1024, num_layers=8, n_seed=6, cond_mask_prob=0.1)

    def inputs(b):
        y = {"audio": torch.randn(b, 36, 1024), "style": torch.zeros(b, 7), "seed": torch.randn(b, 363, 1, 6),
             "mask_local": torch.ones(b, 36).bool(), "mask": torch.ones(b, 1, 1, 36).bool()}
        y["style"][:, 2] = 1
        return torch.randn(b, 363, 1, 36), torch.randint(0, 1000, (b,)), y

    model.eval()
    with torch.no_grad():
        for b in (1, 8) if "denoiser" in FIGURES else ():
            x, t, y = inputs(b)
            report(f"denoiser step, paper size, batch {b}", median_ms(lambda: model(x, t, y), 30), 30)
    model.train()
    optimiser = torch.optim.AdamW(model.parameters(), lr=3e-5)
    x, t, y = inputs(64)

    def step():
        optimiser.zero_grad()
        loss = ((model(x, t, y) - x) ** 2).mean()
        loss.backward()
        optimiser.step()

    if "train" in FIGURES:
        report("training step, paper size, batch 64 (forward, MSE, backward, AdamW)", median_ms(step, 5, 1), 5)

    sys.path.insert(0, str(REF / "diffusion_latent/WavLM"))
    from WavLM import WavLM, WavLMConfig
    cfg = WavLMConfig({"extractor_mode": "layer_norm", "encoder_layers": 24, "encoder_embed_dim": 1024,
                       "encoder_ffn_embed_dim": 4096, "encoder_attention_heads": 16, "layer_norm_first": True,
                       "conv_bias": True, "normalize": True, "relative_position_embedding": True,
                       "num_buckets": 320, "max_distance": 800, "gru_rel_pos": True})
    wavlm = WavLM(cfg).eval()
    with torch.no_grad():
        for seconds in (10, 60) if "wavlm" in FIGURES else ():
            wav = torch.randn(1, 16000 * seconds) * 0.1  # one pass over the whole file, as the class takes it
            report(f"WavLM Large, {seconds} s of speech", median_ms(lambda: wavlm.extract_features(wav), 3, 1), 3)

    bvh = Path(sys.argv[1]) if len(sys.argv) > 1 else REF.parent / "shared/data/zeggs/067_Speech_2_x_1_0.bvh"
    if not bvh.is_file():
        bvh = Path("/work/shared/data/zeggs/067_Speech_2_x_1_0.bvh")
    if bvh.is_file() and "bvh" in FIGURES:
        import Animation
        import BVH
        import BVH_mod
        report(f"BVH parse, {bvh.name}", median_ms(lambda: BVH_mod.load(str(bvh)), 5, 1), 5)
        anim = BVH.load(str(bvh))[0]  # BVH_mod keeps Euler arrays; BVH gives the Quaternions FK needs
        report(f"forward kinematics, {bvh.name}", median_ms(lambda: Animation.positions_global(anim), 5, 1), 5)


if __name__ == "__main__":
    main()
