"""Picture for the README: real photos under-exposed x0.35 (tools/bench_perception.py:darken, noise + JPEG q80)
through `HandDetector.detect` with the exposure normalisation off (top row) and on (bottom row), plus the real
backlit photo 25_pic00006 in the last column.

    .venv/bin/python tools/low_light_sheet.py docs/images/perception_low_light.jpg
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from bench_perception import darken  # noqa: E402
from blender_handar.commands.detect import overlay  # noqa: E402
from blender_handar.perception import HandDetector  # noqa: E402

PHOTOS = ("1528664299.56_pic00036.jpg", "1528664299.56_pic00083.jpg", "2_pic00057.jpg", "25_pic00014.jpg")
BACKLIT = "25_pic00006.jpg"   # really captured dark (no darkening)
TILE = (320, 240)


def tile(img, exposure: bool) -> np.ndarray:
    det = HandDetector()
    det.exposure = exposure
    hands = det.detect(img)
    vis = overlay(img, det.segment(img), hands, det.last_faces, det.rejected_candidates())
    vis = cv2.resize(vis, TILE, interpolation=cv2.INTER_AREA)
    label = ("normalised: " if exposure else "as captured: ") + (
        ", ".join(f"{h.posture} {h.extended_fingers}" for h in hands) or "no hand")
    cv2.rectangle(vis, (0, TILE[1] - 22), (TILE[0], TILE[1]), (0, 0, 0), -1)
    cv2.putText(vis, label, (6, TILE[1] - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return vis


def main(argv=None) -> int:
    out = Path((argv or sys.argv[1:] or ["docs/images/perception_low_light.jpg"])[0])
    imgs = [darken(cv2.imread(str(ROOT / "tests/data/real_hands/images" / p)), "gain 0.35", seed=0) for p in PHOTOS]
    imgs.append(cv2.imread(str(ROOT / "tests/data/real_hands/images" / BACKLIT)))
    rows = [np.hstack([tile(im, e) for im in imgs]) for e in (False, True)]
    sheet = np.vstack(rows)
    if not cv2.imwrite(str(out), sheet, [cv2.IMWRITE_JPEG_QUALITY, 82]):
        print(f"low_light_sheet: cannot write {out}", file=sys.stderr)
        return 2
    print(f"wrote {out} ({sheet.shape[1]}x{sheet.shape[0]})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
