"""Contact sheet of the synthetic hand: every posture (rows) x every skin tone (columns), rendered by the same
Blender pipeline as ``handar synth`` (needs bpy), cropped around each hand.

    .venv/bin/python tools/contact_sheet.py --out docs/images/synth_contact_sheet.jpg

Also ``--session DIR`` tiles frames of an existing session (with ground-truth points drawn) instead.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from blender_handar import postures as P  # noqa: E402
from blender_handar import synth_gt as G  # noqa: E402
from blender_handar import synth_plan as SP  # noqa: E402


def render_grid(tile: int, engine: str, seed: int):
    from blender_handar.blender.synth import Renderer

    rng = np.random.default_rng(seed)
    o = SP.validate(SP.SynthOptions(out="unused", preset="postures", size=(320, 320), engine=engine, seed=seed,
                                    noise=1.0, face="no", sleeve="no"))
    frames, keys = [], list(P.POSTURE_KEYS)
    light = {"studio": "studio.sl", "rotate_z": 0.6, "gain": 1.0, "wb": [1.0, 1.0, 1.0], "strength": 1.0}
    for r, key in enumerate(keys):
        for c in range(len(SP.SKIN_TONES)):
            side = "right" if (r + c) % 2 else "left"
            R = SP._anchor_rotation(*rng.uniform(-12, 12, 3))
            M = G.make_pose(R, (0.0, 0.035, 0.36))
            info = P.PostureTrack([(0, key)]).at(0)
            frames.append(SP.FramePlan([SP.HandState(side, "anchor", info["angles"], key, info, M, c, 1.0)],
                                       (r * len(SP.SKIN_TONES) + c) % 3, False, light))
    bgs = [("plain", 3, 2.0), ("gradient", 4, 2.0), ("plain", 5, 2.0)]
    plan = SP.SessionPlan(o, frames, bgs, {"left": False, "right": False}, None)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "sheet"
        Renderer(plan).run(out)
        return _tiles_from_session(out, tile, draw=False, cols=len(SP.SKIN_TONES), labels=keys)


def _tiles_from_session(folder, tile, draw=True, cols=8, labels=None, frames=None):
    import cv2

    folder = Path(folder)
    gt = [json.loads(line) for line in (folder / "ground_truth.jsonl").read_text().splitlines()]
    idx = frames if frames is not None else range(len(gt))
    tiles = []
    for i in idx:
        img = cv2.imread(str(next((folder / "left").glob(f"{i:06d}.*"))))
        hands = gt[i]["hands"]
        boxes = [h["bbox_px"]["left"] for h in hands if h["bbox_px"]["left"]]
        if boxes and not draw:
            x0 = min(b[0] for b in boxes); y0 = min(b[1] for b in boxes)  # noqa: E702
            x1 = max(b[2] for b in boxes); y1 = max(b[3] for b in boxes)  # noqa: E702
            s = int(max(x1 - x0, y1 - y0) * 1.08) + 4
            cx, cy = (x0 + x1) // 2, (y0 + y1) // 2
            pad = cv2.copyMakeBorder(img, s, s, s, s, cv2.BORDER_REPLICATE)
            img = pad[cy - s // 2 + s: cy + s - s // 2 + s, cx - s // 2 + s: cx + s - s // 2 + s]
        if draw:
            for h in hands:
                u, v = h["palm_center_px"]["left"]
                cv2.circle(img, (int(round(u)), int(round(v))), 4, (0, 0, 255), -1)
                for u, v in h["fingertips_px"]["left"]:
                    cv2.circle(img, (int(round(u)), int(round(v))), 3, (0, 255, 0), -1)
        tiles.append(cv2.resize(img, (tile, tile) if not draw else (tile * 4 // 3, tile), interpolation=cv2.INTER_AREA))
    while len(tiles) % cols:
        tiles.append(np.zeros_like(tiles[0]))
    rows = []
    for r in range(len(tiles) // cols):
        row = np.hstack(tiles[r * cols:(r + 1) * cols])
        if labels is not None and r < len(labels):
            bar = np.full((row.shape[0], 118, 3), 255, np.uint8)
            name = P.gt_name(labels[r]) + (f" ({P.open_style(labels[r])})" if P.open_style(labels[r]) else "")
            for k, part in enumerate(name.split(" ")):
                cv2.putText(bar, part, (6, row.shape[0] // 2 + 18 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1,
                            cv2.LINE_AA)
            row = np.hstack([bar, row])
        rows.append(row)
    sheet = np.vstack(rows)
    if labels is not None:
        head = np.full((26, sheet.shape[1], 3), 255, np.uint8)
        for c, (name, _) in enumerate(SP.SKIN_TONES):
            cv2.putText(head, f"skin {c}", (118 + c * tile + 8, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1,
                        cv2.LINE_AA)
        sheet = np.vstack([head, sheet])
    return sheet


def main(argv=None) -> int:
    import cv2

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/images/synth_contact_sheet.jpg")
    ap.add_argument("--tile", type=int, default=110)
    ap.add_argument("--engine", default="workbench")
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--session", default=None, help="tile frames of this session instead of rendering")
    ap.add_argument("--every", type=int, default=6, help="with --session: every Nth frame")
    args = ap.parse_args(argv)
    if args.session:
        n = len((Path(args.session) / "ground_truth.jsonl").read_text().splitlines())
        sheet = _tiles_from_session(args.session, args.tile, draw=True, cols=6, frames=range(0, n, args.every))
    else:
        sheet = render_grid(args.tile, args.engine, args.seed)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(args.out, sheet, [cv2.IMWRITE_JPEG_QUALITY, 88])
    print(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
