"""Golden values for ug-eval's metrics, computed independently with numpy, scipy and scikit-learn
from the GENEA / Bailando / reference formulas (SPEC.md §9).

    pip install numpy scipy scikit-learn
    python3 scripts/golden_metrics.py > crates/ug-eval/tests/golden/metrics.json

The inputs (three prediction/ground-truth pairs of 9-joint motions, two feature sets, onset
lists) are made here from a seeded generator and written into the JSON beside the outputs, so
the Rust tests read the same numbers. Implementations:
- CCA: sklearn.cross_decomposition.CCA(n_components=1) (the reference's iterative solver) and a
  numpy closed form (largest singular value of Rxx^-1/2 Rxy Ryy^-1/2, eigenvalues below 1e-10 of
  the largest dropped), after dropping dimensions with std <= 1e-8.
- Fréchet distance: scipy.linalg.sqrtm of the covariance product (the reference's way).
- Kinetic features: the Bailando loops written out literally, both with the correct acceleration
  and with the reference's precedence bug.
- Jerk/acceleration: numpy.diff of order 3 and 2.
- Speed histograms: numpy.histogram with edges np.arange(0, 59.05, 0.05) rounded to the grid.
- Beat alignment: scipy.ndimage.gaussian_filter1d(sigma=5) and scipy.signal.argrelextrema(np.less).
- Foot skating: the definition in ug-eval's skating module (2.5 cm contact band over each
  foot's lowest point, horizontal speed at 30 fps).
"""
import json
import sys

import numpy as np
import scipy.linalg
import scipy.ndimage
import scipy.signal
from sklearn.cross_decomposition import CCA

NAMES = ["Hips", "LeftUpLeg_virtual", "Spine", "LeftHand", "RightShoulder", "RightHand",
         "LeftFoot", "RightFoot", "Head"]
J = len(NAMES)


def motion(rng, frames):
    """Smooth random motion in cm: sums of sinusoids around a rest pose, feet mostly planted."""
    t = np.arange(frames)[:, None, None] / 30.0
    rest = rng.uniform(-30, 30, size=(1, J, 3))
    rest[0, :, 1] += 100.0
    out = np.repeat(rest, frames, axis=0)
    for _ in range(3):
        amp = rng.uniform(0.5, 6.0, size=(1, J, 3))
        freq = rng.uniform(0.2, 1.5, size=(1, J, 3))
        phase = rng.uniform(0, 2 * np.pi, size=(1, J, 3))
        out += amp * np.sin(2 * np.pi * freq * t + phase)
    out += rng.normal(0, 0.05, size=out.shape)
    # Feet: on the floor with occasional small slides and lifts.
    for j in (6, 7):
        out[:, j, 1] = 8.0 + np.maximum(0.0, 4.0 * np.sin(2 * np.pi * 0.3 * t[:, 0, 0] + j))
        out[:, j, 0] = rest[0, j, 0] + 0.8 * np.sin(2 * np.pi * 0.5 * t[:, 0, 0])
        out[:, j, 2] = rest[0, j, 2]
    return out


def cca_sklearn(x, y):
    x = x[:, x.std(axis=0) > 1e-8]
    y = y[:, y.std(axis=0) > 1e-8]
    c = CCA(n_components=1, max_iter=5000, tol=1e-12)
    xs, ys = c.fit_transform(x, y)
    return float(np.corrcoef(xs[:, 0], ys[:, 0])[0, 1])


def inv_sqrt(m):
    w, v = np.linalg.eigh(m)
    top = w.max()
    d = np.where((w > 1e-10 * top) & (w > 0), 1.0 / np.sqrt(np.maximum(w, 1e-300)), 0.0)
    return (v * d) @ v.T


def cca_closed(x, y):
    x = x[:, x.std(axis=0) > 1e-8]
    y = y[:, y.std(axis=0) > 1e-8]
    x = (x - x.mean(0)) / x.std(0, ddof=1)
    y = (y - y.mean(0)) / y.std(0, ddof=1)
    n = len(x)
    rxx, ryy, rxy = x.T @ x / (n - 1), y.T @ y / (n - 1), x.T @ y / (n - 1)
    k = inv_sqrt(rxx) @ rxy @ inv_sqrt(ryy)
    return float(min(1.0, np.linalg.svd(k, compute_uv=False).max()))


