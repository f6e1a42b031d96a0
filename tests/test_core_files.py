"""Session folders, crash-safe file writing, and the OpenCV <-> Blender camera conversion."""

from __future__ import annotations

import json

import numpy as np
import pytest

from blender_handar import axes
from blender_handar.calibration import StereoCalibration
from blender_handar.errors import HandARError
from blender_handar.fileio import JsonLinesWriter, read_jsonl, write_json_atomic
from blender_handar.session import Session, SessionWriter

K = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])


def _cal(size=(64, 48)):
    return StereoCalibration.rectified_identity(K, 0.06, size)


def _frame(value, size=(64, 48)):
    img = np.zeros((size[1], size[0], 3), np.uint8)
    img[:] = value
    return img


def test_session_roundtrip(tmp_path):
    folder = tmp_path / "s"
    with SessionWriter(folder, _cal(), fps=30, image_format="png", extra={"source": {"kind": "test"}}) as w:
        for i in range(5):
            w.add(_frame(10 * i), _frame(10 * i + 5))
    s = Session(folder)
    assert s.frame_count == 5 and s.fps == 30 and s.image_size == (64, 48)
    assert s.header["complete"] is True and s.header["source"] == {"kind": "test"}
    left, right = s.read_pair(3)
    assert int(left[0, 0, 0]) == 30 and int(right[0, 0, 0]) == 35  # PNG is lossless
    assert s.times() == pytest.approx([i / 30 for i in range(5)], abs=1e-6)  # stored to the microsecond
    assert s.calibration().baseline_m == pytest.approx(0.06)
    with pytest.raises(HandARError, match="outside the session"):
        s.read_pair(5)


def test_session_cut_short_stays_readable(tmp_path):
    folder = tmp_path / "s"
    with pytest.raises(RuntimeError):
        with SessionWriter(folder, _cal(), fps=10) as w:
            for i in range(3):
                w.add(_frame(i), _frame(i))
            raise RuntimeError("crash")
    header = json.loads((folder / "session.json").read_text())
    assert header["complete"] is False
    assert Session(folder).frame_count == 3  # counted from the frames really on disk


def test_session_rejects_wrong_size_and_overwrite(tmp_path):
    w = SessionWriter(tmp_path / "s", _cal(), fps=10)
    with pytest.raises(HandARError, match="calibration is 64x48"):
        w.add(_frame(0, (32, 24)), _frame(0, (32, 24)))
    w.close()
    with pytest.raises(HandARError, match="already holds a session"):
        SessionWriter(tmp_path / "s", _cal(), fps=10)


@pytest.mark.parametrize("content, message", [
    (None, "no session.json"),
    ("{not json", "not valid JSON"),
    ('{"format": "other"}', "not a handar-session"),
    ('{"format": "handar-session", "version": 1}', "malformed"),
    ('{"format": "handar-session", "version": 99, "fps": 1}', "newer"),
])
def test_session_bad_header(tmp_path, content, message):
    tmp_path.joinpath("x").mkdir()
    if content is not None:
        tmp_path.joinpath("x", "session.json").write_text(content)
    with pytest.raises(HandARError, match=message):
        Session(tmp_path / "x")


def test_jsonl_truncated_last_line_is_ignored(tmp_path):
    p = tmp_path / "a.jsonl"
    with JsonLinesWriter(p) as w:
        w.write({"frame": 0})
        w.write({"frame": 1})
    with open(p, "a") as fh:
        fh.write('{"frame": 2, "ha')  # a crash in the middle of a line
    assert [r["frame"] for r in read_jsonl(p)] == [0, 1]
    p.write_text('{"frame": 0}\nbroken\n{"frame": 2}\n')
    with pytest.raises(HandARError, match="line 2"):
        read_jsonl(p)


def test_atomic_write_keeps_old_file_on_error(tmp_path):
    p = tmp_path / "x.json"
    write_json_atomic(p, {"a": 1})
    with pytest.raises(TypeError):
        write_json_atomic(p, {"a": object()})
    assert json.loads(p.read_text()) == {"a": 1}
    assert [f.name for f in tmp_path.iterdir()] == ["x.json"]


def _rot(rx, ry, rz):
    import cv2

    return cv2.Rodrigues(np.array([rx, ry, rz], float))[0]


def test_blender_camera_roundtrip_and_axes():
    cam_from_palm = np.eye(4)
    cam_from_palm[:3, :3] = _rot(0.3, -0.2, 0.5)
    cam_from_palm[:3, 3] = [0.02, -0.01, 0.45]
    mw = axes.blender_camera_matrix_world(cam_from_palm)
    np.testing.assert_allclose(axes.camera_from_world_from_blender(mw), cam_from_palm, atol=1e-12)
    # Blender cameras look down their local -Z: the palm origin must lie in front of the camera, i.e. at
    # negative local z in Blender's camera frame, and at +z (0.45 m) in OpenCV's.
    palm_in_blender_cam = np.linalg.inv(mw) @ np.array([0, 0, 0, 1.0])
    assert palm_in_blender_cam[2] == pytest.approx(-0.45)
    # OpenCV's y points down, Blender's camera y up.
    assert palm_in_blender_cam[1] == pytest.approx(0.01)


def test_blender_intrinsics_roundtrip():
    Kx = np.array([[610.0, 0, 300.0], [0, 610.0, 250.0], [0, 0, 1]])
    p = axes.blender_camera_intrinsics(Kx, (640, 480))
    back = axes.K_from_blender_intrinsics(p["lens"], p["sensor_width"], p["shift_x"], p["shift_y"], (640, 480))
    np.testing.assert_allclose(back, Kx, atol=1e-9)
    assert p["pixel_aspect_x"] == p["pixel_aspect_y"] == 1.0
