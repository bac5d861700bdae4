"""Pseudo-labels from a Hugging Face depth model, in the folder format `pano train
--pseudo-labels DIR` reads (crates/data/src/pseudo.rs; check a folder with
`pano data check --pseudo-labels DIR`).

For each 2:1 panorama the script asks `pano e2c` for its six cube faces (the project's E2C, faces
F R B L U D, each a 90° perspective view), runs the model on every face, and writes

    DIR/rgb/N.<ext>      a copy of the panorama
    DIR/labels/N.npy     float32 [n, 6n]: the six faces' predictions side by side, F R B L U D
    DIR/manifest.json    {"kind", "scale": "relative", "layout": "faces", "panoramas": [...]}

Relative models (Depth Anything, DPT/MiDaS) predict disparity, up to a scale and shift per face:
the default `--kind disparity`. Use `--kind depth` for a model that predicts depth.

    pip install numpy pillow torch transformers
    python3 tools/teacher.py --pano PATH/TO/pano --model depth-anything/Depth-Anything-V2-Small-hf \
        --out pseudo/ rooms/*.jpg

The model is downloaded by `transformers` on the machine that runs this. `--stand-in` replaces
the model by a fixed function of the face pixel (no download, no torch, no image decoding): it
checks the files this script writes, not any model.
"""
import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

FACES = ["F", "R", "B", "L", "U", "D"]


def stand_in(face_paths, n):
    """Disparity of a tilted plane per face (face k tilted by k): a fixed, valid label."""
    rows, cols = np.mgrid[0:n, 0:n].astype(np.float32) / max(n - 1, 1)
    return [1.0 + 0.5 * rows + 0.1 * k * cols for k in range(len(face_paths))]


def hf_model(name):
    """A function (face image paths, n) -> six [n, n] float32 predictions from `name`."""
    from PIL import Image
    from transformers import pipeline

    estimate = pipeline("depth-estimation", model=name)

    def run(face_paths, n):
        out = []
        for path in face_paths:
            pred = estimate(Image.open(path).convert("RGB"))["predicted_depth"]
            pred = pred.squeeze().float().cpu().numpy()
            # Nearest resize to the face size, as the loader resizes labels.
            r = (np.arange(n) * pred.shape[0] // n).clip(0, pred.shape[0] - 1)
            c = (np.arange(n) * pred.shape[1] // n).clip(0, pred.shape[1] - 1)
            out.append(pred[np.ix_(r, c)].astype(np.float32))
        return out

    return run


def faces_of(pano_bin, image, n, folder):
    """The six face PNGs of `image` written by `pano e2c --layout faces`, in strip order."""
    subprocess.run(
        [pano_bin, "e2c", str(image), str(folder), "--layout", "faces", "--face-size", str(n)],
        check=True,
    )
    paths = sorted(folder.glob("*.png"))
    by_face = {p.stem[-1]: p for p in paths}
    missing = [f for f in FACES if f not in by_face]
    if missing:
        sys.exit(f"pano e2c wrote {[p.name for p in paths]}; faces {missing} not found")
    return [by_face[f] for f in FACES]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("panoramas", nargs="+", type=Path, help="2:1 panoramas (PNG, JPEG, EXR)")
    ap.add_argument("--out", type=Path, required=True, help="pseudo-label folder to write")
    ap.add_argument("--pano", default="pano", help="the pano binary [default: pano on PATH]")
    ap.add_argument("--face-size", type=int, default=256, help="face size of the labels")
    ap.add_argument("--kind", choices=["disparity", "depth"], default="disparity")
    group = ap.add_mutually_exclusive_group(required=True)
    group.add_argument("--model", help="Hugging Face model id of a depth-estimation model")
    group.add_argument("--stand-in", action="store_true", help="no model: check the format")
    args = ap.parse_args()
    if (args.out / "manifest.json").exists():
        sys.exit(f"{args.out / 'manifest.json'} exists: choose another --out")
    predict = stand_in if args.stand_in else hf_model(args.model)
    n = args.face_size
    (args.out / "rgb").mkdir(parents=True, exist_ok=True)
    (args.out / "labels").mkdir(exist_ok=True)
    entries = []
    for i, image in enumerate(args.panoramas):
        with tempfile.TemporaryDirectory() as tmp:
            faces = predict(faces_of(args.pano, image, n, Path(tmp)), n)
        rgb = f"rgb/{i}{image.suffix}"
        shutil.copyfile(image, args.out / rgb)
        label = f"labels/{i}.npy"
        np.save(args.out / label, np.concatenate(faces, axis=1).astype(np.float32))
        entries.append({"rgb": rgb, "label": label})
        print(f"{i + 1}/{len(args.panoramas)} {image}", file=sys.stderr)
    manifest = {"kind": args.kind, "scale": "relative", "layout": "faces", "panoramas": entries}
    (args.out / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")


if __name__ == "__main__":
    main()
