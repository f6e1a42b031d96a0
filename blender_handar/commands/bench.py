"""``handar bench``: per-stage timing of the tracking pipeline and stereo pairs per second, single-threaded.

Without ``--session`` it runs on a procedural stereo sequence drawn with OpenCV (a flat textured hand seen by an
ideal 640x480 rig, 60 mm baseline, f = 600 px, moving and tilting), so it works on a clean clone. The same
generator (:func:`planar_hand_pair`) is used by the tests as exact-geometry ground truth.
"""

from __future__ import annotations

import json
import math
import sys
import time

HELP = "time the tracking pipeline per stage (rectify, segment, features, stereo, pose, filter), pairs/s"


def add_arguments(parser):
    parser.add_argument("--session", metavar="DIR", help="time on this session's frames (default: a procedural "
                        "640x480 sequence)")
    parser.add_argument("--frames", type=int, default=200, help="pairs to time (default 200; cycled if needed)")
    parser.add_argument("--warmup", type=int, default=10, help="untimed pairs first (default 10)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    parser.add_argument("--threads", type=int, default=1, help="cv2.setNumThreads (default 1: single-threaded)")
    parser.add_argument("--profile", type=int, default=0, metavar="N", help="also run the sequence once under "
                        "cProfile and print its N most expensive functions (own time, with their cumulative time) "
                        "to stderr: where the milliseconds go, beyond the stages")
    parser.add_argument("--right-features", choices=("outline", "depth", "full"), default=None,
                        help="TrackerSettings.right_features for the run (default: the tracker's own default)")
    parser.add_argument("--repeat", type=int, default=1, help="time the sequence this many times (fresh tracker "
                        "each) and report the fastest run: on a shared machine the other processes only ever slow a "
                        "run down (default 1)")


# --- a procedural stereo hand ------------------------------------------------------------------------------

SKIN_BGR = (140, 160, 205)


def ideal_rig(width=640, height=480, f=600.0, baseline=0.06):
    """A rectified ideal rig (identical K, no distortion, R = I, T = (-baseline, 0, 0))."""
    import numpy as np

    from ..calibration import StereoCalibration

    K = np.array([[f, 0, width / 2.0], [0, f, height / 2.0], [0, 0, 1.0]])
    return StereoCalibration.rectified_identity(K, baseline, (width, height))


def hand_template(px_per_m: float = 2000.0, seed: int = 0, skin=SKIN_BGR):
    """A flat open hand in palm-frame metres drawn into a texture. Returns (texture BGR, alpha uint8, A, points)
    where A (3x3) maps texture pixels to palm-frame (x, y) metres and points holds the palm-frame 2D ground truth:
    "palm_center" (0, 0), "palm_radius", "fingertips" (5, 2) thumb first (a right hand: thumb at +x),
    "middle_base"."""
    import cv2
    import numpy as np

    x_min, x_max, y_min, y_max = -0.10, 0.11, -0.16, 0.15
    W, H = int((x_max - x_min) * px_per_m), int((y_max - y_min) * px_per_m)

    def px(p):
        return (int(round((p[0] - x_min) * px_per_m)), int(round((y_max - p[1]) * px_per_m)))

    # palm frame: +Y towards the fingers; drawn with image rows going down = -Y
    alpha = np.zeros((H, W), np.uint8)
    palm = np.array([[-0.042, -0.045], [0.040, -0.045], [0.044, 0.040], [-0.044, 0.040]])
    cv2.fillConvexPoly(alpha, np.array([px(p) for p in palm], np.int32), 255, cv2.LINE_AA)
    cv2.ellipse(alpha, px((0.0, 0.0)), (int(0.044 * px_per_m), int(0.047 * px_per_m)), 0, 0, 360, 255, -1)
    fingers = [((0.040, -0.010), (0.085, 0.045), 0.011),  # thumb (base, tip, half width)
               ((0.030, 0.040), (0.038, 0.115), 0.0095),
               ((0.010, 0.042), (0.010, 0.125), 0.0095),
               ((-0.011, 0.040), (-0.016, 0.118), 0.009),
               ((-0.032, 0.034), (-0.045, 0.095), 0.008)]
    tips = []
    for base, tip, hw in fingers:
        b, t = np.array(base), np.array(tip)
        cv2.line(alpha, px(b), px(t), 255, int(2 * hw * px_per_m), cv2.LINE_AA)
        cv2.circle(alpha, px(t), int(hw * px_per_m), 255, -1, cv2.LINE_AA)
        dirn = (t - b) / np.linalg.norm(t - b)
        tips.append(t + dirn * hw)
    # wrist / forearm
    cv2.fillConvexPoly(alpha, np.array([px(p) for p in [(-0.035, -0.04), (0.035, -0.04), (0.03, -0.16),
                                                          (-0.03, -0.16)]], np.int32), 255, cv2.LINE_AA)
    rng = np.random.default_rng(seed)
    tex = np.empty((H, W, 3), np.float32)
    tex[:] = skin
    noise = rng.normal(0, 1, (H // 8 + 1, W // 8 + 1)).astype(np.float32)
    noise = cv2.resize(noise, (W, H), interpolation=cv2.INTER_CUBIC)
    fine = cv2.GaussianBlur(rng.normal(0, 1, (H, W)).astype(np.float32), (0, 0), 2.0)
    shade = 1.0 + 0.06 * noise + 0.05 * fine
    tex *= shade[..., None]
    tex = np.clip(tex, 0, 255).astype(np.uint8)
    A = np.array([[1 / px_per_m, 0, x_min], [0, -1 / px_per_m, y_max], [0, 0, 1]])
    cs, _ = cv2.findContours((alpha > 127).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    c = max(cs, key=cv2.contourArea).reshape(-1, 2).astype(np.float64)
    outline = (np.column_stack([c, np.ones(len(c))]) @ A.T)[:, :2]
    points = {"outline": outline, "palm_center": np.zeros(2), "palm_radius": 0.042, "fingertips": np.array(tips),
              "middle_base": np.array([0.010, 0.042])}
    return tex, alpha, A, points


def background(width, height, seed=0):
    import cv2
    import numpy as np

    rng = np.random.default_rng(seed + 100)
    g = rng.normal(0, 1, (height // 16 + 1, width // 16 + 1)).astype(np.float32)
    g = cv2.resize(g, (width, height), interpolation=cv2.INTER_CUBIC)
    ramp = np.linspace(0.0, 1.0, width, dtype=np.float32)[None, :]
    img = np.empty((height, width, 3), np.float32)
    for c, (base, slope) in enumerate(((95, 20), (100, 10), (90, -15))):  # a bluish-grey wall, lit from the left
        img[..., c] = base + slope * ramp + 14 * g
    return np.clip(img, 0, 255).astype(np.uint8)


def render_plane(K, camera_from_palm, tex, alpha, A, size, bg):
    """Draw the flat textured hand (z = 0 in the palm frame, facing +Z) into a pinhole view."""
    import cv2
    import numpy as np

    T = np.asarray(camera_from_palm, np.float64)
    H = np.asarray(K) @ np.column_stack([T[:3, 0], T[:3, 1], T[:3, 3]]) @ A
    w, h = size
    col = cv2.warpPerspective(tex, H, (w, h), flags=cv2.INTER_LINEAR)
    a = cv2.warpPerspective(alpha, H, (w, h), flags=cv2.INTER_LINEAR).astype(np.float32)[..., None] / 255.0
    return (col * a + bg * (1 - a)).astype(np.uint8)


def pose_matrix(position, rx_deg=0.0, ry_deg=0.0, rz_deg=0.0, palm_faces_camera=True):
    """camera_from_palm: palm facing the camera (its +Z towards the camera), fingers up, then tilted."""
    import cv2
    import numpy as np

    base = np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]])  # palm x -> right, y -> up (image -y), z -> camera
    if not palm_faces_camera:
        base = np.array([[-1.0, 0, 0], [0, -1, 0], [0, 0, 1]])
    Rt = cv2.Rodrigues(np.radians([rx_deg, ry_deg, rz_deg]))[0]
    T = np.eye(4)
    T[:3, :3] = Rt @ base
    T[:3, 3] = position
    return T


def planar_hand_pair(calib, camera_from_palm, seed=0, template=None, bg=None):
    """Render the left and right view of the flat hand at ``camera_from_palm`` (left camera) for an
    undistorted calibration. Returns (left, right, truth) with truth in the left camera frame."""
    import numpy as np

    tex, alpha, A, pts = template or hand_template(seed=seed)
    w, h = calib.image_size
    if bg is None:
        bg = background(w, h, seed)
    T_l = np.asarray(camera_from_palm, np.float64)
    right_from_left = np.eye(4)
    right_from_left[:3, :3] = calib.R
    right_from_left[:3, 3] = np.asarray(calib.T).reshape(3)
    T_r = right_from_left @ T_l
    bg_r = np.roll(bg, -8, axis=1)  # the far background shifts a little between the views
    left = render_plane(calib.K1, T_l, tex, alpha, A, (w, h), bg)
    right = render_plane(calib.K2, T_r, tex, alpha, A, (w, h), bg_r)

    def to_cam(p2):
        p2 = np.asarray(p2, np.float64).reshape(-1, 2)
        P = np.column_stack([p2, np.zeros(len(p2)), np.ones(len(p2))])
        return (T_l @ P.T).T[:, :3]

    truth = {"camera_from_palm": T_l, "palm_center_m": T_l[:3, 3].copy(), "palm_normal": T_l[:3, 2].copy(),
             "fingertips_m": to_cam(pts["fingertips"]), "middle_base_m": to_cam(pts["middle_base"])[0],
             "palm_radius_m": pts["palm_radius"], "camera_from_palm_right": T_r, "outline_palm": pts["outline"]}
    return left, right, truth


def procedural_sequence(n, calib=None, seed=0):
    """n (left, right, t, truth) of the flat hand moving on a smooth path at 0.35-0.6 m, tilting up to 30 deg."""
    calib = calib or ideal_rig()
    template = hand_template(seed=seed)
    bg = background(*calib.image_size, seed)
    for i in range(n):
        s = i / 30.0
        pos = [0.03 * math.sin(0.7 * s), 0.03 * math.cos(0.5 * s), 0.45 + 0.1 * math.sin(0.3 * s)]
        T = pose_matrix(pos, 20 * math.sin(0.6 * s), 25 * math.sin(0.4 * s), 10 * math.sin(0.5 * s))
        left, right, truth = planar_hand_pair(calib, T, template=template, bg=bg)
        yield left, right, s, truth


def run(args) -> int:
    import cv2
    import numpy as np

    from ..errors import HandARError
    from ..tracker import Tracker, TrackerSettings

    cv2.setNumThreads(max(1, int(args.threads)))
    if args.frames < 1:
        raise HandARError("--frames must be at least 1")
    if args.repeat < 1:
        raise HandARError("--repeat must be at least 1")
    pairs = []
    if args.session:
        from ..session import Session

        ses = Session(args.session)
        calib = ses.calibration()
        times = ses.times()
        n = min(ses.frame_count, args.frames + args.warmup)
        if n == 0:
            raise HandARError(f"{args.session}: the session has no frames")
        for i in range(n):
            left, right = ses.read_pair(i)
            pairs.append((left, right, times[i]))
        source = f"session {args.session}"
    else:
        calib = ideal_rig()
        n = min(60, args.frames + args.warmup)
        for left, right, t, _ in procedural_sequence(n, calib):
            pairs.append((left, right, t))
        source = "procedural 640x480 sequence (flat textured hand, 60 mm baseline)"
    w, h = calib.image_size
    print(f"handar bench: {source}, {w}x{h}, {args.frames} pairs after {args.warmup} warm-up, "
          f"cv2 threads {cv2.getNumThreads()}" + (f", best of {args.repeat} runs" if args.repeat > 1 else ""),
          file=sys.stderr)
    import os

    load0 = os.getloadavg()

    def settings():
        st = TrackerSettings()
        if args.right_features:
            st.right_features = args.right_features
        return st

    runs = [_time_run(Tracker(calib, settings()), pairs, args.frames, args.warmup)
            for _ in range(args.repeat)]
    best = min(runs, key=lambda r: float(np.mean(r["totals"])))        # the least disturbed run (wall)
    cpu_best = min(float(np.mean(r["cpus"])) for r in runs)
    stages = list(best["stages"])
    acc, totals, cpus = best["stages"], best["totals"], best["cpus"]
    med = {s: float(np.median(acc[s])) for s in stages}
    mean = {s: float(np.mean(acc[s])) for s in stages}
    total_mean = float(np.mean(totals))
    # each stage's share of the pair's wall time applied to its CPU time: the stages' CPU milliseconds, which
    # other processes on the machine do not inflate (an estimate: the stages are timed by wall clock)
    cpu_mean = float(np.mean(cpus))
    share = {s: mean[s] / max(total_mean, 1e-9) for s in stages}
    stage_cpu = {s: share[s] * cpu_mean for s in stages}
    out = {"source": source, "image_size": [w, h], "frames": args.frames, "threads": cv2.getNumThreads(),
           "right_features": settings().right_features,
           "stage_ms_median": med, "stage_ms_mean": mean, "total_ms_mean": total_mean,
           "total_ms_median": float(np.median(totals)), "pairs_per_second": 1000.0 / total_mean,
           "pose_rate": best["found"] / args.frames, "cpu_ms_mean": cpu_mean,
           "cpu_ms_median": float(np.median(cpus)), "pairs_per_cpu_second": 1000.0 / cpu_mean,
           "pairs_per_second_median": 1000.0 / float(np.median(totals)),
           "stage_cpu_ms_estimate": stage_cpu, "repeats": args.repeat,
           "pairs_per_second_runs": [1000.0 / float(np.mean(r["totals"])) for r in runs],
           "pairs_per_cpu_second_best": 1000.0 / cpu_best,
           "load_average": [round(v, 2) for v in load0], "depth_split": _depth_split(best)}
    if args.profile > 0:
        out["profile"] = _profile(Tracker(calib, settings()), pairs, args.frames, args.warmup, args.profile)
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{'stage':<10} {'median ms':>10} {'mean ms':>10} {'share':>7} {'cpu ms':>8}")
        for s in stages:
            print(f"{s:<10} {med[s]:>10.3f} {mean[s]:>10.3f} {100 * share[s]:>6.1f}% {stage_cpu[s]:>8.3f}")
        print(f"{'total':<10} {out['total_ms_median']:>10.3f} {total_mean:>10.3f} {'':>7} {cpu_mean:>8.3f}")
        print(f"{'cpu':<10} {out['cpu_ms_median']:>10.3f} {out['cpu_ms_mean']:>10.3f}   (this thread's CPU time; "
              f"'cpu ms' per stage = its share of the wall time x the CPU time)")
        ds = out["depth_split"]
        if ds["depth"]["pairs"] and ds["reused"]["pairs"]:
            print(f"segment on the {ds['depth']['pairs']} pairs with a fresh disparity map (SGBM): "
                  f"{ds['depth']['segment_ms_mean']:.3f} ms mean (pair {ds['depth']['total_ms_mean']:.3f}); on the "
                  f"{ds['reused']['pairs']} that reused one: {ds['reused']['segment_ms_mean']:.3f} "
                  f"(pair {ds['reused']['total_ms_mean']:.3f})")
        runs_txt = ""
        if args.repeat > 1:
            runs_txt = " (runs: " + ", ".join(f"{v:.0f}" for v in out["pairs_per_second_runs"]) + " wall)"
        print(f"stereo pairs per second: {out['pairs_per_second']:.0f} wall (mean), "
              f"{out['pairs_per_second_median']:.0f} wall (median), {out['pairs_per_cpu_second']:.0f} per CPU "
              f"second{runs_txt}   (pose found in {100 * out['pose_rate']:.0f} % of pairs; load average "
              f"{load0[0]:.2f}: other processes share these cores)")
    return 0


def _profile(tracker, pairs, frames: int, warmup: int, top: int) -> list:
    """One pass under cProfile: the ``top`` functions by own time, printed to stderr and returned as
    [{"function", "calls", "own_ms_per_pair", "cum_ms_per_pair"}] (profiling inflates the times; compare shares)."""
    import cProfile
    import pstats

    for k in range(warmup):
        left, right, _ = pairs[k % len(pairs)]
        tracker.process(left, right, k / 30.0)
    prof = cProfile.Profile()
    prof.enable()
    for k in range(warmup, warmup + frames):
        left, right, _ = pairs[k % len(pairs)]
        tracker.process(left, right, k / 30.0)
    prof.disable()
    st = pstats.Stats(prof)
    rows = []
    for (fn, line, name), (_, ncalls, own, cum, _) in st.stats.items():
        where = name if fn == "~" else f"{fn.split('blender_handar/')[-1].split('site-packages/')[-1]}:{line}({name})"
        rows.append({"function": where, "calls": int(ncalls), "own_ms_per_pair": 1000.0 * own / frames,
                     "cum_ms_per_pair": 1000.0 * cum / frames})
    rows.sort(key=lambda r: -r["own_ms_per_pair"])
    rows = rows[:top]
    print(f"cProfile, {frames} pairs: top {top} by own time (ms per pair, profiled)", file=sys.stderr)
    print(f"{'own':>8} {'cum':>8} {'calls':>8}  function", file=sys.stderr)
    for r in rows:
        print(f"{r['own_ms_per_pair']:>8.3f} {r['cum_ms_per_pair']:>8.3f} {r['calls']:>8d}  {r['function']}",
              file=sys.stderr)
    return rows


def _time_run(tracker, pairs, frames: int, warmup: int) -> dict:
    """One timed pass: per-pair wall ms per stage (the tracker's timings), wall and thread-CPU ms per pair, pairs
    with a pose."""
    stages = ["rectify", "segment", "features", "stereo", "pose", "filter"]
    acc = {k: [] for k in stages}
    totals, cpus, found = [], [], 0
    depth = []  # per pair: the segmenter recomputed the disparity map (SGBM) for it (else it reused an earlier one)
    dt_period = 1.0 / 30.0
    for k in range(warmup + frames):
        left, right, _ = pairs[k % len(pairs)]
        t0 = time.perf_counter()
        c0 = time.thread_time()
        res = tracker.process(left, right, k * dt_period)
        el = time.perf_counter() - t0
        cpu = time.thread_time() - c0
        if k >= warmup:
            totals.append(el * 1000.0)
            cpus.append(cpu * 1000.0)
            for s in stages:
                acc[s].append(res.timings.get(s, 0.0))
            found += any(hh.camera_from_palm is not None for hh in res.hands)
            seg = getattr(tracker, "segmenter", None)
            depth.append(seg is not None and not seg.last_cached)
    return {"stages": acc, "totals": totals, "cpus": cpus, "found": found, "depth": depth}


def _depth_split(run) -> dict:
    """Mean segment and total wall ms of the pairs with a fresh disparity map (SGBM, colour model: every
    ``depth_interval``-th pair while tracking) and of those that reused one: where the segment stage's mean
    exceeds its median."""
    import numpy as np

    d = np.asarray(run["depth"], bool)
    seg, tot = np.asarray(run["stages"]["segment"]), np.asarray(run["totals"])
    out = {}
    for name, sel in (("depth", d), ("reused", ~d)):
        out[name] = {"pairs": int(sel.sum()), "segment_ms_mean": float(seg[sel].mean()) if sel.any() else None,
                     "total_ms_mean": float(tot[sel].mean()) if sel.any() else None}
    return out


def truth_hands(calib, truth, posture="open", right_offset_px=0.0):
    """Perception-like hands (left, right) from the procedural ground truth: exact projections of the palm centre
    and fingertips (thumb first). ``right_offset_px`` moves the right palm centre along its row, as a distance
    transform does when the silhouette differs between the views. For tests and for timing stereo alone."""
    import types

    import cv2
    import numpy as np

    T = truth["camera_from_palm"]
    Tr = truth["camera_from_palm_right"]
    out = []
    for side, M, K, D in (("left", T, calib.K1, calib.D1), ("right", Tr, calib.K2, calib.D2)):
        def proj(P):
            P = np.asarray(P, np.float64).reshape(-1, 3)
            return cv2.projectPoints(P, np.zeros(3), np.zeros(3), K, D)[0].reshape(-1, 2)

        # points in this camera: palm-frame -> camera via M
        Tinv_l = np.linalg.inv(T)
        pc_palm = np.zeros(3)
        tips_palm = (Tinv_l[:3, :3] @ np.asarray(truth["fingertips_m"]).T).T + Tinv_l[:3, 3]
        to_cam = lambda P: (M[:3, :3] @ np.asarray(P).T).T + M[:3, 3]  # noqa: E731
        pc = proj(to_cam(pc_palm[None]))[0]
        if side == "right":
            pc = pc + np.array([right_offset_px, 0.0])
        tips = proj(to_cam(tips_palm))
        outline_palm = np.column_stack([truth["outline_palm"], np.zeros(len(truth["outline_palm"]))])
        contour = proj(to_cam(outline_palm))
        z = to_cam(pc_palm[None])[0, 2]
        r = truth["palm_radius_m"] * float(K[0, 0]) / z
        d2 = proj(to_cam(np.array([[0.0, 0.05, 0.0]])))[0] - proj(to_cam(pc_palm[None]))[0]
        out.append(types.SimpleNamespace(
            palm_center=(float(pc[0]), float(pc[1])), palm_radius=float(r), fingertips=[tuple(p) for p in tips],
            thumb_index=0, valleys=[], posture=posture, extended_fingers=5 if posture == "open" else 1,
            confidence=0.9, handedness="right", direction=tuple(d2 / np.linalg.norm(d2)),
            bbox=(0, 0, 1, 1), area=1.0, contour=contour.astype(np.int32)))
    return out[0], out[1]
