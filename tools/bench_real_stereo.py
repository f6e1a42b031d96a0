"""The stereo tracker on REAL hand appearance: pseudo-stereo pairs built from the 24 real photos.

    .venv/bin/python tools/bench_real_stereo.py [--depth 0.45] [--wall 3.0] [--sheet /tmp/real_stereo.png]
        [--pad-left] [--no-handmask] [--arm-near] [--jitter N] [--time]
        [--right-gain G] [--right-wb R,B] [--right-blur S] [--right-dy PX] [--right-noise SIGMA] [--right-real]
        [--face-depth Z]

We have no real stereo images of hands, so each real photo (tests/data/real_hands) becomes the LEFT view of a
rectified pair, and a RIGHT view is composed from it with known geometry: the hand (grabCut inside the labelled
box) is a layer at ``--depth`` metres, the rest of the room (the hand inpainted away) a layer at ``--wall`` metres,
each shifted by its disparity d = f B / z (f 600 px at 640x480, B 60 mm). The pair is fronto-parallel, so the
true palm normal is the camera's -Z axis and the true palm depth is ``--depth``.

What this measures: whether depth-gated segmentation, association and the palm plane work on real skin colours,
real rooms and real faces (the faces and walls stay at the far depth), not only on renders. What it does not:
perspective between the views, real stereo noise, slanted palms (the synthetic sessions cover those).

Known biases of the construction (read the numbers with them): the hand layer is grabCut's hand inside the
labelled box, so the FOREARM outside the box is part of the far room - the skin colour right around the wrist is
"far", harder than a real arm, which is as near as the hand; on a few photos grabCut's layer holds background
inside the box (2_pic00057/61: parts of the door; 2_pic00189: the window) which then counts as "near".
``--arm-near`` puts the skin attached to the hand (the detector's skin segmentation, faces excluded) into the near
layer too.

Printed: per photo the tracker's hand (nearest to the labelled box), its finger count and posture against the
label, palm depth error and normal angle, the IoU of the depth-gated left mask with the hand layer (segmentation
alone, before features); then the totals, beside the single-image detector on the same photo. ``--no-pad-left``: the
depth segmenter's SGBM does NOT see the left ~30 % of the picture (DepthSegmenter.pad_left = False; on by default,
``--pad-left`` kept for old command lines); ``--no-handmask``: the depth-gated masks without blender_handar/handmask.py (the per-frame near/far
colour ratio alone), for before/after.

A second camera that is not the first: ``--right-gain`` (exposure, all channels x G), ``--right-wb R,B`` (red and
blue channel gains), ``--right-blur`` (Gaussian sigma, px), ``--right-dy`` (vertical shift, residual rectification
error, px), ``--right-noise`` (sensor noise sigma) perturb ONLY the right view (see perturb_right);
``--right-real`` = gain 0.8, wb 1.1,0.92, blur 0.8, dy 1.0 (a realistic pair of webcams).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))
from benchlib import POSTURE_OF_COUNT, REAL, read_labels, table  # noqa: E402
from train_skin_model import cached_hand_mask  # noqa: E402

from blender_handar.calibration import StereoCalibration  # noqa: E402
from blender_handar.perception import HandDetector  # noqa: E402
from blender_handar.stereo import StereoSettings  # noqa: E402
from blender_handar.tracker import Tracker, TrackerSettings  # noqa: E402


def flat_settings() -> TrackerSettings:
    """The tracker's defaults, except that the hand is a flat layer here: a real hand's outline runs along its
    mid-plane, so the tracker moves the palm plane by ``outline_depth_m`` (8.5 mm) to the palm's front; a photo has
    no thickness, so that offset would be a pure bias of this construction."""
    return TrackerSettings(anchor_hand="any", stereo=StereoSettings(outline_depth_m=0.0))

W, H, F, B = 640, 480, 600.0, 0.06


def shift(img, d: float):
    """The view of a fronto-parallel layer from the right camera: x_right = x_left - d."""
    M = np.float32([[1, 0, -d], [0, 1, 0]])
    return cv2.warpAffine(img, M, (img.shape[1], img.shape[0]), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE)


def perturb_right(right, gain: float = 1.0, wb=None, blur: float = 0.0, dy: float = 0.0, noise: float = 0.0,
                  seed: int = 0):
    """A second camera that is not the first one: exposure gain (all channels x ``gain``), white balance (red and
    blue channel gains ``wb`` = (R, B), BGR images), defocus / softer lens (Gaussian, sigma ``blur`` px), residual
    vertical misalignment after rectification (``dy`` px, sub-pixel by linear interpolation) and sensor noise
    (Gaussian, sigma ``noise`` grey levels). Applied in that order (optics, then sensor); the left view is untouched."""
    out = right.astype(np.float32)
    if dy:
        M = np.float32([[1, 0, 0], [0, 1, dy]])
        out = cv2.warpAffine(out, M, (out.shape[1], out.shape[0]), flags=cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_REPLICATE)
    if blur > 0:
        out = cv2.GaussianBlur(out, (0, 0), blur)
    g = np.array([gain, gain, gain], np.float32)
    if wb is not None:
        g *= np.array([wb[1], 1.0, wb[0]], np.float32)  # BGR: blue, green, red
    out = out * g
    if noise > 0:
        out = out + np.random.default_rng(seed).normal(0, noise, out.shape).astype(np.float32)
    return np.clip(out + 0.5, 0, 255).astype(np.uint8) if (dy or blur or noise or (g != 1).any()) else right


def make_pair(img, mask, z_hand: float, z_wall: float, face=None, z_face: float | None = None):
    """(left, right): the room at ``z_wall`` (the near layers inpainted away), then the optional ``face`` layer
    (0/255 mask) at ``z_face``, then the hand layer at ``z_hand`` on top (the hand in front of the face)."""
    d_hand, d_wall = F * B / z_hand, F * B / z_wall
    near = mask if face is None else np.maximum(mask, face)
    grow = cv2.dilate(near, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (9, 9)))
    room = cv2.inpaint(img, grow, 5, cv2.INPAINT_TELEA)
    right = shift(room, d_wall)
    if face is not None:
        d_face = F * B / z_face
        f_r = shift(face, d_face) > 127
        right[f_r] = shift(img, d_face)[f_r]
    m_r = shift(mask, d_hand) > 127
    right[m_r] = shift(img, d_hand)[m_r]
    return img, right


def face_layer(img, hand):
    """A face within reach: the ellipse around each face OpenCV's Haar cascades find (forehead to chin, a little
    hair) as a 0/255 layer, without the hand's pixels, and the face boxes; (None, []) when the photo shows none."""
    from blender_handar.perception.faces import detect_faces, face_ellipse

    faces = detect_faces(img)
    if not faces:
        return None, []
    m = np.zeros(img.shape[:2], np.uint8)
    for b in faces:
        c, axes = face_ellipse(b)
        cv2.ellipse(m, c, axes, 0, 0, 360, 255, -1)
    m[hand > 127] = 0
    return m, faces


