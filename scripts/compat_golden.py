#!/usr/bin/env python3
"""The released-layout fixture and the end-to-end compat golden, made with the reference
implementation's own code (YoungSeng/UnifiedGesture, commit 8a40541) and PyTorch.

It builds small random-weight models with the reference's classes — the retargeting networks of
both topologies (`AE`, `StaticEncoder`, kernel 3), the diffusion denoiser (`MDM`,
`cross_local_attention3_style1`, latent 64, 2 layers), the codebook (`VQVAE_ulr`, width 32) —
and saves them exactly where and how the released files are laid out, beside the project's small
WavLM in Microsoft's `WavLM-Large.pt` format, random normalisation statistics and skeleton files
taken from the project's synthetic corpus. Then it runs the reference's inference path on 10 s of
a synthetic speech signal (the sampler of `diffusion_latent/sample.py`: WavLM per window, DDPM
over 1000 steps, zero seed and one-frame blend, the upper body through the codebook, the style
3 × Relaxed; then the retargeting decoder, the statistics and the BVH writer of
`retargeting/`), with the diffusion noise drawn from the stream `unigesture generate --seed
123456` draws (ChaCha8, Box–Muller) so the two can be compared number for number.

Nothing of the reference is written out: only the models' numbers, the statistics, the speech
and the reference's outputs (BVH text and latents).

    REF=<extracted snapshot> SYNTH=<synth folder> python scripts/compat_golden.py OUT
    REF=… SYNTH=… PAPER_SIZE=1 python scripts/compat_golden.py OUT   # released/ only

With PAPER_SIZE=1 the models have the released sizes instead (random weights: kernel 15, the
denoiser of the paper's configuration, the codebook of codebook.yml, a WavLM-Large-sized
WavLM, 1.3 GB in all) and only `released/` is written: what `unigesture bench released`
imports and generates with.

SYNTH is a folder made by `unigesture synth` (its trinity/ and zeggs/ takes give the skeleton
files). OUT receives `released/` (the download's layout) and `golden/` (the reference's outputs).
"""
import json
import os
import subprocess
import sys
import types
import wave
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REF = Path(os.environ.get("REF", "/tmp/ref")).resolve()
SEED_FRAMES, WINDOW, NEW = 6, 36, 30
LATENT, X_DIM = 112, 16 * 7 * 3 + 27
WAVLM = HERE.parent / "crates/ug-models/tests/golden/wavlm/base_like.microsoft.pt"
DIFFUSION = "diffusion_latent/experiments/256_seed_6_aux_model001700000_reinforce_diffusion_onlydiff_gradnorm0.1_lr1e-7_max0_seed0/ckpt/diffusion_epoch_1.pt"
CODEBOOK = "codebook/result/train_codebook_upper_lower_root_downsample2/codebook_checkpoint_best.bin"
RETARGET = "retargeting/my_model_new_3"
DATASET = "retargeting/datasets/Mixamo_new_2"
NAMES = ["Trinity", "ZEGGS"]
PAPER = os.environ.get("PAPER_SIZE") == "1"
KERNEL = "15" if PAPER else "3"
WAVLM_LARGE = {"extractor_mode": "layer_norm", "encoder_layers": 24, "encoder_embed_dim": 1024,
               "encoder_ffn_embed_dim": 4096, "encoder_attention_heads": 16, "layer_norm_first": True,
               "conv_bias": True, "normalize": True, "relative_position_embedding": True, "num_buckets": 320,
               "max_distance": 800, "gru_rel_pos": True, "conv_pos": 128, "conv_pos_groups": 16}


# ---------------------------------------------------------------- the noise stream (Rust's)
M64 = (1 << 64) - 1


def seed_words(seed):
    """rand_core's seed_from_u64: eight PCG32 outputs."""
    words = []
    for _ in range(8):
        seed = (seed * 0x5851F42D4C957F2D + 0xA17654E46FBE17F3) & M64
        xs = (((seed >> 18) ^ seed) >> 27) & 0xFFFFFFFF
        rot = seed >> 59
        words.append(((xs >> rot) | (xs << ((32 - rot) & 31))) & 0xFFFFFFFF)
    return words


