"""Tracking accuracy against synthetic ground truth (``ground_truth.jsonl`` of a session written by
``handar synth``). Used by ``tools/bench_tracking.py`` and ``handar demo``.

Errors are measured on the ANCHOR hand: palm centre (mm), palm normal (deg), full rotation of ``camera_from_palm``
(deg), fingertips (mm: each reported tip to the nearest true tip). The pose rate counts frames with a pose among
those where the ground-truth anchor is open and fully visible (palm centre and all five tips visible in both views).
"""

from __future__ import annotations

import numpy as np

from .pose import angle_deg, rotation_angle_deg


def gt_anchor(row: dict) -> dict | None:
    return next((h for h in row.get("hands", []) if h.get("role") == "anchor"), None)


def fully_visible(h: dict | None) -> bool:
    if not h or not h.get("visible", True) or h.get("posture") != "open" or h.get("transition"):
        return False
    pv = h.get("palm_center_visible", {})
    fv = h.get("fingertips_visible", {})
    return bool(pv.get("left", True) and pv.get("right", True) and all(fv.get("left", [True])) and
                all(fv.get("right", [True])))


def fingertip_errors(pred, truth) -> list:
    if not pred or not truth:
        return []
    P, G = np.asarray(pred, float), np.asarray(truth, float)
    return list(np.linalg.norm(P[:, None] - G[None], axis=2).min(axis=1))


def stats(values) -> dict | None:
    if not len(values):
        return None
    a = np.asarray(values, float)
    return {"median": float(np.median(a)), "p95": float(np.percentile(a, 95)), "mean": float(a.mean()), "n": len(a)}


USABLE_CENTER_MM = 25.0  # a pose this close to the truth (centre) ...
USABLE_ROTATION_DEG = 15.0  # ... and rotation still puts content on the palm: counted by ``usable_pose_rate``


def evaluate(gt: list, results: list, use_filtered: bool = True) -> dict:
    """``results``: :class:`~blender_handar.tracker.FrameResult` objects, frame by frame with ``gt``.
    ``pose_rate`` counts the eligible frames (ground-truth anchor open and fully visible) with any pose;
    ``usable_pose_rate`` only those whose pose is within USABLE_CENTER_MM and USABLE_ROTATION_DEG of the truth (a
    pose on the wrong thing is not a pose)."""
    ec, en, er, ef = [], [], [], []
    eligible = with_pose = usable = false_pose = 0
    for g_row, res in zip(gt, results):
        g = gt_anchor(g_row)
        a = res.anchor
        pose = None
        if a is not None and a.state == "tracking":
            pose = a.camera_from_palm if use_filtered else a.raw_camera_from_palm
        if fully_visible(g):
            eligible += 1
            with_pose += pose is not None
        if g is None or not g.get("visible", True):
            false_pose += pose is not None
            continue
        if pose is None:
            continue
        T, Tg = np.asarray(pose, float), np.asarray(g["camera_from_palm"], float)
        ec.append(1000 * np.linalg.norm(T[:3, 3] - Tg[:3, 3]))
        en.append(angle_deg(T[:3, 2], Tg[:3, 2]))
        er.append(rotation_angle_deg(T, Tg))
        if fully_visible(g):
            usable += ec[-1] <= USABLE_CENTER_MM and er[-1] <= USABLE_ROTATION_DEG
        if a.fingertips_m:
            ef.extend(1000 * np.array(fingertip_errors(a.fingertips_m, g["fingertips_m"])))
    return {"frames": len(results), "eligible": eligible, "pose_rate": with_pose / eligible if eligible else None,
            "usable_pose_rate": usable / eligible if eligible else None,
            "measured": len(ec), "false_pose": false_pose,
            "center_mm": stats(ec), "normal_deg": stats(en), "rotation_deg": stats(er), "fingertip_mm": stats(ef)}


def format_summary(ev: dict) -> str:
    """A small table of :func:`evaluate`'s result."""
    def cell(s):
        return "-" if s is None else f"{s['median']:.1f} / {s['p95']:.1f}"

    rate = "-" if ev["pose_rate"] is None else f"{100 * ev['pose_rate']:.1f} % of {ev['eligible']}"
    return "\n".join([
        "anchor hand vs ground truth      median / p95",
        f"  palm centre (mm)               {cell(ev['center_mm'])}",
        f"  palm normal (deg)              {cell(ev['normal_deg'])}",
        f"  rotation (deg)                 {cell(ev['rotation_deg'])}",
        f"  fingertips (mm)                {cell(ev['fingertip_mm'])}",
        f"  pose when open & fully visible {rate}",
    ])