def with_arm(img, hand):
    """The hand layer plus the skin it is attached to outside it (the forearm, cut by the labelled box otherwise):
    the detector's skin segmentation's components that touch the hand, faces excluded. A real forearm is as near as
    the hand; the default construction leaves it in the far room."""
    from blender_handar.perception.faces import detect_faces

    skin = HandDetector().segment(img) > 0
    faces = detect_faces(img)
    n, lab = cv2.connectedComponents((skin | (hand > 127)).astype(np.uint8), connectivity=8)
    ids = np.unique(lab[hand > 127])
    arm = np.isin(lab, ids[ids > 0])
    for (x, y, w, h) in faces:
        arm[max(0, y - h // 3):y + h + h // 2, max(0, x - w // 3):x + w + w // 3] = False
    return np.where(arm | (hand > 127), 255, 0).astype(np.uint8)


def noise_jitter(calib, left, right, a, n: int, warmup: int = 8) -> list:
    """Track one still pair over ``n`` pairs with fresh sensor noise each (Gaussian, sigma 3 grey levels) in tracking
    mode: [pairs with an anchor pose / pairs after warm-up, position RMS mm, palm-normal RMS deg]."""
    tracker = Tracker(calib, flat_settings(), rectified_input=True)
    if tracker.segmenter is not None:
        tracker.segmenter.pad_left = not a.no_pad_left
        if a.no_handmask:
            tracker.segmenter.handmask = None
    rng = np.random.default_rng(0)
    P, N = [], []
    for i in range(n):
        nl = np.clip(left + rng.normal(0, 3, left.shape), 0, 255).astype(np.uint8)
        nr = np.clip(right + rng.normal(0, 3, right.shape), 0, 255).astype(np.uint8)
        an = tracker.process(nl, nr, i / 30.0).anchor
        if i >= warmup and an is not None and an.camera_from_palm is not None:
            T = np.asarray(an.camera_from_palm, float)
            P.append(T[:3, 3])
            N.append(T[:3, 2])
    out = [f"{len(P)}/{max(0, n - warmup)}"]
    if len(P) < 3:
        return out + ["-", "-"]
    P, N = np.array(P), np.array(N)
    nm = N.mean(0) / np.linalg.norm(N.mean(0))
    pos = 1000 * np.sqrt(np.mean(np.sum((P - P.mean(0)) ** 2, axis=1)))
    ang = np.degrees(np.sqrt(np.mean(np.arccos(np.clip(N @ nm, -1, 1)) ** 2)))
    return out + [f"{pos:.2f}", f"{ang:.2f}"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--depth", type=float, default=0.45, help="hand layer depth, m (default 0.45)")
    ap.add_argument("--wall", type=float, default=3.0, help="room layer depth, m (default 3.0)")
    ap.add_argument("--sheet", help="write a contact sheet of the right views with the tracked hands")
    ap.add_argument("--pad-left", action="store_true", help="DepthSegmenter.pad_left = True (SGBM on the left band; "
                    "the default now)")
    ap.add_argument("--no-pad-left", action="store_true", help="DepthSegmenter.pad_left = False (the left band blind)")
    ap.add_argument("--no-handmask", action="store_true", help="depth-gated masks without handmask.py (before/after)")
    ap.add_argument("--jitter", type=int, default=0, metavar="N",
                    help="also track each open (4-5 finger) photo over N pairs with sensor noise (sigma 3 grey "
                         "levels) in tracking mode and report the anchor pose jitter (RMS, after 8 warm-up pairs)")
    ap.add_argument("--time", action="store_true", help="also time DepthSegmenter.masks() per pair with and without "
                    "handmask.py (best of 5 per photo; the median over the photos)")
    ap.add_argument("--arm-near", action="store_true", help="the forearm (skin attached to the hand) in the near "
                    "layer too, as in real life (default: only grabCut's hand inside the labelled box is near)")
    ap.add_argument("--face-depth", type=float, default=None, metavar="Z",
                    help="the faces in the photos (OpenCV's Haar cascades) as a layer at Z metres, e.g. 0.65: a "
                    "desk stereo camera facing the user, the face within the depth gate (default: faces stay in "
                    "the far room); 'faces read as hands' counts the tracker's hands on a face")
    ap.add_argument("--right-gain", type=float, default=1.0, metavar="G",
                    help="right camera's exposure gain: all its channels x G (e.g. 0.8)")
    ap.add_argument("--right-wb", metavar="R,B", help="right camera's white balance: red and blue channel gains "
                    "(e.g. 1.15,0.9)")
    ap.add_argument("--right-blur", type=float, default=0.0, metavar="S", help="right view Gaussian blur, sigma px")
    ap.add_argument("--right-dy", type=float, default=0.0, metavar="PX",
                    help="right view shifted down by PX pixels (residual rectification error; may be fractional)")
    ap.add_argument("--right-noise", type=float, default=0.0, metavar="SIGMA",
                    help="right view sensor noise, Gaussian sigma in grey levels")
    ap.add_argument("--right-real", action="store_true", help="a realistic second webcam: gain 0.8, wb 1.1,0.92, "
                    "blur 0.8, dy 1.0 (the individual options override these)")
    a = ap.parse_args(argv)
    wb = None
    if a.right_real:
        a.right_gain = a.right_gain if a.right_gain != 1.0 else 0.8
        a.right_blur = a.right_blur or 0.8
        a.right_dy = a.right_dy or 1.0
        a.right_wb = a.right_wb or "1.1,0.92"
    if a.right_wb:
        try:
            wb = tuple(float(x) for x in a.right_wb.split(","))
            assert len(wb) == 2 and min(wb) > 0
        except (ValueError, AssertionError):
            ap.error(f"--right-wb wants two positive numbers R,B (e.g. 1.15,0.9), got {a.right_wb!r}")
    if a.right_gain <= 0 or a.right_blur < 0 or a.right_noise < 0:
        ap.error("--right-gain must be > 0, --right-blur and --right-noise >= 0")
    pert = dict(gain=a.right_gain, wb=wb, blur=a.right_blur, dy=a.right_dy, noise=a.right_noise)
    cv2.setNumThreads(1)
    K = np.array([[F, 0, W / 2], [0, F, H / 2], [0, 0, 1]], np.float64)
    calib = StereoCalibration.rectified_identity(K, B, (W, H))
    jit_rows, times = [], {}
    rows, tiles, tot = [], [], {"n": 0, "found": 0, "count": 0, "posture": 0, "n3": 0, "pose": 0, "n_open": 0,
                                 "det_count": 0, "false": 0}
    dz, dn, ious = [], [], []
    dz_open, dn_open = [], []  # hands the tracker reads open: their depth and normal come from the dense palm plane
    for r in read_labels():
        full = cv2.imread(str(REAL / "images" / r["file"]))
        mask = cached_hand_mask(r["file"], full, r["box"])
        sx, sy = W / full.shape[1], H / full.shape[0]
        img = cv2.resize(full, (W, H), interpolation=cv2.INTER_AREA)
        mask = cv2.resize(mask, (W, H), interpolation=cv2.INTER_NEAREST)
        x0, y0, x1, y1 = r["box"]
        box = (x0 * sx, y0 * sy, x1 * sx, y1 * sy)
        if a.arm_near:
            mask = with_arm(img, mask)
        face, face_boxes = (None, []) if a.face_depth is None else face_layer(img, mask)
        left, right = make_pair(img, mask, a.depth, a.wall, face, a.face_depth)
        right = perturb_right(right, **pert, seed=len(rows))
        tracker = Tracker(calib, flat_settings(), rectified_input=True, independent=True)
        seg = tracker.segmenter
        if seg is not None:
            seg.pad_left = not a.no_pad_left
            if a.no_handmask:
                seg.handmask = None
        res = tracker.process(left, right, 0.0)
        iou = None
        if seg is not None:  # the depth-gated left mask against the hand layer (a fresh pass: the same masks)
            seg.hist = None
            ms = seg.masks(left, right, exclude=getattr(tracker, "_faces", ()))
            if ms is not None:
                ml = cv2.resize(ms[0], (W, H), interpolation=cv2.INTER_NEAREST) > 0
                g = mask > 127
                iou = float((ml & g).sum()) / max(1.0, float((ml | g).sum()))
                ious.append(iou)
        inside = [h for h in res.hands if box[0] <= h.palm_center_px[0] <= box[2] and box[1] <= h.palm_center_px[1] <= box[3]]
        h = inside[0] if inside else None
        det = [d for d in HandDetector().detect(img)
               if box[0] <= d.palm_center[0] <= box[2] and box[1] <= d.palm_center[1] <= box[3]]
        if a.time and seg is not None:
            import time

            from blender_handar.handmask import HandMasker

            kept = seg.handmask
            for key, hm in (("on", kept or HandMasker()), ("off", None)):
                seg.handmask = hm
                best = 1e9
                for _ in range(5):
                    seg.hist = None
                    t0 = time.perf_counter()
                    seg.masks(left, right)
                    best = min(best, time.perf_counter() - t0)
                times.setdefault(key, []).append(1000 * best)
            seg.handmask = kept
        if a.jitter and r["count"] >= 4:
            jit_rows.append([r["file"], *noise_jitter(calib, left, right, a, a.jitter)])
        want = POSTURE_OF_COUNT.get(r["count"])
        tot["n"] += 1
        tot["false"] += len(res.hands) - len(inside)
        on_face = [hh for hh in res.hands if hh not in inside and any(
            fx - 0.1 * fw <= hh.palm_center_px[0] <= fx + 1.1 * fw and fy - 0.2 * fh <= hh.palm_center_px[1] <= fy + 1.3 * fh
            for (fx, fy, fw, fh) in face_boxes)]
        tot["faces"] = tot.get("faces", 0) + bool(face_boxes)
        tot["on_face"] = tot.get("on_face", 0) + len(on_face)
        tot["det_count"] += bool(det) and det[0].extended_fingers == r["count"]
        z_err = ang = None
        if h is not None:
            tot["found"] += 1
            tot["count"] += h.extended_fingers == r["count"]
            z_err = 1000 * (h.palm_center_m[2] - a.depth)
            dz.append(abs(z_err))
            if h.posture == "open":
                dz_open.append(abs(z_err))
            if h.palm_normal is not None:
                ang = math.degrees(math.acos(max(-1.0, min(1.0, -float(h.palm_normal[2])))))
                dn.append(ang)
                if h.posture == "open":
                    dn_open.append(ang)
        if want:
            tot["n3"] += 1
            tot["posture"] += h is not None and h.posture == want
        if r["count"] == 5:
            tot["n_open"] += 1
            tot["pose"] += h is not None and h.camera_from_palm is not None
        rows.append([r["file"], r["count"], h.extended_fingers if h else "-", h.posture if h else "none",
                     f"{z_err:+.1f}" if z_err is not None else "-", f"{ang:.1f}" if ang is not None else "-",
                     det[0].extended_fingers if det else "-", len(res.hands) - len(inside),
                     f"{iou:.2f}" if iou is not None else "-"])
        if a.sheet:
            t = right.copy()
            for hh in res.hands:
                u, v = (int(round(c)) for c in hh.palm_center_px)
                u = int(round(u - F * B / max(hh.palm_center_m[2], 1e-3)))
                cv2.circle(t, (u, v), 6, (0, 255, 0), 2)
                cv2.putText(t, f"{hh.posture} {hh.extended_fingers} z={hh.palm_center_m[2]:.2f}", (u - 60, v - 12),
                            cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 255, 0), 2)
            tiles.append(cv2.resize(np.hstack([left, t]), (640, 240)))
    print("# Real photos as pseudo-stereo pairs (tools/bench_real_stereo.py)\n")
    print(f"hand layer at {a.depth:.2f} m (disparity {F * B / a.depth:.1f} px), room at {a.wall:.2f} m "
          f"({F * B / a.wall:.1f} px); f {F:.0f} px, baseline {1000 * B:.0f} mm, {W}x{H}, tracker in independent mode; "
          f"pad_left {'off' if a.no_pad_left else 'on'}, handmask {'off' if a.no_handmask else 'on'}; right view: "
          f"gain {a.right_gain:g}, wb R,B {f'{wb[0]:g},{wb[1]:g}' if wb else 'none'}, blur sigma {a.right_blur:g} px, "
          f"dy {a.right_dy:+g} px, noise sigma {a.right_noise:g}"
          + (f"; faces at {a.face_depth:.2f} m" if a.face_depth is not None else "") + "\n")
    print(table(["photo", "fingers", "tracker count", "tracker posture", "depth err mm", "normal err deg",
                 "single-image count", "other hands", "mask IoU"], rows))
    n = tot["n"]
    med = lambda v: f"{float(np.median(v)):.1f}" if v else "-"  # noqa: E731
    print()
    print(table(["measure", "value"], [
        ["hand found (stereo)", f"{tot['found']}/{n}"],
        ["finger count right (stereo)", f"{100 * tot['count'] / n:.1f} % ({tot['count']}/{n})"],
        ["finger count right (single image, same photos at 640x480)", f"{100 * tot['det_count'] / n:.1f} % ({tot['det_count']}/{n})"],
        ["grab/point/open right (stereo)", f"{100 * tot['posture'] / max(1, tot['n3']):.1f} % ({tot['posture']}/{tot['n3']})"],
        ["open hands with a pose", f"{tot['pose']}/{tot['n_open']}"],
        ["palm depth error, median |mm|", med(dz)],
        ["palm normal error, median deg", med(dn)],
        [f"palm depth / normal error, hands read open ({len(dz_open)}; dense palm plane)", f"{med(dz_open)} mm / {med(dn_open)} deg"],
        ["depth-gated mask IoU with the hand layer, mean / min",
         f"{np.mean(ious):.3f} / {np.min(ious):.3f} ({len(ious)} masks)" if ious else "-"],
        ["other hands reported (false)", tot["false"]]]
        + ([[f"faces read as hands (photos with a face layer at {a.face_depth:.2f} m: {tot.get('faces', 0)})",
             tot.get("on_face", 0)]] if a.face_depth is not None else [])))
    if times:
        on, off = np.median(times["on"]), np.median(times["off"])
        print(f"\nDepthSegmenter.masks() per pair, median over the photos (best of 5 each): {off:.2f} ms without "
              f"handmask.py, {on:.2f} ms with it (+{on - off:.2f} ms; median of the per-photo differences "
              f"{np.median(np.subtract(times['on'], times['off'])):+.2f} ms)")
    if jit_rows:
        print(f"\n## Anchor pose jitter, {a.jitter} noisy pairs of each open photo (tracking mode)\n")
        print(table(["photo", "pairs with a pose", "position RMS mm", "normal RMS deg"], jit_rows))
    if a.sheet and tiles:
        rows_img = [np.hstack(tiles[i:i + 2]) if i + 1 < len(tiles) else np.hstack([tiles[i], np.zeros_like(tiles[i])])
                    for i in range(0, len(tiles), 2)]
        cv2.imwrite(a.sheet, np.vstack(rows_img))
        print(f"\nsheet: {a.sheet}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
