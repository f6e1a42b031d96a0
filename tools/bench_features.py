"""Benchmark of the mask -> features -> posture half of hand perception (features.py, posture.py).

    .venv/bin/python tools/bench_features.py                       # everything
    .venv/bin/python tools/bench_features.py --only sil --sil-step 5 --montage /tmp/feat_fail
    .venv/bin/python tools/bench_features.py --only synth --synth-root /tmp/handar/data --synth-root /tmp/more
    .venv/bin/python tools/bench_features.py --only real --only speed

Sets (each prints a table and a confusion matrix):

* ``sil``   real silhouettes tests/data/silhouettes/silhouettes_train.npz (64x64 binary masks; fist 0, thumb 1,
  pistol 2, three 3, four 4, five 5, peace 2 extended fingers), through ``HandDetector.hands_from_mask`` (the
  production path; the 64x64 mask is first enlarged to 128x128 as ``bench_perception`` does) — every ``--sil-step``-th.
* ``synth`` exact render masks of synthetic sessions (``handar synth``): every ``ground_truth.jsonl`` under each
  ``--synth-root``; per GT hand the mask of its label (1 left hand, 2 right hand; full 640x480 frame) goes through
  ``HandDetector.hands_from_mask``. Finger count vs ``extended_fingers``; posture vs the GT posture mapped
  open->open, point->point, grab->grab, anything else->other; palm-centre error (px and in palm radii) vs
  ``palm_center_px``; handedness vs the GT side (only hands whose thumb was reported).
* ``real``  tests/data/real_hands (24 photos): (a) the full detector (``HandDetector().detect``: segmentation by the
  perception engineer + these features), (b) ``HandDetector.hands_from_mask`` on the detector's skin mask (blob
  choice + features, trusted mask), (c) features only on the skin mask: the component of
  ``HandDetector().segment`` covering most of the labelled box, through ``analyse_mask`` + posture rules. Postures
  map 0 -> grab, 1 -> point, 5 -> open. ``--real-masks DIR`` reads saved skin masks (``<stem>.png``) for (b) and
  (c), so that the features are measured on a fixed segmentation while the segmentation changes.
* ``speed`` CPU time of ``analyse_mask`` + posture per hand at the working resolution the detector uses (the blob
  reduced to <= ``blob_size`` px), on synthetic masks and silhouettes, one OpenCV thread.

``--montage DIR`` writes pictures of the failures (mask, palm circle, tips, true/predicted count) to DIR.
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import os
import statistics
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))
from benchlib import POSTURE_OF_COUNT as REAL_POSTURE  # noqa: E402
from benchlib import REAL, SIL, SIL_COUNT, SIL_NAMES, confusion, read_labels, table  # noqa: E402

from blender_handar.perception import HandDetector  # noqa: E402
from blender_handar.perception.features import analyse_mask  # noqa: E402
from blender_handar.perception.posture import apply as apply_posture  # noqa: E402

POSTURES = ["open", "point", "grab", "other"]


def gt_posture(p: str, n: int | None = None) -> str:
    """The issue-4 posture of a GT hand: the synthetic 'four' preset (four fingers extended) is ``open`` by
    issue 4's definition (open = four or five fingers extended, spread or together)."""
    if p == "four" or (p not in ("open", "point", "grab") and n == 4 and p != "relaxed"):
        return "open"
    return p if p in ("open", "point", "grab") else "other"


def pct(ok, n) -> str:
    return f"{100.0 * ok / n:.1f} % ({ok}/{n})" if n else "-"


