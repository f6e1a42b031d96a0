"""`handar track` and `handar bench` command-line contract (subprocess), with small procedural inputs."""

import json

import cv2
import numpy as np
import pytest

from blender_handar.commands.bench import hand_template, ideal_rig, planar_hand_pair, pose_matrix

KEYS = {"id", "role", "posture", "extended_fingers", "confidence", "palm_center_px", "palm_center_m",
        "fingertips_m", "palm_normal", "camera_from_palm", "state"}


@pytest.fixture(scope="module")
def pairs(tmp_path_factory):
    """Three stereo pairs as image files plus the rig's calibration (rectified ideal rig)."""
    d = tmp_path_factory.mktemp("pairs")
    cal = ideal_rig()
    cal.save(d / "rig.yml")
    tpl = hand_template()
    for i in range(3):
        left, right, _ = planar_hand_pair(cal, pose_matrix([0.0, 0.01 * i, 0.45], 10, 15, 0), template=tpl)
        cv2.imwrite(str(d / f"left{i}.png"), left)
        cv2.imwrite(str(d / f"right{i}.png"), right)
    return d


def read_lines(path):
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def test_track_writes_one_contract_line_per_pair(handar, pairs, tmp_path):
    out = tmp_path / "tracking.jsonl"
    r = handar("track", "--calib", pairs / "rig.yml", "--left", str(pairs / "left*.png"), "--right",
               str(pairs / "right*.png"), "--out", out)
    assert r.returncode == 0, r.stderr
    lines = read_lines(out)
    assert [ln["frame"] for ln in lines] == [0, 1, 2]
    assert all(set(ln) >= {"frame", "time", "hands"} for ln in lines)
    for ln in lines:
        for h in ln["hands"]:
            assert KEYS <= set(h)
            assert h["role"] in ("anchor", "pointer") and h["state"] in ("tracking", "held", "lost")
            assert h["camera_from_palm"] is None or np.array(h["camera_from_palm"]).shape == (4, 4)
    assert "pairs" in r.stderr     # progress / summary on stderr


def test_track_rectified_independent_flags(handar, pairs, tmp_path):
    out = tmp_path / "t.jsonl"
    r = handar("track", "--calib", pairs / "rig.yml", "--left", str(pairs / "left*.png"), "--right",
               str(pairs / "right*.png"), "--out", out, "--rectified", "--independent", "--no-rest", "--quiet")
    assert r.returncode == 0, r.stderr
    assert len(read_lines(out)) == 3 and r.stderr == ""


def test_track_session_writes_into_the_session(handar, pairs, tmp_path):
    from blender_handar.session import Session, SessionWriter

    cal = ideal_rig()
    folder = tmp_path / "ses"
    with SessionWriter(folder, cal, fps=30, image_format="png") as w:
        for i in range(2):
            w.add(cv2.imread(str(pairs / f"left{i}.png")), cv2.imread(str(pairs / f"right{i}.png")))
    r = handar("track", "--session", folder, "--quiet")            # --calib defaults to the session's
    assert r.returncode == 0, r.stderr
    rows = Session(folder).tracking()
    assert [row["frame"] for row in rows] == [0, 1]


@pytest.mark.parametrize("args,needle", [
    ([], "--out"),
    (["--out", "x.jsonl", "--left", "nothing*.png", "--right", "nothing*.png"], "--calib"),
    (["--calib", "missing.yml", "--left", "a*.png", "--right", "b*.png", "--out", "x.jsonl"], "missing.yml"),
    (["--calib", "RIG", "--left", "nothing*.png", "--right", "nothing*.png", "--out", "x.jsonl"], "nothing"),
    (["--session", "no_such_session"], "no_such_session"),
    (["--calib", "RIG", "--left", "a*.png", "--right", "b*.png", "--out", "x.jsonl", "--predict", "0.5"],
     "--predict"),
])
def test_track_bad_input_is_one_line(handar, pairs, tmp_path, args, needle):
    args = [str(pairs / "rig.yml") if a == "RIG" else a for a in args]
    r = handar("track", *args, cwd=tmp_path)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in r.stderr and needle in lines[0], r.stderr


def test_track_rejects_a_calibration_of_another_size(handar, pairs, tmp_path):
    from blender_handar.calibration import StereoCalibration

    K = np.array([[600.0, 0, 400], [0, 600, 300], [0, 0, 1]])
    StereoCalibration.rectified_identity(K, 0.06, (800, 600)).save(tmp_path / "big.yml")
    r = handar("track", "--calib", tmp_path / "big.yml", "--left", str(pairs / "left*.png"), "--right",
               str(pairs / "right*.png"), "--out", tmp_path / "t.jsonl")
    assert r.returncode == 2 and "800x600" in r.stderr and "Traceback" not in r.stderr


def test_bench_json(handar):
    r = handar("bench", "--frames", "4", "--warmup", "1", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert set(out["stage_ms_median"]) == {"rectify", "segment", "features", "stereo", "pose", "filter"}
    assert out["pairs_per_second"] > 0 and out["image_size"] == [640, 480] and out["threads"] == 1
