#!/usr/bin/env python
"""Tracking accuracy against synthetic ground truth (issue 5 targets), printed as tables.

    .venv/bin/python tools/bench_tracking.py SESSION [SESSION ...] [--json] [--markdown]
    .venv/bin/python tools/bench_tracking.py /tmp/handar/data/*        # every session there

For every session (folders written by ``handar synth``, with ground_truth.jsonl) the tracker runs twice:
``independent`` (every pair on its own: raw per-frame accuracy) and ``tracking`` (identities, hysteresis, One Euro
smoothing). Errors are measured on the ANCHOR hand against the ground-truth anchor:

- palm centre (mm), palm normal (deg), full rotation of camera_from_palm (deg), fingertips (mm; each predicted tip
  to the nearest ground-truth tip of the same hand, median over tips)
- pose rate: frames with a pose among the frames where the ground-truth anchor is open and fully visible (palm
  centre and all five fingertips visible in both views)
- jitter (static sessions): RMS deviation of the reported position (mm) and rotation (deg) from their mean
- lag (moving sessions): the delay (ms) that best aligns the smoothed trajectory with the ground truth
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from blender_handar.evaluation import evaluate, fully_visible, gt_anchor  # noqa: E402  (shared with handar demo)
from blender_handar.pose import angle_deg, matrix_from_quat, quat_from_matrix, rotation_angle_deg  # noqa: E402


class GTMaskDetector:
    """Perception's features and postures on the session's ground-truth hand masks (labels 1 and 2): measures
    stereo + pose + tracking without segmentation errors."""

    def __init__(self, ses, side):
        from blender_handar.perception import HandDetector

        self.ses, self.side = ses, side
        self.det = HandDetector(use_faces=False)
        self.frame = 0
        layout = ses.header.get("masks", {})
        self.pattern = layout.get(side)

    def detect(self, image):
        import cv2

        if not self.pattern:
            return []
        m = cv2.imread(str(self.ses.folder / self.pattern.format(self.frame)), cv2.IMREAD_UNCHANGED)
        if m is None:
            return []
        hands = []
        for label in (1, 2):
            sel = (m == label)
            if sel.sum() > 50:
                hands += self.det.hands_from_mask(sel.astype(np.uint8) * 255)
        return sorted(hands, key=lambda h: -h.area)

    def reset(self):
        pass


def run_session(folder, independent: bool, settings=None, limit=None, gt_masks=False):
    import cv2

    from blender_handar.session import Session
    from blender_handar.tracker import Tracker, TrackerSettings

    cv2.setNumThreads(1)
    ses = Session(folder)
    gt = ses.ground_truth() or []
    cal = ses.calibration()
    dets = (GTMaskDetector(ses, "left"), GTMaskDetector(ses, "right")) if gt_masks else None
    tr = Tracker(cal, settings or TrackerSettings(), independent=independent, detector=dets)
    times = ses.times()
    n = ses.frame_count if limit is None else min(limit, ses.frame_count)
    rows = []
    t_proc = 0.0
    for i in range(n):
        left, right = ses.read_pair(i)
        if dets:
            dets[0].frame = dets[1].frame = i
        t0 = time.perf_counter()
        res = tr.process(left, right, times[i], frame=i)
        t_proc += time.perf_counter() - t0
        rows.append(res)
    return ses, gt[:n], rows, t_proc / max(n, 1)


def jitter(rows, use_filtered=True):
    P, Q = [], []
    for res in rows:
        a = res.anchor
        if a is None or a.state != "tracking":
            continue
        pose = a.camera_from_palm if use_filtered else a.raw_camera_from_palm
        if pose is None:
            continue
        T = np.asarray(pose, float)
        P.append(T[:3, 3])
        q = quat_from_matrix(T[:3, :3])
        if Q and np.dot(q, Q[0]) < 0:
            q = -q
        Q.append(q)
    if len(P) < 5:
        return None
    P = np.array(P[len(P) // 5:])  # skip the filter's start-up
    Q = np.array(Q[len(Q) // 5:])
    pos_rms = 1000 * np.sqrt(np.mean(np.sum((P - P.mean(0)) ** 2, axis=1)))
    qm = Q.mean(0)
    Rm = matrix_from_quat(qm / np.linalg.norm(qm))
    rot = [rotation_angle_deg(Rm, matrix_from_quat(q)) for q in Q]
    return {"position_mm_rms": float(pos_rms), "rotation_deg_rms": float(np.sqrt(np.mean(np.square(rot)))),
            "frames": len(P)}


def lag_ms(gt, rows, fps):
    """The lag the smoothing adds (ms): tau in filtered(t) ~ raw(t - tau), by least squares on the ground-truth
    velocity (raw - filtered ~ tau * v); also the mean anchor speed."""
    num = den = 0.0
    speed = []
    prev = None
    for i, (g_row, res) in enumerate(zip(gt, rows)):
        g = gt_anchor(g_row)
        a = res.anchor
        if g is None:
            prev = None
            continue
        p = np.asarray(g["camera_from_palm"], float)[:3, 3]
        v = None if prev is None or prev[0] != i - 1 else (p - prev[1]) * fps
        prev = (i, p)
        if v is None:
            continue
        speed.append(np.linalg.norm(v))
        if a is None or a.state != "tracking" or a.camera_from_palm is None or a.raw_camera_from_palm is None:
            continue
        d = np.asarray(a.raw_camera_from_palm, float)[:3, 3] - np.asarray(a.camera_from_palm, float)[:3, 3]
        num += float(d @ v)
        den += float(v @ v)
    if den <= 0:
        return None
    return {"filtered": 1000.0 * num / den, "raw": 0.0, "mean_speed_m_s": float(np.mean(speed)) if speed else None}


def per_frame(gt, rows):
    """One line per frame (tracking mode): the ground-truth anchor (open and fully visible?), the tracker's hands
    (role id: posture/extended fingers/state), and the anchor's errors with the centre error in the TRUE palm frame
    (x across the palm, y along it towards the fingers, z out of the palm); MISS marks an eligible frame without
    a pose."""
    out = []
    for i, (g_row, res) in enumerate(zip(gt, rows)):
        g = gt_anchor(g_row)
        a = res.anchor
        fv = fully_visible(g)
        hands = ",".join(f"{h.role[0]}{h.id}:{h.posture}/{h.extended_fingers}/{h.state}" for h in res.hands) or "-"
        line = f"{i:4d} eligible={int(fv)} hands={hands}"
        pose = a.camera_from_palm if a is not None and a.state == "tracking" else None
        if pose is not None and g is not None:
            T, Tg = np.asarray(pose, float), np.asarray(g["camera_from_palm"], float)
            d = Tg[:3, :3].T @ (T[:3, 3] - Tg[:3, 3]) * 1000
            line += (f"  centre {np.linalg.norm(d):5.1f} mm (x {d[0]:+5.1f} y {d[1]:+5.1f} z {d[2]:+5.1f})"
                     f"  normal {angle_deg(T[:3, 2], Tg[:3, 2]):4.1f}  rotation {rotation_angle_deg(T, Tg):5.1f} deg")
        if fv and pose is None:
            line += "  MISS"
        out.append(line)
    return out


def fmt(s, key="median"):
    return "-" if s is None else f"{s[key]:.1f}"


TARGETS = (  # (label, key, statistic, target, higher is better): issue 5
    ("pose rate %", "pose_rate", None, 0.98, True),
    ("usable pose rate % (<= 25 mm, 15 deg)", "usable_pose_rate", None, 0.98, True),
    ("centre median mm", "center_mm", "median", 5.0, False),
    ("centre p95 mm", "center_mm", "p95", 15.0, False),
    ("normal median deg", "normal_deg", "median", 3.0, False),
    ("normal p95 deg", "normal_deg", "p95", 8.0, False),
    ("rotation median deg", "rotation_deg", "median", 4.0, False),
    ("fingertips median mm", "fingertip_mm", "median", 8.0, False),
)


def summary(report) -> str:
    """Across the sessions, per mode: the mean and median of each session's figure and how many sessions meet the
    issue's target (one session's figure moves with noise - e.g. a sub-pixel shift of the stereo search window -
    so an A/B decision is better taken on these over many sessions), and the static sessions' filtered jitter."""
    lines = ["", "### Summary over the sessions (per-session figures: mean / median, sessions meeting the target)", "",
             "| figure | target | independent | tracking |", "|---|---|---|---|"]
    for label, key, stat, target, higher in TARGETS:
        cells = []
        for mode in ("independent", "tracking"):
            vals = []
            for e in report:
                v = e[mode].get(key)
                v = v if stat is None else (None if v is None else v[stat])
                if v is not None:
                    vals.append(100 * v if stat is None else v)
            t = 100 * target if stat is None else target
            if not vals:
                cells.append("-")
                continue
            ok = sum((v >= t) if higher else (v <= t) for v in vals)
            cells.append(f"{np.mean(vals):.2f} / {np.median(vals):.2f}, {ok} of {len(vals)}")
        lines.append(f"| {label} | {'>=' if higher else '<='} {100 * target if stat is None else target:g} | "
                     f"{cells[0]} | {cells[1]} |")
    jit = [e["jitter_filtered"] for e in report if e.get("preset") == "static" and e.get("jitter_filtered")]
    if jit:
        mm = [j["position_mm_rms"] for j in jit]
        dg = [j["rotation_deg_rms"] for j in jit]
        lines.append(f"| static jitter filtered mm / deg | <= 0.5 / 0.3 | - | {np.mean(mm):.2f} / {np.mean(dg):.2f} "
                     f"mean, {sum(a <= 0.5 and b <= 0.3 for a, b in zip(mm, dg))} of {len(jit)} |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sessions", nargs="+")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--limit", type=int, help="at most this many frames per session")
    ap.add_argument("--gt-masks", action="store_true", help="segment with the ground-truth masks (isolates "
                    "stereo, pose and tracking from segmentation errors)")
    ap.add_argument("--per-frame", action="store_true", help="also print one line per frame of tracking mode "
                    "(anchor state, centre error across/along/out of the palm, MISS frames)")
    args = ap.parse_args(argv)
    report = []
    for folder in args.sessions:
        if not (Path(folder) / "ground_truth.jsonl").is_file():
            print(f"skip {folder}: no ground_truth.jsonl", file=sys.stderr)
            continue
        entry = {"session": str(folder)}
        for mode in ("independent", "tracking"):
            ses, gt, rows, ms = run_session(folder, mode == "independent", limit=args.limit,
                                             gt_masks=args.gt_masks)
            ev = evaluate(gt, rows, use_filtered=(mode == "tracking"))
            ev["ms_per_pair"] = 1000 * ms
            ev["stage_ms_median"] = {k: float(np.median([r.timings.get(k, 0.0) for r in rows]))
                                     for k in ("segment", "features", "stereo", "pose", "filter")}
            preset = ses.header.get("synthetic", {}).get("preset")
            entry["preset"] = preset
            if mode == "tracking":
                if args.per_frame:
                    entry["per_frame"] = per_frame(gt, rows)
                entry["jitter_filtered"] = jitter(rows, True)
                entry["jitter_raw"] = jitter(rows, False)
                if preset != "static":
                    entry["lag"] = lag_ms(gt, rows, ses.fps)
            entry[mode] = ev
            print(f"{folder} [{mode}] done: {len(rows)} frames, {1000 * ms:.1f} ms/pair", file=sys.stderr)
        report.append(entry)
    if args.json:
        print(json.dumps(report, indent=1))
        return 0
    print("\n### Accuracy (anchor hand; independent = every pair on its own, tracking = smoothed)\n")
    print("| session | preset | mode | pose rate | usable (<= 25 mm, 15 deg) | centre mm med / p95 | normal deg med / p95 | rotation deg med / p95"
          " | fingertips mm med / p95 | frames |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for e in report:
        for mode in ("independent", "tracking"):
            ev = e[mode]
            pr = "-" if ev["pose_rate"] is None else f"{100 * ev['pose_rate']:.1f} % of {ev['eligible']}"
            ur = "-" if ev.get("usable_pose_rate") is None else f"{100 * ev['usable_pose_rate']:.1f} %"
            print(f"| {Path(e['session']).name} | {e['preset']} | {mode} | {pr} | {ur} | {fmt(ev['center_mm'])} / "
                  f"{fmt(ev['center_mm'], 'p95')} | {fmt(ev['normal_deg'])} / {fmt(ev['normal_deg'], 'p95')} | "
                  f"{fmt(ev['rotation_deg'])} / {fmt(ev['rotation_deg'], 'p95')} | {fmt(ev['fingertip_mm'])} / "
                  f"{fmt(ev['fingertip_mm'], 'p95')} | {ev['frames']} |")
    print("\n### Time per stereo pair (ms, median; single thread; segment+features = perception, or mask reading"
          " with --gt-masks)\n")
    print("| session | mode | segment+features | stereo | pose | filter | total mean |")
    print("|---|---|---|---|---|---|---|")
    for e in report:
        for mode in ("independent", "tracking"):
            t = e[mode]["stage_ms_median"]
            print(f"| {Path(e['session']).name} | {mode} | {t['segment'] + t['features']:.2f} | {t['stereo']:.2f} | "
                  f"{t['pose']:.2f} | {t['filter']:.2f} | {e[mode]['ms_per_pair']:.1f} |")
    print("\n### Jitter (static) and lag (moving)\n")
    print("| session | preset | raw jitter mm / deg RMS | filtered jitter mm / deg RMS | lag added by the filter ms "
          "| GT speed m/s |")
    print("|---|---|---|---|---|---|")
    for e in report:
        jr, jf, lag = e.get("jitter_raw"), e.get("jitter_filtered"), e.get("lag")
        js = lambda j: "-" if j is None else f"{j['position_mm_rms']:.2f} / {j['rotation_deg_rms']:.2f}"  # noqa
        ls = "-" if not lag else f"{lag['filtered']:.0f}"
        sp = "-" if not lag or lag.get("mean_speed_m_s") is None else f"{lag['mean_speed_m_s']:.2f}"
        print(f"| {Path(e['session']).name} | {e['preset']} | {js(jr)} | {js(jf)} | {ls} | {sp} |")
    print(summary(report))
    for e in report:
        if e.get("per_frame"):
            print(f"\n### Per frame, tracking: {e['session']}\n")
            print("\n".join(e["per_frame"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