def frechet(a, b):
    mu1, mu2 = a.mean(0), b.mean(0)
    s1, s2 = np.cov(a, rowvar=False), np.cov(b, rowvar=False)
    covmean = scipy.linalg.sqrtm(s1 @ s2)
    if not np.isfinite(covmean).all():
        off = np.eye(s1.shape[0]) * 1e-6
        covmean = scipy.linalg.sqrtm((s1 + off) @ (s2 + off))
    covmean = np.real(covmean)
    return float(((mu1 - mu2) ** 2).sum() + np.trace(s1) + np.trace(s2) - 2 * np.trace(covmean))


def kinetic(positions, bug):
    """Bailando's extract_kinetic_features loops, one joint at a time."""
    positions = positions - positions[0:1, 0:1, :]
    dt, win = 1.0 / 30.0, 2
    n = len(positions)
    feats = []
    for j in range(positions.shape[1]):
        h = v = e = 0.0
        for i in range(1, n):
            vel = np.zeros(3)
            cnt = 0
            for k in range(-win, win + 1):
                if i + k - 1 < 0 or i + k >= n:
                    continue
                vel += positions[i + k][j] - positions[i + k - 1][j]
                cnt += 1
            vel = vel / (cnt * dt)
            h += vel[0] ** 2 + vel[2] ** 2
            v += vel[1] ** 2
            acc = np.zeros(3)
            cnt = 0
            for k in range(-win, win + 1):
                if i + k - 1 < 0 or i + k + 1 >= n:
                    continue
                v2 = (positions[i + k + 1][j] - positions[i + k][j]) / dt
                if bug:
                    v1 = (positions[i + k][j] - positions[i + k - 1][j] / dt)
                else:
                    v1 = (positions[i + k][j] - positions[i + k - 1][j]) / dt
                acc += (v2 - v1) / dt
                cnt += 1
            e += np.linalg.norm(acc / cnt)
        feats += [h / (n - 1), v / (n - 1), e / (n - 1)]
    return feats


def diversity(pred_feats, gt_feats):
    gt = np.array(gt_feats)
    mean, std = gt.mean(0), gt.std(0) + 1e-10
    z = (np.array(pred_feats) - mean) / std
    n = len(z)
    d = [np.linalg.norm(z[i] - z[j]) for i in range(n) for j in range(i + 1, n)]
    return float(np.sum(d) / (n * (n - 1) / 2))


def smooth(p, order, fps):
    d = np.diff(p, n=order, axis=0)
    return float(np.linalg.norm(d, axis=2).mean(axis=0).mean() * fps ** order)


EDGES = np.round(np.arange(0, 59.05, 0.05), 10)


def joint_hist(p, fps):
    speed = np.linalg.norm(np.diff(p, axis=0), axis=2) * fps
    return np.array([np.histogram(speed[:, j], bins=EDGES)[0] for j in range(p.shape[1])], float)


def hellinger(p, q):
    p, q = p / p.sum(), q / q.sum()
    return float(np.sqrt(max(0.0, 1 - np.sum(np.sqrt(p * q)))))


def curve(tables, protocol):
    total = sum(tables)
    if protocol == "paper":
        return total[3] + total[5]
    kept = total[2:]
    tot = kept.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.where(tot > 0, (kept[-2] + kept[-5]) / tot, 0.0)
    return c


def motion_beats(p):
    k = np.linalg.norm(np.diff(p, axis=0), axis=2).mean(axis=1)
    k = scipy.ndimage.gaussian_filter1d(k, 5)
    return scipy.signal.argrelextrema(k, np.less)[0].tolist()


def beat_align(onsets, beats, protocol):
    b = np.array(onsets, float)
    if protocol == "paper":
        b = b * 512 / 16000 * 30
    m = np.array(beats, float)
    return float(np.mean([np.exp(-np.min((m - x) ** 2) / 18.0) for x in b]))


