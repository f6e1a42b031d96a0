"""Benchmark of hand perception: prints accuracy tables, confusion matrices and speed.

    .venv/bin/python tools/bench_perception.py                  # everything (real photos + LOO, silhouettes, speed)
    .venv/bin/python tools/bench_perception.py --only real --sheet /tmp/sheet.png
    .venv/bin/python tools/bench_perception.py --only sil --sil-step 1
    .venv/bin/python tools/bench_perception.py --only dark       # the real photos under-exposed (gain, backlit)
    .venv/bin/python tools/bench_perception.py --only synth --synth-root /tmp/handar/data

Real photos (tests/data/real_hands, one hand each): a photo is right when a reported hand matches the labelled
box (palm centre inside it) and its finger count equals the label; postures map 0 -> grab, 1 -> point, 5 -> open.
Every other reported hand is a false positive; one whose palm centre lies on a face (OpenCV Haar, run at full
resolution with permissive settings, plus the manual face boxes below) is a "face reported as a hand".
"Bundled model" uses the shipped histogram, which was learnt from these same photos; "leave-one-out" re-learns the
model without the photo under test (the honest estimate for photos we were not given); "prior only" uses no learnt
histogram at all (literature prior + per-image adaptation).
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
from benchlib import POSTURE_OF_COUNT, REAL, SIL, SIL_COUNT, SIL_NAMES, confusion, read_labels, table  # noqa: E402

from blender_handar.perception import HandDetector, SkinModel  # noqa: E402



def face_regions(img) -> list:
    from blender_handar.perception.faces import _cascade
    gray = cv2.equalizeHist(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY))
    out = []
    for name in ("haarcascade_frontalface_default.xml", "haarcascade_frontalface_alt2.xml", "haarcascade_profileface.xml"):
        c = _cascade(name)
        if c is None:
            continue
        for f in c.detectMultiScale(gray, 1.1, 3, minSize=(60, 60)):
            out.append(tuple(int(v) for v in f))
    return out


DARK_VARIANTS = {
    # name: (description, transform(img, rng) -> img); every variant ends with sensor noise and a JPEG round trip
    # (quality 80) so that the chroma of the dark pixels is quantised as in a real under-exposed capture
    "gain 0.35": "every pixel x0.35 (exposure set for a scene 3x brighter)",
    "backlit (Y^2)": "luminance Y -> 255 (Y/255)^2, colour ratios kept: mid tones (the hand) dark, bright parts "
                     "(windows, lamps, walls) stay bright",
    "spotlit": "the room x0.3, the hand (its grabCut mask, dilated and feathered) as captured: a well-lit hand in a "
               "dark room must not be harmed by the exposure normalisation",
}
DARK_SKIP_MEAN_Y = 80.0  # photos already darker than this (the two real dark photos) are not darkened again


def darken(img: np.ndarray, variant: str, seed: int = 0, hand=None) -> np.ndarray:
    """An honestly under-exposed version of a real photo: an exposure change (all channels scaled alike, so that
    chroma shrinks with luminance as in a real under-exposed capture), sensor noise (sigma 1.5 levels) and a JPEG
    round trip at quality 80 (re-quantised chroma)."""
    f = img.astype(np.float32)
    if variant == "gain 0.35":
        f *= 0.35
    elif variant == "spotlit":
        m = cv2.dilate(hand, np.ones((15, 15), np.uint8)).astype(np.float32) / 255.0
        f *= (0.3 + 0.7 * cv2.GaussianBlur(m, (31, 31), 0))[..., None]
    elif variant == "backlit (Y^2)":
        y = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY).astype(np.float32)
        g = np.maximum(y, 1.0) / 255.0  # Y' / Y = Y / 255
        f *= g[..., None]
    else:
        raise ValueError(variant)
    f += np.random.default_rng(seed).normal(0.0, 1.5, f.shape).astype(np.float32)
    out = np.clip(f + 0.5, 0, 255).astype(np.uint8)
    ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, 80])
    return cv2.imdecode(buf, cv2.IMREAD_COLOR)


def eval_real(model_for=None, label="bundled", sheet=None, verbose=False, variant=None, seeds: int = 1) -> dict:
    rows = read_labels()
    res = []
    tiles = []
    jobs = [(i, r, k) for i, r in enumerate(rows) for k in range(seeds if variant is not None else 1)]
    for i, r, k in jobs:
        img = cv2.imread(str(REAL / "images" / r["file"]))
        if variant is not None:
            if float(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY).mean()) < DARK_SKIP_MEAN_Y:
                continue
            hand = None
            if variant == "spotlit":
                from train_skin_model import cached_hand_mask
                hand = cached_hand_mask(r["file"], img, r["box"])
            img = darken(img, variant, seed=i + 1000 * k, hand=hand)
        model = model_for(r) if model_for else None
        det = HandDetector(skin_model=SkinModel(model=model) if model is not None else None)
        hands = det.detect(img)
        x0, y0, x1, y1 = r["box"]
        match = None
        fps = []
        for hd in hands:
            u, v = hd.palm_center
            if match is None and x0 <= u <= x1 and y0 <= v <= y1:
                match = hd
            else:
                fps.append(hd)
        faces = face_regions(img)
        on_face = sum(1 for hd in fps if any(fx <= hd.palm_center[0] <= fx + fw and fy <= hd.palm_center[1] <= fy + fh
                                             for (fx, fy, fw, fh) in faces))
        got = match.extended_fingers if match else -1
        res.append({"file": r["file"], "count": r["count"], "got": got, "posture": match.posture if match else "none",
                    "fp": len(fps), "face_fp": on_face, "largest_ok": bool(hands) and hands[0] is match})
        if verbose:
            print(f"  {r['file']:32s} true {r['count']} got {got:2d} {res[-1]['posture']:6s} fp {len(fps)} "
                  f"face {on_face}", file=sys.stderr)
        if sheet:
            from blender_handar.commands.detect import overlay
            rej = det.rejected_candidates()
            vis = overlay(img, det.segment(img), hands, det.last_faces, rej)
            cv2.rectangle(vis, (x0, y0), (x1, y1), (0, 255, 0), 1)
            ok = got == r["count"]
            cv2.putText(vis, f"{Path(r['file']).stem[-8:]} true {r['count']} got {got}", (10, 30),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.9, (0, 200, 0) if ok else (0, 0, 255), 2)
            tiles.append(cv2.resize(vis, (400, 300)))
    if sheet and tiles:
        while len(tiles) % 4:
            tiles.append(np.zeros_like(tiles[0]))
        grid = np.vstack([np.hstack(tiles[i:i + 4]) for i in range(0, len(tiles), 4)])
        cv2.imwrite(sheet, grid)
    n = len(res)
    count_ok = sum(x["got"] == x["count"] for x in res)
    post = [x for x in res if x["count"] in POSTURE_OF_COUNT]
    post_ok = sum(x["posture"] == POSTURE_OF_COUNT[x["count"]] for x in post)
    out = {"label": label, "n": n, "count_acc": count_ok / n, "posture_n": len(post),
           "posture_acc": post_ok / max(1, len(post)), "fp": sum(x["fp"] for x in res),
           "face_fp": sum(x["face_fp"] for x in res), "found": sum(x["got"] >= 0 for x in res),
           "largest_ok": sum(x["largest_ok"] for x in res), "rows": res}
    return out


def textbook_count(img) -> tuple:
    """The textbook baseline: fixed YCrCb box (Cr 133-173, Cb 77-127), largest blob, convex hull + convexity
    defects deeper than a quarter of the blob's inscribed radius; count = defects + 1 (0 without defects).
    Returns (count, palm centre)."""
    ycc = cv2.cvtColor(img, cv2.COLOR_BGR2YCrCb)
    m = cv2.inRange(ycc, (0, 133, 77), (255, 173, 127))
    m = cv2.morphologyEx(m, cv2.MORPH_OPEN, np.ones((5, 5), np.uint8))
    cs, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not cs:
        return -1, None
    c = max(cs, key=cv2.contourArea)
    blob = np.zeros_like(m)
    cv2.drawContours(blob, [c], -1, 255, -1)
    _, r, _, loc = cv2.minMaxLoc(cv2.distanceTransform(blob, cv2.DIST_L2, 3))
    hull = cv2.convexHull(c, returnPoints=False)
    try:
        d = cv2.convexityDefects(c, hull)
    except cv2.error:
        d = None
    n = 0 if d is None else int(np.sum(d[:, 0, 3] / 256.0 > 0.25 * r))
    return (min(5, n + 1) if n else 0), loc


def eval_textbook() -> dict:
    rows = read_labels()
    ok = 0
    for r in rows:
        n, loc = textbook_count(cv2.imread(str(REAL / "images" / r["file"])))
        x0, y0, x1, y1 = r["box"]
        ok += bool(loc is not None and x0 <= loc[0] <= x1 and y0 <= loc[1] <= y1 and n == r["count"])
    return {"n": len(rows), "ok": ok}


def print_dark(results: list) -> None:
    print(f"\n## Darkened real photos (the real photos with mean grey >= {DARK_SKIP_MEAN_Y:.0f}, under-exposed by "
          f"tools/bench_perception.py:darken, noise + JPEG q80; {results[0]['n']} pictures per row: each photo with "
          f"{results[0]['seeds']} noise seed(s))\n")
    for k, v in DARK_VARIANTS.items():
        print(f"* {k}: {v}")
    print()
    print(table(["variant", "skin model", "hand found", "finger count", "grab/point/open", "false hands",
                 "faces reported"],
                [[r["variant"], r["label"], f"{r['found']}/{r['n']}",
                  f"{r['count_acc'] * 100:.1f} % ({round(r['count_acc'] * r['n'])}/{r['n']})",
                  f"{r['posture_acc'] * 100:.1f} % ({round(r['posture_acc'] * r['posture_n'])}/{r['posture_n']})",
                  r["fp"], r["face_fp"]] for r in results]))


def print_real(results: list) -> None:
    print("\n## Real photos (tests/data/real_hands, 24 photos, 800x600)\n")
    print(table(["skin model", "hand found", "largest = hand", "finger count", "grab/point/open",
                 "false hands", "faces reported"],
                [[r["label"], f"{r['found']}/{r['n']}", f"{r['largest_ok']}/{r['n']}",
                  f"{r['count_acc'] * 100:.1f} % ({round(r['count_acc'] * r['n'])}/{r['n']})",
                  f"{r['posture_acc'] * 100:.1f} % ({round(r['posture_acc'] * r['posture_n'])}/{r['posture_n']})",
                  r["fp"], r["face_fp"]] for r in results]))
    for r in results:
        labels = [x["count"] for x in r["rows"]]
        preds = [x["got"] + 1 for x in r["rows"]]
        print()
        print(confusion(labels, preds, [str(i) for i in range(6)], ["none"] + [str(i) for i in range(6)],
                        f"Finger count confusion ({r['label']}):"))


def loo_model_for():
    from train_skin_model import build_model
    cache = {}

    def f(r):
        if r["file"] not in cache:
            m = build_model(exclude={r["file"]})
            cache[r["file"]] = (m["skin"] / m["skin"].sum(), m["nonskin"] / m["nonskin"].sum())
        return cache[r["file"]]
    return f


def prior_model_for():
    from blender_handar.perception.skin import BINS, literature_prior
    m = (literature_prior(), np.full((BINS, BINS), 1.0 / BINS ** 2, np.float32))
    return lambda r: m


def eval_sil(step: int = 1) -> dict:
    d = np.load(SIL)
    ims, lbs = d["images"], d["labels"]
    idx = np.arange(0, len(lbs), step)
    det = HandDetector()
    preds, labels = [], []
    for i in idx:
        m = ims[i].astype(np.uint8) * 255
        hands = det.hands_from_mask(cv2.resize(m, (128, 128), interpolation=cv2.INTER_LINEAR))
        preds.append(hands[0].extended_fingers if hands else 0)
        labels.append(int(lbs[i]))
    ok = [p == SIL_COUNT[l] for p, l in zip(preds, labels)]
    per = []
    for c in range(7):
        sel = [o for o, l in zip(ok, labels) if l == c]
        per.append([SIL_NAMES[c], SIL_COUNT[c], len(sel), f"{100 * np.mean(sel):.1f} %" if sel else "-"])
    return {"acc": float(np.mean(ok)), "n": len(ok), "per": per, "labels": labels, "preds": preds}


def print_sil(r) -> None:
    print(f"\n## Silhouettes (tests/data/silhouettes, finger count from the mask alone, {r['n']} masks)\n")
    print(table(["class", "expected count", "masks", "count accuracy"], r["per"] + [["all", "", r["n"],
                                                                                      f"{100 * r['acc']:.1f} %"]]))
    print()
    print(confusion(r["labels"], r["preds"], SIL_NAMES, [str(i) for i in range(6)], "Finger count confusion:"))


def eval_synth(root: str) -> dict | None:
    """Synthetic sessions (``handar synth``): every ``ground_truth.jsonl`` under ``root``; the left camera's image
    ``left/NNNNNN.jpg`` and, separately, its exact hand masks ``masks/left/NNNNNN.png`` (labels 1, 2 = hands).
    Every hand visible in the left view counts (also those whose palm centre is hidden); a reported hand is matched
    to a GT hand when its palm centre lies on that hand's render mask (dilated by 4 px); every other reported hand
    is a false hand. The palm centre error is measured where the GT palm centre is visible."""
    files = sorted(glob.glob(os.path.join(root, "**", "ground_truth.jsonl"), recursive=True))
    if not files:
        return None
    from blender_handar.fileio import read_jsonl
    rows = []
    for gt_path in files:
        base = Path(gt_path).parent
        for rec in read_jsonl(gt_path):
            fr = int(rec.get("frame", 0))
            img = cv2.imread(str(base / "left" / f"{fr:06d}.jpg"))
            if img is None:
                img = cv2.imread(str(base / "left" / f"{fr:06d}.png"))
            if img is None:
                continue
            lab = cv2.imread(str(base / "masks" / "left" / f"{fr:06d}.png"), cv2.IMREAD_UNCHANGED)
            hands = HandDetector().detect(img)
            used = set()
            for gt in rec.get("hands", []):
                pc = gt.get("palm_center_px", {})
                pc = pc.get("left") if isinstance(pc, dict) else pc
                lid = 1 if gt.get("side") == "left" else 2
                region = None
                if lab is not None:
                    region = cv2.dilate((lab == lid).astype(np.uint8), np.ones((9, 9), np.uint8))
                    if not region.any():
                        continue  # this hand is not in the left view
                elif pc is None:
                    continue
                # a detected hand is this GT hand when its palm centre lies on the hand's render mask (every hand,
                # also those whose palm centre is hidden, e.g. behind the curled fingers of a point); without a
                # mask: within 2.5 palm radii of the GT palm centre
                best = None
                for i, h in enumerate(hands):
                    if i in used:
                        continue
                    u, v = int(round(h.palm_center[0])), int(round(h.palm_center[1]))
                    if region is not None:
                        ok = 0 <= v < region.shape[0] and 0 <= u < region.shape[1] and region[v, u] > 0
                    else:
                        ok = math.hypot(h.palm_center[0] - pc[0], h.palm_center[1] - pc[1]) <= 2.5 * h.palm_radius
                    if ok and (best is None or pc is None or math.hypot(h.palm_center[0] - pc[0], h.palm_center[1] - pc[1])
                                < math.hypot(hands[best].palm_center[0] - pc[0], hands[best].palm_center[1] - pc[1])):
                        best = i
                if best is not None:
                    used.add(best)
                    best = hands[best]
                pc_vis = pc is not None and gt.get("palm_center_visible", {}).get("left", True)
                mhand = None
                if lab is not None:
                    mh = HandDetector().hands_from_mask(((lab == lid) * 255).astype(np.uint8))
                    mhand = mh[0] if mh else None
                rows.append({"session": base.name, "frame": fr, "key": gt.get("posture_key", gt.get("posture")),
                             "background": rec.get("background", "?"),
                             "posture": gt.get("posture"), "count": gt.get("extended_fingers"),
                             "got": best.extended_fingers if best else -1, "got_posture": best.posture if best else "none",
                             "mask_got": mhand.extended_fingers if mhand else -1,
                             "mask_posture": mhand.posture if mhand else "none",
                             "palm_err": math.hypot(best.palm_center[0] - pc[0], best.palm_center[1] - pc[1])
                             if best and pc_vis else None, "fp": 0})
            if rows:
                rows[-1]["fp"] += len(hands) - len(used)  # reported hands that are no GT hand
    if not rows:
        return None
    three = [r for r in rows if r["posture"] in ("open", "point", "grab")]
    return {"n": len(rows), "rows": rows,
            "count_acc": float(np.mean([r["got"] == r["count"] for r in rows])),
            "posture_acc": float(np.mean([r["got_posture"] == r["posture"] for r in three])) if three else 0.0,
            "mask_count_acc": float(np.mean([r["mask_got"] == r["count"] for r in rows])),
            "mask_posture_acc": float(np.mean([r["mask_posture"] == r["posture"] for r in three])) if three else 0.0,
            "n_three": len(three), "fp": sum(r["fp"] for r in rows),
            "palm_err_med": float(np.median([r["palm_err"] for r in rows if r["palm_err"] is not None] or [float("nan")]))}


def print_synth(r) -> None:
    print(f"\n## Synthetic sessions ({r['n']} hands)\n")
    print(table(["input", "finger count", f"open/point/grab ({r['n_three']})", "false hands", "palm centre err (px, median)"],
                [["rendered image (segmentation + features)", f"{100 * r['count_acc']:.1f} %",
                  f"{100 * r['posture_acc']:.1f} %", r["fp"], f"{r['palm_err_med']:.1f}"],
                 ["exact render mask (features only)", f"{100 * r['mask_count_acc']:.1f} %",
                  f"{100 * r['mask_posture_acc']:.1f} %", "-", "-"]]))
    bgs = sorted({str(x["background"]) for x in r["rows"]})
    print()
    print(table(["background", "hands", "found (image)", "count ok (image)", "count ok (mask)"],
                [[b, sum(str(x["background"]) == b for x in r["rows"]),
                  sum(str(x["background"]) == b and x["got"] >= 0 for x in r["rows"]),
                  sum(str(x["background"]) == b and x["got"] == x["count"] for x in r["rows"]),
                  sum(str(x["background"]) == b and x["mask_got"] == x["count"] for x in r["rows"])] for b in bgs]))
    keys = sorted({x["key"] for x in r["rows"]})
    print()
    print(table(["posture key", "hands", "count ok (image)", "count ok (mask)", "predicted counts (image)"],
                [[k, sum(x["key"] == k for x in r["rows"]),
                  sum(x["key"] == k and x["got"] == x["count"] for x in r["rows"]),
                  sum(x["key"] == k and x["mask_got"] == x["count"] for x in r["rows"]),
                  " ".join(str(x["got"]) for x in r["rows"] if x["key"] == k)] for k in keys]))


def speed_photos() -> list:
    """The 24 real photos resized to 640x480, with OpenCV on one thread (the speed target's conditions)."""
    cv2.setNumThreads(1)
    return [cv2.resize(cv2.imread(str(REAL / "images" / r["file"])), (640, 480), interpolation=cv2.INTER_AREA)
            for r in read_labels()]


def bench_speed(n_repeat: int = 5) -> dict:
    """Median wall-clock and CPU (process) time per call on the 24 photos resized to 640x480, one OpenCV thread.
    The CPU time is the fairer number on a shared machine (other jobs inflate the wall clock)."""
    imgs = speed_photos()

    def timed(fn, items):
        wall, cpu = [], []
        best = np.full(len(items), np.inf)
        for _ in range(n_repeat):
            for i, it in enumerate(items):
                t0, c0 = time.perf_counter(), time.process_time()
                fn(it)
                dt = (time.perf_counter() - t0) * 1000
                wall.append(dt)
                cpu.append((time.process_time() - c0) * 1000)
                best[i] = min(best[i], dt)
        # best of the repeats per image, then the median over images: the usual way to see through other jobs
        return statistics.median(wall), float(np.percentile(wall, 90)), statistics.median(cpu), float(np.median(best))

    out = {}
    det = HandDetector(use_faces=False)
    out["detect: segmentation + features + posture"] = timed(det.detect, imgs)
    det = HandDetector(use_faces=True)  # a sequence: the face detector runs every face_interval-th frame
    out[f"detect with face detector every {det.face_interval}th frame"] = timed(det.detect, imgs)
    det = HandDetector(use_faces=False)
    out["segment only (skin mask, full resolution)"] = timed(det.segment, imgs)
    masks = [det.segment(im) for im in imgs]
    out["hands_from_mask (features + posture)"] = timed(det.hands_from_mask, masks)
    return out


def bench_stages(n_repeat: int = 3) -> list:
    """Where detect()'s time goes on the 24 photos at 640x480 (one OpenCV thread): CPU ms per detect() call and calls
    per detect() of its stages, measured by wrapping them (nested stages are inside their callers' time; the
    wrapping adds ~1 us per call). Rows: (stage, ms per detect, calls per detect, share of detect)."""
    import functools

    from blender_handar.perception import detector as D

    imgs = speed_photos()
    tot, cnt = {}, {}
    stages = [("detect", D.HandDetector, "detect"),
              ("  skin probability (reduce, YCrCb, grey world, posterior, back-projection)", D.HandDetector,
               "probability"),
              ("  candidate mask (hysteresis, bridge cuts, faces)", D.HandDetector, "_candidate_mask"),
              ("    of which bridge cuts (thin strands, finger bridges)", D.HandDetector, "_split_mask"),
              ("  blobs: features + context + score + posture (all looks)", D.HandDetector, "_hands_from_small_mask"),
              ("    of which features.analyse_mask", D, "analyse_mask"),
              ("  second look: re-learnt colours (unsure hand)", D.HandDetector, "_relearn_hands"),
              ("  second look: room colours along the border (unsure hand)", D.HandDetector, "_border_look"),
              ("  person colour learning from the palm", D.HandDetector, "_learn_from_palm")]
    saved = []
    try:
        for label, obj, name in stages:
            f = getattr(obj, name)
            saved.append((obj, name, f))

            def wrap(f=f, label=label):
                @functools.wraps(f)
                def g(*a, **k):
                    c0 = time.process_time()
                    try:
                        return f(*a, **k)
                    finally:
                        tot[label] = tot.get(label, 0.0) + time.process_time() - c0
                        cnt[label] = cnt.get(label, 0) + 1
                return g
            setattr(obj, name, wrap())
        det = HandDetector(use_faces=False)
        for im in imgs[:4]:
            det.detect(im)
        tot.clear()
        cnt.clear()
        for _ in range(n_repeat):
            for im in imgs:
                det.detect(im)
    finally:
        for obj, name, f in saved:
            setattr(obj, name, f)
    n = cnt.get("detect", 0)
    rows = []
    for label, obj, name in stages:
        rows.append((label, 1000.0 * tot.get(label, 0.0) / n, cnt.get(label, 0) / n,
                     tot.get(label, 0.0) / max(tot.get("detect", 1e-9), 1e-9)))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="hand perception benchmark")
    ap.add_argument("--only", choices=("real", "loo", "dark", "sil", "synth", "speed"), action="append")
    ap.add_argument("--sil-step", type=int, default=1, help="use every N-th silhouette")
    ap.add_argument("--dark-seeds", type=int, default=2,
                    help="darkened versions (noise seeds) of each photo in --only dark (the counts on them vary with "
                         "the noise: more seeds, steadier numbers)")
    ap.add_argument("--synth-root", default="/tmp/handar/data")
    ap.add_argument("--sheet", help="write a contact sheet of the real-photo overlays (bundled model)")
    ap.add_argument("--verbose", action="store_true")
    ap.add_argument("--json", help="also write the numbers as JSON")
    a = ap.parse_args(argv)
    only = set(a.only or ("real", "loo", "dark", "sil", "synth", "speed"))
    summary = {}
    print("# HandAR perception benchmark\n")
    print(f"OpenCV {cv2.__version__}, numpy {np.__version__}")
    if only & {"real", "loo"}:
        res = []
        if "real" in only:
            res.append(eval_real(label="bundled (learnt on these 24)", sheet=a.sheet, verbose=a.verbose))
        if "loo" in only:
            res.append(eval_real(loo_model_for(), label="leave-one-out", verbose=a.verbose))
            res.append(eval_real(prior_model_for(), label="prior only (no learnt histogram)", verbose=a.verbose))
        print_real(res)
        tb = eval_textbook()
        print(f"\nTextbook baseline (fixed YCrCb box, largest blob, hull + convexity defects): finger count right "
              f"on {tb['ok']}/{tb['n']} photos ({100 * tb['ok'] / tb['n']:.1f} %)")
        summary["textbook"] = tb
        summary["real"] = [{k: v for k, v in r.items() if k != "rows"} for r in res]
    if "dark" in only:
        res = []
        for v in DARK_VARIANTS:
            for lab, mf in (("bundled", None), ("leave-one-out", loo_model_for())):
                r = eval_real(mf, label=lab, verbose=a.verbose, variant=v, seeds=a.dark_seeds)
                r["variant"], r["seeds"] = v, a.dark_seeds
                res.append(r)
        print_dark(res)
        summary["dark"] = [{k: v for k, v in r.items() if k != "rows"} for r in res]
    if "sil" in only:
        r = eval_sil(a.sil_step)
        print_sil(r)
        summary["silhouettes"] = {"acc": r["acc"], "n": r["n"]}
    if "synth" in only:
        r = eval_synth(a.synth_root)
        if r is None:
            print(f"\n## Synthetic sessions\n\nno ground_truth.jsonl under {a.synth_root}")
        else:
            print_synth(r)
            summary["synthetic"] = {k: v for k, v in r.items() if k != "rows"}
    if "speed" in only:
        sp = bench_speed()
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
        print(f"\n## Speed (640x480, cv2.setNumThreads(1), 24 photos x 5, load average {load:.1f} on {os.cpu_count()} cores)\n")
        print(table(["stage", "median wall ms", "90th pct wall ms", "median CPU ms", "median of best-of-5 ms"],
                    [[k, f"{v[0]:.2f}", f"{v[1]:.2f}", f"{v[2]:.2f}", f"{v[3]:.2f}"] for k, v in sp.items()]))
        summary["speed_ms"] = {k: v[0] for k, v in sp.items()}
        st = bench_stages()
        print("\nWhere detect()'s CPU time goes (the same photos, 3 passes, mean per detect() call; indented rows are "
              "inside the row above; the mask and blob rows count every look, the second-look rows are the part of "
              "that spent in second looks, with their own probability and mask):\n")
        print(table(["stage", "mean CPU ms per detect", "calls per detect", "share"],
                    [[lab, f"{ms:.2f}", f"{c:.2f}", f"{100 * sh:.0f} %"] for lab, ms, c, sh in st]))
        summary["speed_stages_ms"] = {lab.strip(): ms for lab, ms, _c, _sh in st}
    if a.json:
        Path(a.json).write_text(json.dumps(summary, indent=2, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
