"""`handar demo` end to end (the README's main job) and its building blocks: evaluation, overlays, AR composite."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from blender_handar.evaluation import evaluate, format_summary
from blender_handar.overlay import draw_tracking
from blender_handar.tracker import FrameResult, HandResult

K = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])


def _pose(x=0.0, y=0.0, z=0.5):
    T = np.eye(4)
    T[:3, 3] = [x, y, z]
    return T


def _hand(T, state="tracking"):
    return HandResult(id=1, role="anchor", posture="open", extended_fingers=5, confidence=1.0,
                      palm_center_px=[320, 240], palm_center_m=list(T[:3, 3]), fingertips_m=[list(T[:3, 3] +
                      [0, -0.08, 0])], palm_normal=list(T[:3, 2]), camera_from_palm=T.tolist(), state=state,
                      raw_camera_from_palm=T.tolist())


def test_evaluate_measures_errors_and_pose_rate():
    gt_T = _pose()
    gt = [{"frame": i, "hands": [{"role": "anchor", "posture": "open", "visible": True,
                                  "camera_from_palm": gt_T.tolist(), "fingertips_m": [list(gt_T[:3, 3] +
                                  [0, -0.08, 0])]}]} for i in range(4)]
    results = [FrameResult(0, 0.0, [_hand(_pose(0.003))]), FrameResult(1, 0.1, [_hand(_pose(0.0, 0.004))]),
               FrameResult(2, 0.2, [_hand(_pose(), state="held")]), FrameResult(3, 0.3, [])]
    ev = evaluate(gt, results)
    assert ev["eligible"] == 4 and ev["pose_rate"] == pytest.approx(0.5) and ev["usable_pose_rate"] == pytest.approx(0.5)
    results[1] = FrameResult(1, 0.1, [_hand(_pose(0.0, 0.04))])   # 40 mm off: a pose, but not a usable one
    ev2 = evaluate(gt, results)
    assert ev2["pose_rate"] == pytest.approx(0.5) and ev2["usable_pose_rate"] == pytest.approx(0.25)
    assert ev["center_mm"]["median"] == pytest.approx(3.5) and ev["normal_deg"]["median"] == pytest.approx(0)
    assert "palm centre (mm)               3.5 / 4.0" in format_summary(ev)


def test_overlay_draws_the_palm_axes_where_the_pose_projects():
    img = np.zeros((480, 640, 3), np.uint8)
    row = FrameResult(0, 0.0, [_hand(_pose(0.05, 0.0, 0.5))]).to_json()
    out = draw_tracking(img, row, K)
    assert out.shape == img.shape and not np.any(img)  # the input is not modified
    # palm origin projects to u = 320 + 600 * 0.05 / 0.5 = 380; the X axis (red) runs right from there
    assert out[240, 385:420, 2].max() == 255
    # +Y of an identity pose is the camera's y, which points down the image: the green axis runs below the origin
    assert out[245:280, 380, 1].max() >= 200 and out[200:235, 380, 1].max() < 100


@pytest.mark.blender
def test_demo_end_to_end(tmp_path, handar):
    out = tmp_path / "demo"
    r = handar("demo", "--out", out, "--ar-frames", "2", timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "baseline" in r.stdout and "anchor hand vs ground truth" in r.stdout
    assert (out / "stereo.yml").is_file()
    rows = [json.loads(line) for line in (out / "tracking.jsonl").read_text().splitlines()]
    assert len(rows) == 120
    posed = [r for r in rows if r["hands"] and r["hands"][0]["camera_from_palm"] is not None]
    assert len(posed) > 60
    cap = cv2.VideoCapture(str(out / "tracking_overlay.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 120
    cap.release()
    ar = sorted((out / "ar").glob("*.png"))
    assert len(ar) == 2 and (out / "ar_sheet.png").is_file()
    # the AR content (a blue cube on the palm) changed the frame around the tracked palm centre
    i = int(ar[0].stem)
    composite = cv2.imread(str(ar[0]))
    original = cv2.imread(str(Path(__file__).resolve().parents[1] / "sample_scenes" / "demo" / "left" / f"{i:06d}.jpg"))
    u, v = (int(round(c)) for c in next(r for r in rows if r["frame"] == i)["hands"][0]["palm_center_px"])
    patch = (slice(max(v - 15, 0), v + 15), slice(max(u - 15, 0), u + 15))
    diff = np.abs(composite[patch].astype(int) - original[patch].astype(int)).mean()
    assert diff > 20
    blue = composite[patch][..., 0].astype(int) - composite[patch][..., 2].astype(int)
    assert (blue > 40).mean() > 0.2