def chacha8_blocks(key, start, count):
    ctr = np.arange(start, start + count, dtype=np.uint64)
    init = [np.full(count, w, dtype=np.uint32) for w in (0x61707865, 0x3320646E, 0x79622D32, 0x6B206574)]
    init += [np.full(count, k, dtype=np.uint32) for k in key]
    init += [(ctr & np.uint64(0xFFFFFFFF)).astype(np.uint32), (ctr >> np.uint64(32)).astype(np.uint32)]
    init += [np.zeros(count, np.uint32), np.zeros(count, np.uint32)]
    x = [v.copy() for v in init]

    def rotl(v, n):
        return (v << np.uint32(n)) | (v >> np.uint32(32 - n))

    def qr(a, b, c, d):
        x[a] += x[b]; x[d] ^= x[a]; x[d] = rotl(x[d], 16)
        x[c] += x[d]; x[b] ^= x[c]; x[b] = rotl(x[b], 12)
        x[a] += x[b]; x[d] ^= x[a]; x[d] = rotl(x[d], 8)
        x[c] += x[d]; x[b] ^= x[c]; x[b] = rotl(x[b], 7)

    for _ in range(4):
        qr(0, 4, 8, 12); qr(1, 5, 9, 13); qr(2, 6, 10, 14); qr(3, 7, 11, 15)
        qr(0, 5, 10, 15); qr(1, 6, 11, 12); qr(2, 7, 8, 13); qr(3, 4, 9, 14)
    return np.stack([x[i] + init[i] for i in range(16)], axis=1)


class ChaCha8:
    """rand_chacha's ChaCha8Rng::seed_from_u64, drawn as ug_models::diffusion::normal draws."""

    def __init__(self, seed):
        self.key, self.word = seed_words(seed), 0

    def _u32(self, n):
        b0, b1 = self.word // 16, (self.word + n + 15) // 16
        w = chacha8_blocks(self.key, b0, b1 - b0).reshape(-1)
        off = self.word - b0 * 16
        self.word += n
        return w[off:off + n]

    def f64(self, n):
        w = self._u32(2 * n).astype(np.uint64)
        v = w[0::2] | (w[1::2] << np.uint64(32))
        return (v >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))

    def normal(self, n):
        pairs = (n + 1) // 2
        u = self.f64(2 * pairs)
        r = np.sqrt(-2.0 * np.log(np.maximum(u[0::2], 1e-300)))
        out = np.empty(2 * pairs)
        out[0::2], out[1::2] = r * np.cos(2 * np.pi * u[1::2]), r * np.sin(2 * np.pi * u[1::2])
        return out[:n].astype(np.float32)


# ---------------------------------------------------------------- shims
def shim_numpy():
    for name, value in (("int", int), ("float", float), ("bool", bool)):
        if not hasattr(np, name):
            setattr(np, name, value)
    m = types.ModuleType("numpy.core.umath_tests")
    m.matrix_multiply = np.matmul
    sys.modules["numpy.core.umath_tests"] = m


def retarget_args(argv=()):
    os.chdir(REF / "retargeting")
    sys.path[:0] = [str(REF / "retargeting"), str(REF / "utils"), str(REF / "retargeting/utils")]
    shim_numpy()
    import option_parser
    return option_parser.get_parser().parse_args(list(argv))


# ---------------------------------------------------------------- phase 1: retargeting models
def phase_retarget_models(out):
    import torch
    args = retarget_args(["--kernel_size", KERNEL])
    from datasets.bvh_parser import BVH_file
    from models.enc_and_dec import AE, StaticEncoder
    from models.skeleton import build_edge_topology
    rel = out / "released"
    for i, name in enumerate(NAMES):
        torch.manual_seed(20 + i)
        file = BVH_file(str(rel / DATASET / "std_bvhs" / f"{name}.bvh"))
        edges = build_edge_topology(file.topology, torch.zeros((len(file.topology), 3)))
        ae, st = AE(args, topology=edges), StaticEncoder(args, edges)
        with torch.no_grad():
            for m in (ae, st):
                for p in m.parameters():
                    if p.requires_grad:  # masks and pooling matrices are not trained
                        p.add_(0.1 * torch.randn_like(p))
        folder = rel / RETARGET / "models" / f"topology{i}" / "16000"
        folder.mkdir(parents=True, exist_ok=True)
        torch.save(ae.state_dict(), folder / "auto_encoder.pt")
        torch.save(st.state_dict(), folder / "static_encoder.pt")
        torch.save(torch.tensor([[file.get_height()]], dtype=torch.float), folder / "height.pt")
    (rel / RETARGET / "para.txt").write_text(f"train.py --kernel_size {KERNEL}\n")


# ---------------------------------------------------------------- phase 2: diffusion + codebook
def stub_parse_args():
    from easydict import EasyDict
    m = types.ModuleType("configs.parse_args")
    m.parse_args = lambda: EasyDict(gpu="0", no_cuda=["0"], config="", train=False)
    pkg = types.ModuleType("configs")
    pkg.parse_args = m
    sys.modules["configs"], sys.modules["configs.parse_args"] = pkg, m


