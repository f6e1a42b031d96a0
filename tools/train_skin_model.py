"""Learn the bundled skin / non-skin chroma histogram from the shared real photos (reproducible).

    .venv/bin/python tools/train_skin_model.py [--out blender_handar/perception/data/skin_hist.npz] [--exclude NAME ...]

For every photo in ``tests/data/real_hands`` the labelled hand box is refined with ``cv2.grabCut`` (deterministic);
pixels grabCut keeps inside the box are *skin*, pixels well outside the box (and outside any Haar-detected face,
which is skin too) are *non-skin*. Both are binned into a 2-D (Cr, Cb) histogram (YCrCb, 64x64 bins), smoothed, and
blended with a broad literature prior (a Gaussian around the classic Chai & Ngan skin box Cr 133-173, Cb 77-127) so
that colours never seen in 24 photos still get a sensible likelihood. ``--exclude`` leaves photos out (the
benchmark uses it for leave-one-out cross-validation). grabCut masks are cached in ``/tmp/handar_perception_cache``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "real_hands"
CACHE = Path("/tmp/handar_perception_cache")
BINS = 128
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))
from benchlib import read_labels  # noqa: E402


def grabcut_mask(image: np.ndarray, box) -> np.ndarray:
    """uint8 0/255 hand mask at full resolution from grabCut initialised with the box (run at half resolution)."""
    h, w = image.shape[:2]
    small = cv2.resize(image, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
    x0, y0, x1, y1 = [v // 2 for v in box]
    rect = (max(0, x0 - 2), max(0, y0 - 2), min(w // 2 - 1, x1 + 2) - max(0, x0 - 2),
            min(h // 2 - 1, y1 + 2) - max(0, y0 - 2))
    m = np.zeros(small.shape[:2], np.uint8)
    bgd = np.zeros((1, 65), np.float64)
    fgd = np.zeros((1, 65), np.float64)
    cv2.setRNGSeed(0)
    cv2.grabCut(small, m, rect, bgd, fgd, 5, cv2.GC_INIT_WITH_RECT)
    fg = np.where((m == cv2.GC_FGD) | (m == cv2.GC_PR_FGD), 255, 0).astype(np.uint8)
    return cv2.resize(fg, (w, h), interpolation=cv2.INTER_NEAREST)


def cached_hand_mask(name: str, image: np.ndarray, box) -> np.ndarray:
    CACHE.mkdir(parents=True, exist_ok=True)
    p = CACHE / f"{Path(name).stem}_gc.png"
    if p.exists():
        m = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        if m is not None and m.shape == image.shape[:2]:
            return m
    m = grabcut_mask(image, box)
    cv2.imwrite(str(p), m)
    return m


def face_boxes(image: np.ndarray) -> list:
    from blender_handar.perception.faces import detect_faces
    return detect_faces(image)


def chroma_hist(ycc: np.ndarray, mask: np.ndarray) -> np.ndarray:
    return cv2.calcHist([ycc], [1, 2], mask, [BINS, BINS], [0, 256, 0, 256]).astype(np.float64)


_HISTS: dict = {}


def image_hists(r: dict, data: Path = DATA) -> tuple:
    """(skin, non-skin) chroma histograms of one labelled photo, each normalised to sum 1 (memoised)."""
    key = (str(data), r["file"])
    if key in _HISTS:
        return _HISTS[key]
    from blender_handar.perception.skin import shifted_ycc
    img = cv2.imread(str(data / "images" / r["file"]))
    hand = cached_hand_mask(r["file"], img, r["box"])
    ycc = shifted_ycc(img)
    y = ycc[..., 0]
    valid = ((y > 30) & (y < 250)).astype(np.uint8) * 255
    x0, y0, x1, y1 = r["box"]
    bw, bh = x1 - x0, y1 - y0
    outside = np.full(img.shape[:2], 255, np.uint8)
    cv2.rectangle(outside, (x0 - bw // 4, y0 - bh // 4), (x1 + bw // 4, y1 + bh // 4), 0, -1)
    for (fx, fy, fw, fh) in face_boxes(img):  # faces are skin too: neither class
        cv2.rectangle(outside, (fx - fw // 3, fy - fh // 3), (fx + fw + fw // 3, fy + fh + fh // 2), 0, -1)
    hs = chroma_hist(ycc, cv2.bitwise_and(hand, valid))
    hn = chroma_hist(ycc, cv2.bitwise_and(outside, valid))
    out = (hs / max(hs.sum(), 1.0), hn / max(hn.sum(), 1.0))
    _HISTS[key] = out
    return out


def collect(rows, data: Path = DATA, exclude=()):
    """Sum of per-photo normalised histograms (each photo weighs the same)."""
    skin = np.zeros((BINS, BINS))
    non = np.zeros((BINS, BINS))
    for r in rows:
        if r["file"] in exclude:
            continue
        hs, hn = image_hists(r, data)
        skin += hs
        non += hn
    return skin, non


def literature_prior() -> np.ndarray:
    from blender_handar.perception.skin import literature_prior as lp
    return lp(BINS).astype(np.float64)


def build_model(rows=None, data: Path = DATA, exclude=(), prior_weight: float = 0.5) -> dict:
    rows = rows if rows is not None else read_labels(data)
    skin, non = collect(rows, data, exclude)
    skin = cv2.GaussianBlur(skin / max(skin.sum(), 1e-9), (7, 7), 1.5)
    non = cv2.GaussianBlur(non / max(non.sum(), 1e-9), (7, 7), 1.5)
    skin = (1 - prior_weight) * skin / skin.sum() + prior_weight * literature_prior()
    non = non / non.sum() + 1e-6
    non /= non.sum()
    return {"skin": skin.astype(np.float32), "nonskin": non.astype(np.float32), "bins": np.int32(BINS)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "blender_handar" / "perception" / "data" / "skin_hist.npz"))
    ap.add_argument("--exclude", nargs="*", default=[])
    ap.add_argument("--data", default=str(DATA))
    a = ap.parse_args(argv)
    model = build_model(data=Path(a.data), exclude=set(a.exclude))
    np.savez_compressed(a.out, **model)
    print(f"wrote {a.out} ({Path(a.out).stat().st_size} bytes)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
