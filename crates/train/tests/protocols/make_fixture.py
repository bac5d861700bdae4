"""Expected values of pano's evaluation protocols (crates/train/src/protocol.rs), computed from
numpy primitives, for crates/train/tests/protocols.rs. Writes fixture.json beside this script.

Run: python3 make_fixture.py   (numpy only; the tests read fixture.json, never this script)

The least-squares fits are np.linalg.lstsq on the design matrix [p, 1] (or [p]) with rows
scaled by sqrt(weight); the median is the lower median (torch.median), weighted: the smallest
value whose cumulative weight reaches half the total. Metrics: the nine of UniFuse
metrics.py::compute_depth_metrics as weighted means (np.average).
"""
import json
import os

import numpy as np

H, W = 8, 16
POLE_BAND_DEG = 60.0
SEAM_FRACTION = 0.1  # columns 0, 1, 14, 15 at this width
MAX = 10.0
MIN = 0.1


def images():
    rng = np.random.default_rng(23)
    out = []
    # 0: metric prediction with noise; some pred > 10 (the reference's quirk) and < 0.1.
    gt = rng.uniform(0.3, 9.5, (H, W)).astype(np.float32)
    pred = (gt * rng.uniform(0.7, 1.4, (H, W))).astype(np.float32)
    pred[0, :3] = [10.5, 12.0, 0.05]
    mask = (rng.uniform(size=(H, W)) > 0.2).astype(np.float32)
    out.append((gt, pred, mask))
    # 1: a prediction in other units (0.02-0.5, affine in disparity plus noise).
    gt = rng.uniform(0.5, 8.0, (H, W)).astype(np.float32)
    pred = (1.0 / (0.3 / gt + 0.05 + rng.normal(0, 0.01, (H, W)))).astype(np.float32) / 20.0
    mask = np.ones((H, W), np.float32)
    mask[3, 4:9] = 0
    out.append((gt, pred, mask))
    # 2: ground truth under 0.1 m (clamped) and no valid pixel in the seam band.
    gt = rng.uniform(0.02, 6.0, (H, W)).astype(np.float32)
    pred = (gt + rng.normal(0, 0.3, (H, W))).astype(np.float32)
    mask = np.ones((H, W), np.float32)
    mask[:, [0, 1, 14, 15]] = 0
    out.append((gt, pred, mask))
    return out


def row_weights(kind):
    if kind == "uniform":
        return np.ones(H)
    edges = np.pi / 2 - np.arange(H + 1) * np.pi / H
    return 2 * np.pi / W * (np.sin(edges[:-1]) - np.sin(edges[1:]))


def lower_median(v, w):
    order = np.argsort(v, kind="stable")
    c = np.cumsum(w[order])
    return v[order][np.nonzero(c >= c[-1] / 2)[0][0]]


def lstsq(x, y, w, shift):
    cols = [x, np.ones_like(x)] if shift else [x]
    a = np.stack(cols, axis=1) * np.sqrt(w)[:, None]
    sol = np.linalg.lstsq(a, y * np.sqrt(w), rcond=None)[0]
    return float(sol[0]), float(sol[1]) if shift else 0.0


def fit(name, g, p, w):
    if name in ("unifuse", "unifuse-fixed"):
        return 1.0, 0.0
    if name == "median":
        return float(lower_median(g, w) / lower_median(p, w)), 0.0
    if name == "lsq-scale":
        return lstsq(p, g, w, False)
    if name == "affine":
        return lstsq(p, g, w, True)
    if name == "affine-disparity":
        return lstsq(1 / p, 1 / g, w, True)
    raise ValueError(name)


def metrics(g, p, w):
    if g.size == 0:
        return None
    ratio = np.maximum(g / p, p / g)
    avg = lambda v: float(np.average(v, weights=w))
    return [
        avg(np.abs(g - p)),
        avg(np.abs(g - p) / g),
        avg((g - p) ** 2 / g),
        float(np.sqrt(avg((g - p) ** 2))),
        float(np.sqrt(avg((np.log10(g) - np.log10(p)) ** 2))),
        avg(np.abs(np.log10(p / g))),
        avg(ratio < 1.25),
        avg(ratio < 1.25 ** 2),
        avg(ratio < 1.25 ** 3),
    ]


def case(name, weight, kind, gt, pred, mask):
    rows = row_weights(weight)
    wmap = np.repeat(rows[:, None], W, axis=1)
    raw = pred.astype(np.float64)
    depth = 1 / raw if kind == "disparity" else raw
    valid = mask > 0.5
    g = np.minimum(np.maximum(gt.astype(np.float64), MIN), MAX)
    s, t = fit(name, g[valid], depth[valid], wmap[valid])
    if name == "affine-disparity":
        disp = s / depth + t
        aligned = 1 / np.maximum(disp, 1 / MAX)
    else:
        aligned = s * depth + t
    p = np.maximum(aligned, MIN)
    if name == "unifuse":
        g = np.where(p > MAX, MAX, g)
    else:
        p = np.minimum(p, MAX)
    lat = 90 - (np.arange(H) + 0.5) * 180 / H
    lon = ((np.arange(W) + 0.5) / W - 0.5) * 360
    poles = np.repeat((np.abs(lat) > POLE_BAND_DEG)[:, None], W, axis=1)
    seam = np.repeat((np.abs(lon) > 180 * (1 - 2 * SEAM_FRACTION))[None, :], H, axis=0)
    part = lambda sel: metrics(g[sel], p[sel], wmap[sel])
    a, b = p[:, 0], p[:, -1]
    jump = float(np.average(np.abs(a - b) / ((a + b) / 2), weights=rows))
    return {
        "protocol": name,
        "weight": weight,
        "pred_kind": kind,
        "scale": s,
        "shift": t,
        "all": part(valid),
        "poles": part(valid & poles),
        "seam": part(valid & seam),
        "seam_jump": jump,
    }


def main():
    imgs = images()
    protocols = ["unifuse", "unifuse-fixed", "median", "lsq-scale", "affine", "affine-disparity"]
    cases = []
    for k, (gt, pred, mask) in enumerate(imgs):
        for name in protocols:
            for weight in ["uniform", "solid-angle"]:
                c = case(name, weight, "depth", gt, pred, mask)
                c["image"] = k
                cases.append(c)
        # The same file read as a disparity (1/value).
        for name in ["median", "affine-disparity"]:
            c = case(name, "uniform", "disparity", gt, 1 / pred, mask)
            c["image"] = k
            c["disparity_file"] = True
            cases.append(c)
    fixture = {
        "height": H,
        "width": W,
        "pole_band_deg": POLE_BAND_DEG,
        "seam_fraction": SEAM_FRACTION,
        "numpy": np.__version__,
        "images": [
            {"gt": g.ravel().tolist(), "pred": p.ravel().tolist(), "mask": m.ravel().tolist()}
            for g, p, m in imgs
        ],
        "cases": cases,
    }
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "fixture.json")
    with open(path, "w") as f:
        json.dump(fixture, f, indent=1)
        f.write("\n")
    print(f"wrote {path}: {len(cases)} cases")


if __name__ == "__main__":
    main()