def phase_diffusion(out):
    import torch
    import torch.nn as nn
    import torch.nn.functional as F
    import yaml
    from easydict import EasyDict
    torch.set_num_threads(4)
    os.chdir(REF / "diffusion_latent")
    sys.path[:0] = [str(REF / "diffusion_latent"), str(REF / "diffusion_latent/model"), str(REF / "codebook"), str(REF)]
    stub_parse_args()
    shim_numpy()
    from model.mdm import MDM
    from utils_.model_util import create_gaussian_diffusion
    import diffusion.gaussian_diffusion as gd
    import models.bottleneck as bottleneck
    import models.vqvae as vqvae
    bottleneck.mydevice = vqvae.mydevice = torch.device("cpu")
    sys.path.insert(0, str(REF / "diffusion_latent/WavLM"))
    from WavLM import WavLM, WavLMConfig

    rel = out / "released"
    # WavLM: the project's small model in Microsoft's format, where the reference reads it.
    target = rel / "diffusion_latent/wavlm_cache/WavLM-Large.pt"
    target.parent.mkdir(parents=True, exist_ok=True)
    if PAPER:
        torch.manual_seed(29)
        cfg = WavLMConfig(WAVLM_LARGE)
        wavlm = WavLM(cfg)
        torch.save({"cfg": dict(vars(cfg)), "model": wavlm.state_dict()}, target)
    else:
        ckpt = torch.load(WAVLM, map_location="cpu", weights_only=False)
        wavlm = WavLM(WavLMConfig(ckpt["cfg"]))
        wavlm.load_state_dict(ckpt["model"])
        target.write_bytes(WAVLM.read_bytes())
    wavlm.eval()
    dims = wavlm.cfg.encoder_embed_dim

    # The denoiser, its audio map taking the WavLM's width.
    torch.manual_seed(30)
    model = MDM(modeltype="", njoints=X_DIM, nfeats=1, translation=True, pose_rep="rot6d", glob=True,
                glob_rot=True, cond_mode="cross_local_attention3_style1", action_emb="tensor", audio_feat="wavlm",
                arch="trans_enc", latent_dim=256 if PAPER else 64, ff_size=1024 if PAPER else 128,
                num_layers=8 if PAPER else 2, n_seed=SEED_FRAMES, cond_mask_prob=0.1)
    model.WavEncoder.audio_feature_map = nn.Linear(dims, 64)
    with torch.no_grad():
        for key, p in model.named_parameters():
            if "norm" in key:
                p.add_(0.05 * torch.randn_like(p))
    model.eval()
    path = rel / DIFFUSION
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(model.state_dict(), path)
    if PAPER:
        with open(REF / "codebook/configs/codebook.yml") as f:
            config = EasyDict(yaml.safe_load(f))
        vq = vqvae.VQVAE_ulr(config.VQVAE, 7 * 16)
        path = rel / CODEBOOK
        path.parent.mkdir(parents=True, exist_ok=True)
        torch.save({"args": config, "epoch": 1, "model_dict": nn.DataParallel(vq).state_dict()}, path)
        return

    # The codebook: VQVAE_ulr of the config's classes, narrow.
    with open(REF / "codebook/configs/codebook.yml") as f:
        config = EasyDict(yaml.safe_load(f))
    config.VQVAE.width = config.VQVAE.emb_width = 32
    config.VQVAE.l_bins = 64
    # The speech: 10 s, 16 kHz, 16-bit.
    rng = np.random.default_rng(5)
    t = np.arange(160000) / 16000.0
    envelope = 0.5 + 0.5 * np.sin(2 * np.pi * 3.1 * t) ** 2
    signal = envelope * (0.3 * np.sin(2 * np.pi * 180 * t + 2 * np.sin(2 * np.pi * 0.7 * t))
                         + 0.15 * np.sin(2 * np.pi * 410 * t)) + 0.02 * rng.standard_normal(t.size)
    pcm = np.clip(np.round(signal * 32767), -32768, 32767).astype(np.int16)
    gold = out / "golden"
    gold.mkdir(parents=True, exist_ok=True)
    with wave.open(str(gold / "speech.wav"), "wb") as w:
        w.setnchannels(1); w.setsampwidth(2); w.setframerate(16000); w.writeframes(pcm.tobytes())
    audio = pcm.astype(np.float32) / 32768.0

    # The reference's sampler with its noise drawn from the Rust stream.
    stream = ChaCha8(123456)

    class Noise:
        calls = 0

        def __getattr__(self, key):
            return getattr(torch, key)

        def randn(self, *shape, device=None):
            Noise.calls = 0
            return torch.from_numpy(stream.normal(int(np.prod(shape)))).reshape(shape)

        def randn_like(self, x):
            Noise.calls += 1
            if Noise.calls == 1000:  # the step to x0, masked out: Rust draws nothing there
                return torch.zeros_like(x)
            return torch.from_numpy(stream.normal(x.numel())).reshape(x.shape)

    gd.th = Noise()
    diffusion = create_gaussian_diffusion()
    n_frames = int(audio.shape[0] * 7.5 // 16000)
    windows = n_frames // NEW
    block = int(NEW * 16000 / 7.5)
    audio = audio[:windows * block]
    blocks = torch.from_numpy(audio).reshape(windows, block).transpose(0, 1)
    y = {"mask": torch.ones([1, 1, 1, windows * NEW]).bool(),
         "style": torch.as_tensor([[0, 0, 0, 0, 0, 3, 0]]).float(),
         "mask_local": torch.ones(1, WINDOW).bool()}
    pad = int(SEED_FRAMES * 16000 / 7.5)
    outs, features, raw = [], [], []
    with torch.no_grad():
        for i in range(windows):
            if i == 0:
                wav = torch.cat((torch.zeros([pad, 1]), blocks[:, 0:1]), 0)
                y["seed"] = torch.zeros([1, X_DIM, 1, SEED_FRAMES])
            else:
                wav = torch.cat((blocks[-pad:, i - 1:i], blocks[:, i:i + 1]), 0)
                y["seed"] = outs[-1][..., -SEED_FRAMES:]
            rep = wavlm.extract_features(wav.transpose(0, 1))[0]
            rep = F.interpolate(rep.transpose(1, 2), size=WINDOW, align_corners=True, mode="linear").transpose(1, 2)
            features.append(rep[0].numpy())
            y["audio"] = rep
            sample = diffusion.p_sample_loop(model, (1, X_DIM, 1, WINDOW), clip_denoised=False, model_kwargs={"y": y},
                                             skip_timesteps=0, init_image=None, progress=False, dump_steps=None,
                                             noise=None, const_noise=False, num_timesteps=1000)
            raw.append(sample[0, :, 0].numpy().T.copy())
            if outs:
                last = outs[-1][..., -SEED_FRAMES:]
                outs[-1] = outs[-1][..., :-SEED_FRAMES]
                sample[..., 0] = last[..., 0] * 1 / 2 + sample[..., 0] * 1 / 2
            outs.append(sample)
        outs[-1] = outs[-1][..., :-SEED_FRAMES]
        seq = torch.cat(outs, -1)[0, :, 0]  # (363, frames)
    torch.manual_seed(40)
    vq = vqvae.VQVAE_ulr(config.VQVAE, 7 * 16)
    vq.eval()
    x = seq[:LATENT].unsqueeze(0)  # (1, 112, frames)
    upper = x[0].transpose(1, 0)[..., 16 * 2:-16 * 1].unsqueeze(0).float()
    # Codebooks redrawn until every frame's nearest code is clearly nearer than the next one, so
    # that an argmin cannot flip under another summation order.
    for draw in range(200):
        codebook_rng = torch.Generator().manual_seed(41 + draw)
        with torch.no_grad():
            for part in (vq.VQVAE_1, vq.VQVAE_2, vq.VQVAE_3):
                k = part.bottleneck.level_blocks[0].k
                k.copy_(torch.randn(k.shape, generator=codebook_rng) * 0.5)
                part.bottleneck.level_blocks[0].init = True
            codes, distance = vq.get_code(upper)
        d = torch.sort(distance[0].reshape(-1, distance[0].shape[-1]), dim=-1).values
        gap = float((d[:, 1] - d[:, 0]).min())
        if gap >= 0.05:
            break
    assert gap >= 0.05, f"no codebook draw separates the codes ({gap})"
    with torch.no_grad():
        recon = vq.code_2_pose(codes)  # (1, frames, 64)
        latent = torch.cat((x[:, :32], recon.transpose(1, 2), x[:, -16:]), 1)
    wrapped = nn.DataParallel(vq)
    path = rel / CODEBOOK
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"args": config, "epoch": 1, "model_dict": wrapped.state_dict()}, path)
    np.save(gold / "latent.npy", np.ascontiguousarray(latent[0].numpy().T, np.float32))  # (frames, 112)
    np.save(gold / "spliced.npy", np.ascontiguousarray(seq.numpy().T, np.float32))  # (frames, 363)
    np.save(gold / "windows.npy", np.stack(raw).astype(np.float32))  # (windows, 36, 363)
    np.save(gold / "wavlm.npy", np.stack(features).astype(np.float32))  # (windows, 36, dims)
    np.save(gold / "codes.npy", codes[0][0].numpy().astype(np.int64))
    print(f"windows {windows}, code gap {gap:.4f}, latent |max| {float(latent.abs().max()):.3f}")