def skating(p, feet, fps=30.0):
    total, contact = 0.0, 0
    for f in feet:
        y = p[:, f, 1]
        floor = y.min()
        c = (y[:-1] - floor <= 2.5) & (y[1:] - floor <= 2.5)
        v = np.linalg.norm(np.diff(p[:, f][:, [0, 2]], axis=0), axis=1) * fps
        total += v[c].sum()
        contact += int(c.sum())
    return total / contact if contact else 0.0


def main():
    rng = np.random.RandomState(20261213)
    lengths = [150, 180, 210]
    gts = [motion(rng, n) for n in lengths]
    preds = [motion(rng, n + 7) for n in lengths]  # longer: pairs are truncated
    pairs = [(p[: len(g)], g) for p, g in zip(preds, gts)]
    flat = lambda a: a.reshape(len(a), -1)
    out = {"names": NAMES, "gt": [g.round(6).tolist() for g in gts],
           "pred": [p.round(6).tolist() for p in preds]}
    # Use the rounded values for every computation.
    gts = [np.array(g) for g in out["gt"]]
    preds = [np.array(p) for p in out["pred"]]
    pairs = [(p[: len(g)], g) for p, g in zip(preds, gts)]
    out["cca_pair_closed"] = [cca_closed(flat(p), flat(g)) for p, g in pairs]
    out["cca_pair_sklearn"] = [cca_sklearn(flat(p), flat(g)) for p, g in pairs]
    allp = np.concatenate([flat(p) for p, _ in pairs])
    allg = np.concatenate([flat(g) for _, g in pairs])
    out["cca_global_closed"] = cca_closed(allp, allg)
    out["cca_global_sklearn"] = cca_sklearn(allp, allg)
    # With 27 dimensions and a few hundred frames the fit is nearly perfect; the two wrists alone
    # (6 dimensions) give a discriminating check.
    w = lambda a: flat(a[:, [3, 5]])
    out["cca_wrists_closed"] = [cca_closed(w(p), w(g)) for p, g in pairs]
    out["cca_wrists_sklearn"] = [cca_sklearn(w(p), w(g)) for p, g in pairs]
    fa = rng.normal(0, 1, size=(40, 4)) @ rng.normal(0, 1, size=(4, 4))
    fb = rng.normal(0.3, 1.2, size=(55, 4)) @ rng.normal(0, 1, size=(4, 4))
    out["features_a"], out["features_b"] = fa.round(6).tolist(), fb.round(6).tolist()
    out["frechet"] = frechet(np.array(out["features_a"]), np.array(out["features_b"]))
    for proto, bug in (("paper", False), ("compat", True)):
        kp = [kinetic(p, bug) for p in preds]
        kg = [kinetic(g, bug) for g in gts]
        out[f"kinetic_{proto}"] = kp
        out[f"diversity_{proto}"] = diversity(kp, kg)
        out[f"diversity_gt_{proto}"] = diversity(kg, kg)
    for fps in (30, 20):
        out[f"jerk_{fps}"] = [smooth(p, 3, fps) for p in preds]
        out[f"acceleration_{fps}"] = [smooth(p, 2, fps) for p in preds]
    for proto, fps in (("paper", 30), ("compat", 20)):
        cp = curve([joint_hist(p, fps) for p in preds], proto)
        cg = curve([joint_hist(g, fps) for g in gts], proto)
        out[f"hellinger_{proto}"] = hellinger(cp, cg)
        out[f"histogram_{proto}_pred"] = (cp / cp.sum()).tolist()
    out["motion_beats"] = [motion_beats(p) for p in preds]
    out["onsets"] = [sorted(rng.choice(np.arange(2, int(n / 30 * 31.25) - 2), 6, replace=False).tolist())
                     for n in lengths]
    for proto in ("paper", "compat"):
        out[f"beat_align_{proto}"] = [beat_align(o, motion_beats(p), proto)
                                      for o, p in zip(out["onsets"], preds)]
    out["skating"] = [skating(p, [6, 7]) for p in preds]
    json.dump(out, sys.stdout, indent=None, separators=(",", ":"))
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