# --------------------------------------------------------------------------------------------------- drawing
def draw(mask01: np.ndarray, hand, text: str, size: int = 160) -> np.ndarray:
    """A tile: the mask (grey), the reported hand's contour, palm circle (green), tips (red, thumb blue)."""
    h, w = mask01.shape
    s = size / float(max(h, w))
    vis = cv2.cvtColor(cv2.resize((mask01 > 0).astype(np.uint8) * 120, (int(w * s), int(h * s)),
                                  interpolation=cv2.INTER_NEAREST), cv2.COLOR_GRAY2BGR)
    vis = cv2.copyMakeBorder(vis, 0, size - vis.shape[0], 0, size - vis.shape[1], cv2.BORDER_CONSTANT, value=(40, 0, 0))
    if hand is not None:
        cv2.polylines(vis, [np.round(hand.contour * s).astype(np.int32).reshape(-1, 1, 2)], True, (200, 200, 0), 1)
        cx, cy = hand.palm_center
        cv2.circle(vis, (int(cx * s), int(cy * s)), max(1, int(hand.palm_radius * s)), (0, 255, 0), 1)
        if hand.wrist is not None:
            cv2.circle(vis, (int(hand.wrist[0] * s), int(hand.wrist[1] * s)), 3, (255, 0, 255), -1)
        for i, (u, v) in enumerate(hand.fingertips):
            col = (255, 80, 0) if i == hand.thumb_index else (0, 0, 255)
            cv2.circle(vis, (int(u * s), int(v * s)), 3, col, -1)
    cv2.putText(vis, text, (2, size - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (0, 255, 255), 1)
    return vis


def write_montage(tiles: list, path: str, cols: int = 8) -> None:
    if not tiles:
        return
    tiles = list(tiles)
    while len(tiles) % cols:
        tiles.append(np.zeros_like(tiles[0]))
    grid = np.vstack([np.hstack(tiles[i:i + cols]) for i in range(0, len(tiles), cols)])
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    cv2.imwrite(path, grid)


# --------------------------------------------------------------------------------------------------- silhouettes
def sil_hand(det: HandDetector, im01: np.ndarray):
    m = cv2.resize(im01.astype(np.uint8) * 255, (128, 128), interpolation=cv2.INTER_LINEAR)
    hands = det.hands_from_mask(m)
    return (hands[0] if hands else None), m


def eval_sil(step: int, montage: str | None, max_tiles: int = 96) -> dict:
    d = np.load(SIL)
    ims, lbs = d["images"], d["labels"]
    idx = np.arange(0, len(lbs), step)
    det = HandDetector(use_faces=False, adapt=False)
    labels, preds, postures = [], [], []
    fails: dict = {}
    for i in idx:
        hand, m = sil_hand(det, ims[i])
        p = hand.extended_fingers if hand else 0
        lab = int(lbs[i])
        labels.append(lab)
        preds.append(p)
        postures.append(hand.posture if hand else "none")
        if montage and p != SIL_COUNT[lab]:
            fails.setdefault(lab, []).append(draw(m, hand, f"#{i} {SIL_NAMES[lab]} got {p}"))
    ok = [p == SIL_COUNT[l] for p, l in zip(preds, labels)]
    per = []
    for c in range(7):
        sel = [o for o, l in zip(ok, labels) if l == c]
        per.append([SIL_NAMES[c], SIL_COUNT[c], len(sel), pct(int(sum(sel)), len(sel))])
    if montage:
        for c, tiles in fails.items():
            write_montage(tiles[:max_tiles], os.path.join(montage, f"sil_fail_{SIL_NAMES[c]}.png"))
    # postures implied by the silhouette classes: fist -> grab, five/four -> open, others -> other (a pointing
    # index alone is not among the classes; pistol = thumb + index is "other")
    implied = {0: "grab", 4: "open", 5: "open"}
    post = [(postures[k], implied.get(labels[k], "other")) for k in range(len(labels))]
    return {"acc": float(np.mean(ok)), "ok": int(sum(ok)), "n": len(ok), "per": per, "labels": labels,
            "preds": preds, "posture_ok": sum(a == b for a, b in post),
            "open_as_grab": sum(a == "grab" and b == "open" for a, b in post),
            "grab_as_open": sum(a == "open" and b == "grab" for a, b in post)}


def print_sil(r) -> None:
    print(f"\n## Silhouettes (tests/data/silhouettes, {r['n']} masks, finger count from the mask alone)\n")
    print(table(["class", "expected count", "masks", "count accuracy"],
                r["per"] + [["all", "", r["n"], pct(r["ok"], r["n"])]]))
    print(f"\nImplied posture (fist->grab, four/five->open, others->other): {pct(r['posture_ok'], r['n'])}; "
          f"four/five read as grab {r['open_as_grab']}, fist read as open {r['grab_as_open']}\n")
    print(confusion(r["labels"], r["preds"], SIL_NAMES, [str(i) for i in range(6)], "Finger count confusion:"))


# --------------------------------------------------------------------------------------------------- synthetic
def synth_rows(roots: list, montage: str | None, direct: bool = False) -> list:
    from blender_handar.fileio import read_jsonl
    files = []
    for root in roots:
        files += sorted(glob.glob(os.path.join(root, "**", "ground_truth.jsonl"), recursive=True))
    det = HandDetector(use_faces=False, adapt=False)
    rows = []
    for gt_path in files:
        base = Path(gt_path).parent
        for rec in read_jsonl(gt_path):
            fr = int(rec.get("frame", 0))
            lab = cv2.imread(str(base / "masks" / "left" / f"{fr:06d}.png"), cv2.IMREAD_UNCHANGED)
            if lab is None:
                continue
            if lab.ndim == 3:
                lab = lab[..., 0]
            for gt in rec.get("hands", []):
                # every hand counts for fingers and posture; the palm-centre error only where the GT centre is
                # visible (not behind a tucked thumb or the other hand)
                pc = gt.get("palm_center_px", {})
                pc = pc.get("left") if isinstance(pc, dict) else pc
                pc_vis = pc is not None and gt.get("palm_center_visible", {}).get("left", True)
                lid = 1 if gt.get("side") == "left" else 2
                m = ((lab == lid) * 255).astype(np.uint8)
                if not m.any():
                    continue
                if direct:
                    hand = analyse_mask(m)
                    if hand is not None:
                        apply_posture(hand)
                else:
                    hs = det.hands_from_mask(m)
                    hand = hs[0] if hs else None
                want = gt_posture(gt.get("posture", "other"), gt.get("extended_fingers"))
                row = {"session": str(base), "frame": fr, "side": gt.get("side"),
                       "key": gt.get("posture_key", gt.get("posture")), "count": int(gt.get("extended_fingers", -9)),
                       "posture": want, "got": hand.extended_fingers if hand else -1,
                       "got_posture": hand.posture if hand else "none",
                       "handedness": hand.handedness if hand else "unknown",
                       "palm_err": math.hypot(hand.palm_center[0] - pc[0], hand.palm_center[1] - pc[1])
                       if hand and pc_vis else None,
                       "palm_r": hand.palm_radius if hand else None}
                tips_gt = gt.get("fingertips_px", {}).get("left")
                vis = gt.get("fingertips_visible", {}).get("left")
                ext = gt.get("extended")
                if hand and tips_gt and ext and vis:
                    # each extended, visible GT tip -> distance to the nearest reported tip
                    errs = []
                    for k in range(5):
                        if ext[k] and vis[k] and hand.fingertips:
                            t = np.array(tips_gt[k])
                            errs.append(min(math.hypot(*(np.array(p) - t)) for p in hand.fingertips))
                    row["tip_err"] = errs
                if ext and vis:
                    # every extended finger's tip visible in the mask (not hidden by the other hand, in the image)
                    row["all_visible"] = all(v for e, v in zip(ext, vis) if e)
                rows.append(row)
                if montage and (row["got"] != row["count"] or row["got_posture"] != want):
                    x, y, w, h = cv2.boundingRect(m)
                    g = int(0.15 * max(w, h)) + 4
                    x0, y0 = max(0, x - g), max(0, y - g)
                    crop = m[y0:y + h + g, x0:x + w + g]
                    if hand is not None:
                        from copy import copy
                        hc = copy(hand)
                        hc.contour = hand.contour - np.array([x0, y0])
                        hc.palm_center = (hand.palm_center[0] - x0, hand.palm_center[1] - y0)
                        hc.fingertips = [(u - x0, v - y0) for (u, v) in hand.fingertips]
                        hc.wrist = None if hand.wrist is None else (hand.wrist[0] - x0, hand.wrist[1] - y0)
                    else:
                        hc = None
                    tile = draw(crop, hc, f"{base.name[:8]}/{fr} {row['key']} {row['count']}->{row['got']}", 200)
                    s = 200.0 / max(crop.shape)
                    if pc is not None:
                        cv2.drawMarker(tile, (int((pc[0] - x0) * s), int((pc[1] - y0) * s)), (0, 255, 255),
                                       cv2.MARKER_CROSS, 10, 1)
                    rows[-1]["tile"] = tile
    return rows


def summarise_synth(rows) -> dict:
    three = [r for r in rows if r["posture"] in ("open", "point", "grab")]
    errs = [r["palm_err"] for r in rows if r["palm_err"] is not None]
    rel = [r["palm_err"] / r["palm_r"] for r in rows if r["palm_err"] is not None and r["palm_r"]]
    tips = [e for r in rows for e in r.get("tip_err", [])]
    hd = [r for r in rows if r["handedness"] != "unknown"]
    vis = [r for r in rows if r.get("all_visible", True) and r["key"] != "relaxed"]
    vthree = [r for r in vis if r["posture"] in ("open", "point", "grab")]
    return {"vis_n": len(vis), "vis_ok": sum(r["got"] == r["count"] for r in vis),
            "vis_three_n": len(vthree), "vis_three_ok": sum(r["got_posture"] == r["posture"] for r in vthree),
            "n": len(rows), "count_ok": sum(r["got"] == r["count"] for r in rows),
            "posture_ok": sum(r["got_posture"] == r["posture"] for r in rows),
            "three_n": len(three), "three_ok": sum(r["got_posture"] == r["posture"] for r in three),
            "palm_med": float(np.median(errs)) if errs else float("nan"),
            "palm_p90": float(np.percentile(errs, 90)) if errs else float("nan"),
            "palm_rel_med": float(np.median(rel)) if rel else float("nan"),
            "tip_med": float(np.median(tips)) if tips else float("nan"),
            "tip_p90": float(np.percentile(tips, 90)) if tips else float("nan"),
            "hand_n": len(hd), "hand_ok": sum(r["handedness"] == r["side"] for r in hd),
            "hand_by_side": {side: (sum(r["handedness"] == side for r in hd if r["side"] == side),
                                    sum(1 for r in hd if r["side"] == side),
                                    sum(1 for r in rows if r["side"] == side)) for side in ("left", "right")}}


def print_synth(rows, label) -> None:
    s = summarise_synth(rows)
    print(f"\n## Synthetic exact masks ({label}; {s['n']} hands)\n")
    print(table(["finger count", "open/point/grab", "4-way posture", "palm centre err px (median / p90)",
                 "palm err / palm radius (median)", "tip err px (median / p90)", "handedness (when told)"],
                [[pct(s["count_ok"], s["n"]), pct(s["three_ok"], s["three_n"]), pct(s["posture_ok"], s["n"]),
                  f"{s['palm_med']:.1f} / {s['palm_p90']:.1f}", f"{s['palm_rel_med']:.2f}",
                  f"{s['tip_med']:.1f} / {s['tip_p90']:.1f}", pct(s["hand_ok"], s["hand_n"])]]))
    print(f"\nWithout hands whose extended fingertips are hidden (GT fingertips_visible) and without 'relaxed' (GT: 0 "
          f"extended, but half-curled fingers stick out of the silhouette): finger count {pct(s['vis_ok'], s['vis_n'])}, "
          f"open/point/grab {pct(s['vis_three_ok'], s['vis_three_n'])}")
    og = sum(r["posture"] == "open" and r["got_posture"] == "grab" for r in rows)
    go = sum(r["posture"] == "grab" and r["got_posture"] == "open" for r in rows)
    print(f"\nWorst confusions (the open hand is the tracker's anchor, a fist grabs): open read as grab {og}, "
          f"grab read as open {go}")
    print("\nHandedness by GT side (right / told / all hands; left = the anchor, palm towards the camera): " +
          ", ".join(f"{k} {v[0]}/{v[1]}/{v[2]}" for k, v in s["hand_by_side"].items()))
    keys = sorted({r["key"] for r in rows})
    print()
    print(table(["posture key", "hands", "count ok", "posture ok", "palm err px (median)", "predicted counts"],
                [[k, sum(r["key"] == k for r in rows),
                  sum(r["key"] == k and r["got"] == r["count"] for r in rows),
                  sum(r["key"] == k and r["got_posture"] == r["posture"] for r in rows),
                  f"{np.median([r['palm_err'] for r in rows if r['key'] == k and r['palm_err'] is not None] or [np.nan]):.1f}",
                  " ".join(str(r["got"]) for r in rows if r["key"] == k)[:80]] for k in keys]))
    print()
    print(confusion([r["count"] for r in rows], [r["got"] + 1 for r in rows], [str(i) for i in range(6)],
                    ["none"] + [str(i) for i in range(6)], "Finger count confusion:"))
    print()
    print(confusion([POSTURES.index(r["posture"]) for r in rows],
                    [POSTURES.index(r["got_posture"]) if r["got_posture"] in POSTURES else 4 for r in rows],
                    POSTURES, POSTURES + ["none"], "Posture confusion:"))


# --------------------------------------------------------------------------------------------------- real photos
def eval_real(montage: str | None, masks_dir: str | None = None) -> dict:
    res = []
    tiles = []
    for r in read_labels():
        img = cv2.imread(str(REAL / "images" / r["file"]))
        x0, y0, x1, y1 = r["box"]
        det = HandDetector()
        hands = det.detect(img)
        match = next((hd for hd in hands if x0 <= hd.palm_center[0] <= x1 and y0 <= hd.palm_center[1] <= y1), None)
        # features only, on the detector's skin mask (the component covering most of the box)
        seg = None
        if masks_dir:  # skin masks saved earlier (isolates the features from changes in the segmentation)
            seg = cv2.imread(os.path.join(masks_dir, Path(r["file"]).stem + ".png"), cv2.IMREAD_GRAYSCALE)
        if seg is None:
            seg = HandDetector().segment(img)
        n, lab = cv2.connectedComponents((seg > 0).astype(np.uint8), connectivity=8)
        inbox = lab[y0:y1, x0:x1]
        mhand, comp = None, None
        if n > 1 and inbox.any():
            j = int(np.argmax(np.bincount(inbox[inbox > 0].ravel(), minlength=n)[1:])) + 1
            comp = (lab == j).astype(np.uint8)
            k = 3  # the detector's working resolution for 800x600 (work_width 256)
            small = cv2.resize(comp * 255, (seg.shape[1] // k, seg.shape[0] // k), interpolation=cv2.INTER_AREA)
            mhand = analyse_mask(small >= 128)
            if mhand is not None:
                apply_posture(mhand)
                mhand = mhand.scaled(float(k))
        # the detector's trusted-mask path on the same skin mask (blob choice + features, no colour rules)
        th = HandDetector(use_faces=False).hands_from_mask(seg)
        tmatch = next((hd for hd in th if x0 <= hd.palm_center[0] <= x1 and y0 <= hd.palm_center[1] <= y1), None)
        row = {"file": r["file"], "count": r["count"], "got": match.extended_fingers if match else -1,
               "trusted_got": tmatch.extended_fingers if tmatch else -1,
               "trusted_posture": tmatch.posture if tmatch else "none",
               "posture": match.posture if match else "none", "fp": len(hands) - (match is not None),
               "mask_got": mhand.extended_fingers if mhand else -1, "mask_posture": mhand.posture if mhand else "none"}
        res.append(row)
        if montage and (row["got"] != r["count"] or row["mask_got"] != r["count"]):
            vis = draw(seg > 0, match, f"{r['file'][:14]} {r['count']}->{row['got']} mask {row['mask_got']}", 320)
            s = 320.0 / max(seg.shape)
            cv2.rectangle(vis, (int(x0 * s), int(y0 * s)), (int(x1 * s), int(y1 * s)), (0, 255, 0), 1)
            tiles.append(vis)
    if montage:
        write_montage(tiles, os.path.join(montage, "real_fail.png"), cols=4)
    return {"rows": res}


def print_real(r) -> None:
    rows = r["rows"]
    n = len(rows)
    post = [x for x in rows if x["count"] in REAL_POSTURE]
    print(f"\n## Real photos (tests/data/real_hands, {n} photos)\n")
    print(table(["input", "finger count", f"grab/point/open ({len(post)})", "false hands"],
                [["HandDetector.detect (segmentation + features)", pct(sum(x["got"] == x["count"] for x in rows), n),
                  pct(sum(x["posture"] == REAL_POSTURE[x["count"]] for x in post), len(post)),
                  sum(x["fp"] for x in rows)],
                 ["hands_from_mask(skin mask) (blob choice + features)",
                  pct(sum(x["trusted_got"] == x["count"] for x in rows), n),
                  pct(sum(x["trusted_posture"] == REAL_POSTURE[x["count"]] for x in post), len(post)), "-"],
                 ["features on the detector's skin mask (box component)",
                  pct(sum(x["mask_got"] == x["count"] for x in rows), n),
                  pct(sum(x["mask_posture"] == REAL_POSTURE[x["count"]] for x in post), len(post)), "-"]]))
    print()
    print(confusion([x["count"] for x in rows], [x["got"] + 1 for x in rows], [str(i) for i in range(6)],
                    ["none"] + [str(i) for i in range(6)], "Finger count confusion (detect):"))
    print()
    print(confusion([x["count"] for x in rows], [x["mask_got"] + 1 for x in rows], [str(i) for i in range(6)],
                    ["none"] + [str(i) for i in range(6)], "Finger count confusion (features on skin mask):"))
    bad = [f"{x['file']} {x['count']}->{x['got']}/{x['trusted_got']}/{x['mask_got']}" for x in rows
           if x["got"] != x["count"] or x["mask_got"] != x["count"] or x["trusted_got"] != x["count"]]
    if bad:
        print("\nwrong (true -> detect / hands_from_mask / box component): " + ", ".join(bad))


# --------------------------------------------------------------------------------------------------- speed
def bench_speed(roots: list, n_repeat: int = 3) -> list:
    """Median CPU ms (one OpenCV thread) of (a) analyse_mask + posture per hand on the crop the detector passes
    (the blob at work resolution: 640x480 -> 213x160), (b) HandDetector.hands_from_mask per 640x480 exact mask
    (blob search + features of every candidate), (c) HandDetector.detect per real photo (segmentation +
    features; last_timings split) and (d) the same on synthetic rendered 640x480 frames."""
    cv2.setNumThreads(1)
    crops, frames, images = [], [], []
    for root in roots:
        for p in sorted(glob.glob(os.path.join(root, "**", "masks", "left", "*.png"), recursive=True))[:60:3]:
            lab = cv2.imread(p, cv2.IMREAD_UNCHANGED)
            if lab.ndim == 3:
                lab = lab[..., 0]
            frames.append(((lab > 0) * 255).astype(np.uint8))
            img = cv2.imread(p.replace(os.sep + "masks" + os.sep + "left" + os.sep, os.sep + "left" + os.sep)
                             .replace(".png", ".jpg"))
            if img is not None:
                images.append(img)
            for lid in (1, 2):
                m = (lab == lid).astype(np.uint8)
                if m.sum() < 200:
                    continue
                small = cv2.resize(m * 255, (m.shape[1] // 3, m.shape[0] // 3), interpolation=cv2.INTER_LINEAR) >= 128
                x, y, w, h = cv2.boundingRect(small.astype(np.uint8))
                crops.append(small[max(0, y - 2):y + h + 2, max(0, x - 2):x + w + 2].astype(np.uint8))
    photos = [cv2.imread(str(REAL / "images" / name)) for name in sorted(os.listdir(REAL / "images"))] \
        if (REAL / "images").is_dir() else []
    photos = [im for im in photos if im is not None]

    def timed(fn, items, det=None):
        cpu, seg, feat = [], [], []
        for _ in range(n_repeat):
            for it in items:
                c0 = time.process_time()
                fn(it)
                cpu.append((time.process_time() - c0) * 1000)
                if det is not None and det.last_timings:
                    seg.append(det.last_timings.get("segment", 0.0))
                    feat.append(det.last_timings.get("features", 0.0))
        return cpu, seg, feat

    def per_hand(m):
        h = analyse_mask(m)
        if h is not None:
            apply_posture(h)

    out = []
    det = HandDetector(use_faces=False, adapt=False)
    for name, fn, items, d in (("analyse_mask + posture, per hand (work-res crop)", per_hand, crops, None),
                               ("hands_from_mask, per 640x480 exact mask", det.hands_from_mask, frames, None)):
        if items:
            cpu, _, _ = timed(fn, items, d)
            out.append([name, len(items), f"{statistics.median(cpu):.3f}", f"{np.percentile(cpu, 90):.3f}", "-", "-"])
    for name, items in (("detect, per real photo (24)", photos), ("detect, per synthetic 640x480 frame", images)):
        if items:
            dd = HandDetector()  # as a user runs it (faces every face_interval frames, adaptation on)
            items = [cv2.resize(im, (640, 480), interpolation=cv2.INTER_AREA) if im.shape[1] != 640 else im
                     for im in items]
            cpu, seg, feat = timed(dd.detect, items, dd)
            out.append([name, len(items), f"{statistics.median(cpu):.3f}", f"{np.percentile(cpu, 90):.3f}",
                        f"{statistics.median(seg):.3f}" if seg else "-", f"{statistics.median(feat):.3f}" if feat else "-"])
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="features + posture benchmark")
    ap.add_argument("--only", choices=("sil", "synth", "real", "speed"), action="append")
    ap.add_argument("--sil-step", type=int, default=1, help="use every N-th silhouette")
    ap.add_argument("--synth-root", action="append", help="folder(s) with synthetic sessions")
    ap.add_argument("--direct", action="store_true", help="synthetic: analyse_mask on the full-res mask directly")
    ap.add_argument("--montage", help="write failure montages to this folder")
    ap.add_argument("--real-masks", help="folder of saved skin masks <stem>.png for the real photos (features "
                    "measured on a fixed segmentation)")
    ap.add_argument("--json", help="also write the summary numbers as JSON")
    a = ap.parse_args(argv)
    only = set(a.only or ("sil", "synth", "real", "speed"))
    roots = a.synth_root or ["/tmp/handar/data"]
    summary = {}
    print("# HandAR features + posture benchmark\n")
    print(f"OpenCV {cv2.__version__}, numpy {np.__version__}, load average {os.getloadavg()[0]:.1f}")
    if "sil" in only:
        t0 = time.time()
        r = eval_sil(a.sil_step, a.montage)
        print_sil(r)
        print(f"\n({time.time() - t0:.1f} s)")
        summary["silhouettes"] = {"acc": r["acc"], "n": r["n"]}
    if "synth" in only:
        rows = synth_rows(roots, a.montage, direct=a.direct)
        if rows:
            print_synth(rows, "direct analyse_mask, full res" if a.direct else "HandDetector.hands_from_mask")
            summary["synthetic"] = summarise_synth(rows)
            if a.montage:
                write_montage([r["tile"] for r in rows if "tile" in r][:96], os.path.join(a.montage, "synth_fail.png"))
        else:
            print(f"\n## Synthetic exact masks\n\nno ground_truth.jsonl under {roots}")
    if "real" in only:
        r = eval_real(a.montage, a.real_masks)
        print("\n(skin masks from " + (a.real_masks or "HandDetector().segment, current code") + ")")
        print_real(r)
        rows = r["rows"]
        summary["real"] = {"count_acc": float(np.mean([x["got"] == x["count"] for x in rows])),
                           "mask_count_acc": float(np.mean([x["mask_got"] == x["count"] for x in rows]))}
    if "speed" in only:
        sp = bench_speed(roots)
        print("\n## Speed (CPU ms, cv2.setNumThreads(1); detect's split from its last_timings, wall ms)\n")
        print(table(["what", "n", "median CPU ms", "p90 CPU ms", "segment ms (median)", "features ms (median)"], sp))
    if a.json:
        Path(a.json).write_text(json.dumps(summary, indent=2, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