# ---------------------------------------------------------------- phase 3: decode to BVH
def phase_decode(out):
    import torch
    args = retarget_args(["--kernel_size", KERNEL])
    from datasets.bvh_parser import BVH_file
    from datasets.bvh_writer import BVH_writer
    from models.enc_and_dec import AE, StaticEncoder
    from models.skeleton import build_edge_topology
    rel, gold = out / "released", out / "golden"
    latent = torch.from_numpy(np.load(gold / "latent.npy").T.copy()).unsqueeze(0)
    for i, name in enumerate(NAMES):
        file = BVH_file(str(rel / DATASET / "std_bvhs" / f"{name}.bvh"))
        edges = build_edge_topology(file.topology, torch.zeros((len(file.topology), 3)))
        ae, st = AE(args, topology=edges), StaticEncoder(args, edges)
        folder = rel / RETARGET / "models" / f"topology{i}" / "16000"
        ae.load_state_dict(torch.load(folder / "auto_encoder.pt"))
        st.load_state_dict(torch.load(folder / "static_encoder.pt"))
        ae.eval(); st.eval()
        offsets = torch.tensor(file.offset, dtype=torch.float).unsqueeze(0)
        mean = torch.tensor(np.load(rel / DATASET / "mean_var" / f"{name}_mean.npy")).unsqueeze(0)
        std = torch.tensor(np.load(rel / DATASET / "mean_var" / f"{name}_var.npy")).unsqueeze(0)
        with torch.no_grad():
            repr_ = st(offsets)
            res = ae.dec(latent, [repr_[p][[0]] for p in range(args.num_layers + 1)])
            denorm = res * std + mean
        np.save(gold / f"{name.lower()}_motion.npy", np.ascontiguousarray(denorm[0].numpy().T, np.float32))  # (frames, C)
        BVH_writer(file.edges, file.names).write_raw(denorm[0].clone(), "quaternion", str(gold / f"{name.lower()}.bvh"))


