"""Expected value of pano's scale-and-shift-invariant loss (crates/train/src/ssi.rs::ssi_l1) on
four small groups, from numpy primitives, for crates/train/src/ssi/tests.rs. Writes
fixture.json beside this script.

Run: python3 make_fixture.py   (numpy only; the tests read fixture.json, never this script)

Per group the fit is np.linalg.lstsq on the design matrix [p, 1] over the valid pixels; the
group's cost is mean |s·p + t − g| over them divided by np.std(g) over them (population
standard deviation); the loss is the mean over the groups that are fitted. A group is not fitted
when it has fewer than 16 valid pixels, or when np.var of p or g over its valid pixels is not
above 1e-8 · (mean² + 1).
"""
import json
import os

import numpy as np

P = 24
MIN_VALID = 16
MIN_REL_VAR = 1e-8

rng = np.random.default_rng(25)
pred, label, valid = [], [], []
# 0: label affine in the prediction plus noise, a few pixels masked (one of them NaN).
p = rng.uniform(0.1, 2.0, P)
g = 3.0 * p - 0.4 + rng.normal(0, 0.05, P)
m = np.ones(P)
m[[2, 7, 11]] = 0
g[7] = np.nan
pred.append(p); label.append(g); valid.append(m)
# 1: an unrelated label (a poor fit), every pixel valid.
p = rng.uniform(0.2, 1.0, P)
g = rng.uniform(0.0, 1.0, P)
m = np.ones(P)
pred.append(p); label.append(g); valid.append(m)
# 2: only 15 valid pixels: not fitted.
p = rng.uniform(0.2, 1.0, P)
g = rng.uniform(0.0, 1.0, P)
m = np.zeros(P)
m[:15] = 1
pred.append(p); label.append(g); valid.append(m)
# 3: a constant prediction: not fitted.
p = np.full(P, 0.7)
g = rng.uniform(0.0, 1.0, P)
m = np.ones(P)
pred.append(p); label.append(g); valid.append(m)

pred = [x.astype(np.float32) for x in pred]
label = [x.astype(np.float32) for x in label]

costs = []
for p, g, m in zip(pred, label, valid):
    v = m > 0.5
    pv, gv = p[v].astype(np.float64), g[v].astype(np.float64)
    if v.sum() < MIN_VALID:
        continue
    if not (np.var(pv) > MIN_REL_VAR * (pv.mean() ** 2 + 1)):
        continue
    if not (np.var(gv) > MIN_REL_VAR * (gv.mean() ** 2 + 1)):
        continue
    A = np.stack([pv, np.ones_like(pv)], axis=1)
    (s, t), *_ = np.linalg.lstsq(A, gv, rcond=None)
    costs.append(np.mean(np.abs(s * pv + t - gv)) / np.std(gv))

out = {
    "pixels": P,
    "pred": [float(x) for x in np.concatenate(pred)],
    "label": [None if np.isnan(x) else float(x) for x in np.concatenate(label)],
    "valid": [float(x) for x in np.concatenate(valid)],
    "fitted": len(costs),
    "loss": float(np.mean(costs)),
}
with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "fixture.json"), "w") as f:
    json.dump(out, f, indent=1)
    f.write("\n")
print(out["fitted"], out["loss"])