# ---------------------------------------------------------------- the released folder's data files
def write_data_files(out, synth):
    rel = out / "released"
    rng = np.random.default_rng(7)
    for name in NAMES:
        src = sorted((synth / name.lower()).glob("*.bvh"))[0]
        lines = src.read_text().splitlines()
        m = lines.index("MOTION")
        folder = rel / DATASET / "std_bvhs"
        folder.mkdir(parents=True, exist_ok=True)
        frames = lines[m + 3:m + 3 + 8]
        text = lines[:m] + ["MOTION", "Frames: 8", lines[m + 2]] + frames
        (folder / f"{name}.bvh").write_text("\n".join(text) + "\n")
        joints = 26 if name == "Trinity" else 27
        c = 4 * (joints - 1) + 3
        mean = np.zeros((c, 1), np.float32)
        mean[:-3:4] = 0.95
        mean[:-3] += (0.05 * rng.standard_normal((c - 3, 1))).astype(np.float32)
        mean[-3:, 0] = [2.0, 88.0, 30.0]
        std = (0.05 + 0.1 * rng.random((c, 1))).astype(np.float32)
        std[-3:, 0] = [10.0, 1.5, 20.0]
        folder = rel / DATASET / "mean_var"
        folder.mkdir(parents=True, exist_ok=True)
        np.save(folder / f"{name}_mean.npy", mean)
        np.save(folder / f"{name}_var.npy", std)


def main():
    if len(sys.argv) == 3 and sys.argv[1].startswith("--phase="):
        out = Path(sys.argv[2]).resolve()
        {"retarget": phase_retarget_models, "diffusion": phase_diffusion, "decode": phase_decode}[
            sys.argv[1].split("=")[1]](out)
        return
    out = Path(sys.argv[1]).resolve()
    synth = Path(os.environ["SYNTH"]).resolve()
    write_data_files(out, synth)
    for phase in ("retarget", "diffusion") if PAPER else ("retarget", "diffusion", "decode"):
        subprocess.run([sys.executable, __file__, f"--phase={phase}", str(out)], check=True)
    if PAPER:
        return
    (out / "golden" / "README.json").write_text(json.dumps({"reference": "YoungSeng/UnifiedGesture 8a40541",
                                                             "seed": 123456, "sampler": "ddpm-1000"}, indent=1))


if __name__ == "__main__":
    main()
