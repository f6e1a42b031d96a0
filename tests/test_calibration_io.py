"""Calibration files (blender_handar.calibration): OpenCV FileStorage round trips, files written by other OpenCV
programs, and one-line errors for missing or corrupt files."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from blender_handar.calibration import CameraCalibration, StereoCalibration, load_calibration, load_stereo
from blender_handar.errors import HandARError

DATA = Path(__file__).resolve().parent / "data"
K1 = np.array([[530.0, 0, 320.5], [0, 531.0, 240.25], [0, 0, 1]])
K2 = np.array([[540.0, 0, 330.0], [0, 539.0, 245.0], [0, 0, 1]])
D1 = np.array([[-0.27, 0.05, 0.001, -0.0005, 0.1]])
D2 = np.array([[-0.25, 0.02, 0.0, 0.0002, 0.05]])
R = cv2.Rodrigues(np.array([0.01, -0.02, 0.003]))[0]
T = np.array([[-0.084], [0.001], [0.0005]])


def stereo() -> StereoCalibration:
    return StereoCalibration(K1, D1, K2, D2, R, T, (640, 480), rms=0.31)


@pytest.mark.parametrize("suffix", [".yml", ".yaml", ".xml", ".json"])
def test_camera_round_trip(tmp_path, suffix):
    cam = CameraCalibration(K1, D1, (640, 480), 0.25)
    path = tmp_path / f"cam{suffix}"
    cam.save(path)
    back = load_calibration(path)
    assert isinstance(back, CameraCalibration)
    assert np.allclose(back.K, K1) and np.allclose(back.D, D1) and back.D.shape == (1, 5)
    assert back.image_size == (640, 480) and back.rms == pytest.approx(0.25)


def test_stereo_round_trip_keeps_every_matrix(tmp_path):
    cal = stereo()
    cal.save(tmp_path / "s.yml")
    back = load_stereo(tmp_path / "s.yml")
    for key in ("K1", "D1", "K2", "D2", "R", "T", "E", "F", "R1", "R2", "P1", "P2", "Q"):
        assert np.allclose(getattr(back, key), getattr(cal, key)), key
    assert back.image_size == (640, 480) and back.rms == pytest.approx(0.31)
    assert back.baseline_m == pytest.approx(np.linalg.norm(T))
    assert back.rectified_baseline_m == pytest.approx(cal.rectified_baseline_m)


def test_written_keys_read_by_plain_filestorage(tmp_path):
    stereo().save(tmp_path / "s.yml")
    fs = cv2.FileStorage(str(tmp_path / "s.yml"), cv2.FILE_STORAGE_READ)
    try:
        assert np.allclose(fs.getNode("K1").mat(), K1) and np.allclose(fs.getNode("T").mat(), T)
        assert fs.getNode("D2").mat().shape == (1, 5)
        assert fs.getNode("P2").mat().shape == (3, 4) and fs.getNode("Q").mat().shape == (4, 4)
        size = fs.getNode("image_size").mat()
        assert size.dtype == np.int32 and size.tolist() == [[640, 480]]
    finally:
        fs.release()


def test_derived_matrices_are_consistent():
    cal = stereo()
    tx = np.array([[0, -T[2, 0], T[1, 0]], [T[2, 0], 0, -T[0, 0]], [-T[1, 0], T[0, 0], 0]])
    E = tx @ R
    assert np.allclose(cal.E, E)
    # a 3D point seen by both cameras satisfies x2^T F x1 = 0 (pixel coordinates, no distortion)
    X = np.array([0.05, -0.02, 0.6])
    x1 = K1 @ X
    x2 = K2 @ (R @ X + T.ravel())
    assert abs((x2 / x2[2]) @ cal.F @ (x1 / x1[2])) < 1e-9
    assert cal.P2[0, 3] < 0 and cal.rectified_baseline_m == pytest.approx(cal.baseline_m, rel=1e-6)


def test_reads_opencv_calibration_sample_output():
    """tests/data/opencv_stereo/left_intrinsics.yml: written by OpenCV's samples/cpp/calibration.cpp
    (camera_matrix, distortion_coefficients as 5x1, image_width/image_height, avg_reprojection_error)."""
    cal = load_calibration(DATA / "opencv_stereo" / "left_intrinsics.yml")
    assert isinstance(cal, CameraCalibration)
    assert cal.K[0, 0] == pytest.approx(535.9157, abs=1e-3) and cal.K[1, 2] == pytest.approx(235.5708, abs=1e-3)
    assert cal.D.shape == (1, 5) and cal.D[0, 0] == pytest.approx(-0.26637, abs=1e-5)
    assert cal.image_size == (640, 480) and cal.rms == pytest.approx(0.3926, abs=1e-4)


def test_reads_stereo_sample_style_file(tmp_path):
    """A pair written by another OpenCV program: M1/M2 (stereo_calib.cpp names), D as 5x1, T as 1x3, no E/F/R1...,
    image_size as a plain sequence."""
    path = tmp_path / "other.yml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for key, value in (("M1", K1), ("D1", D1.T), ("M2", K2), ("D2", D2.T), ("R", R), ("T", T.T)):
        fs.write(key, value)
    fs.startWriteStruct("image_size", cv2.FileNode_SEQ)
    fs.write("", 640)
    fs.write("", 480)
    fs.endWriteStruct()
    fs.release()
    cal = load_stereo(path)
    assert np.allclose(cal.K1, K1) and np.allclose(cal.D2, D2) and np.allclose(cal.T, T)
    assert cal.image_size == (640, 480)
    assert cal.P1 is not None and cal.Q.shape == (4, 4)  # rectification computed when absent


def test_image_width_height_and_xml(tmp_path):
    path = tmp_path / "cam.xml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("cameraMatrix", K1)
    fs.write("distCoeffs", D1[:, :4])
    fs.write("image_width", 800)
    fs.write("image_height", 600)
    fs.release()
    cal = load_calibration(path)
    assert cal.image_size == (800, 600) and cal.D.shape == (1, 4) and cal.rms is None


def test_rectified_identity():
    K = np.array([[530.0, 0, 320.0], [0, 530.0, 240.0], [0, 0, 1]])  # square pixels: rectification keeps them
    cal = StereoCalibration.rectified_identity(K, 0.06, (640, 480))
    assert cal.is_rectified() and not stereo().is_rectified()
    assert cal.rectified_baseline_m == pytest.approx(0.06)
    (m1x, m1y), (m2x, m2y) = cal.rectify_maps(cv2.CV_32FC1)
    assert m1x.shape == (480, 640)
    ys, xs = np.mgrid[0:480, 0:640]
    assert np.abs(m1x - xs).max() < 0.1 and np.abs(m2y - ys).max() < 0.1  # (nearly) the identity


def _opencv_yaml(body: str) -> str:
    return "%YAML:1.0\n---\n" + body


def _mat(name, rows, cols, data):
    return f"{name}: !!opencv-matrix\n   rows: {rows}\n   cols: {cols}\n   dt: d\n   data: [ {data} ]\n"


K_TEXT = _mat("K", 3, 3, "500., 0., 320., 0., 500., 240., 0., 0., 1.")
BAD_FILES = {
    "truncated": (_opencv_yaml("K: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1, 2\n"),
                  "not a readable OpenCV"),
    "empty": ("", "not a readable OpenCV"),
    "binary": ("\x89PNG\r\n\x1a\n\x00\x00garbage", "not a readable OpenCV"),
    "not yaml": ("hello: [1, 2\n", "not a readable OpenCV"),
    "no K": (_opencv_yaml("foo: 1\n"), "no camera matrix"),
    "K wrong shape": (_opencv_yaml("K: 3\nimage_size: [640, 480]\n"), "K must be a finite 3x3"),
    "K not finite": (_opencv_yaml(_mat("K", 3, 3, ".nan, 0., 320., 0., 500., 240., 0., 0., 1.")
                                  + "image_size: [640, 480]\n"), "K must be a finite 3x3"),
    "no size": (_opencv_yaml(K_TEXT), "no image_size"),
    "negative size": (_opencv_yaml(K_TEXT + "image_size: [-640, 480]\n"), "two positive integers"),
    "bad D": (_opencv_yaml(K_TEXT + _mat("D", 1, 3, "0.1, 0.2, 0.3") + "image_size: [640, 480]\n"),
              "4, 5, 8, 12 or 14"),
    "stereo lacks T": (_opencv_yaml(K_TEXT.replace("K:", "K1:") + K_TEXT.replace("K:", "K2:")
                                    + _mat("D1", 1, 5, "0,0,0,0,0") + _mat("D2", 1, 5, "0,0,0,0,0")
                                    + _mat("R", 3, 3, "1,0,0,0,1,0,0,0,1") + "image_size: [640, 480]\n"),
                       "stereo calibration lacks T"),
    "stereo bad R": (_opencv_yaml(K_TEXT.replace("K:", "K1:") + K_TEXT.replace("K:", "K2:")
                                  + _mat("D1", 1, 5, "0,0,0,0,0") + _mat("D2", 1, 5, "0,0,0,0,0")
                                  + _mat("R", 2, 2, "1,0,0,1") + _mat("T", 3, 1, "-0.1,0,0")
                                  + "image_size: [640, 480]\n"), "R must be a finite 3x3"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_files_are_one_line_errors(tmp_path, case):
    text, message = BAD_FILES[case]
    path = tmp_path / "bad.yml"
    path.write_bytes(text.encode("latin-1"))
    with pytest.raises(HandARError, match=message) as info:
        load_calibration(path)
    assert "\n" not in str(info.value) and str(path) in str(info.value)


def test_good_variant_of_bad_files_loads(tmp_path):
    """The fixtures above fail for the reason they name: the same file without the defect loads."""
    path = tmp_path / "ok.yml"
    path.write_text(_opencv_yaml(K_TEXT + _mat("D", 1, 5, "0.1, 0.2, 0, 0, 0.3") + "image_size: [640, 480]\n"))
    assert load_calibration(path).image_size == (640, 480)


def test_missing_file_and_wrong_kind(tmp_path):
    with pytest.raises(HandARError, match="calibration file not found"):
        load_calibration(tmp_path / "nope.yml")
    CameraCalibration(K1, D1, (640, 480)).save(tmp_path / "cam.yml")
    with pytest.raises(HandARError, match="a stereo calibration .* is needed"):
        load_stereo(tmp_path / "cam.yml")


def test_save_refuses_unknown_suffix_and_overwrites_atomically(tmp_path):
    with pytest.raises(HandARError, match="must end in"):
        CameraCalibration(K1, D1, (640, 480)).save(tmp_path / "cam.txt")
    path = tmp_path / "cam.yml"
    CameraCalibration(K1, D1, (640, 480), 0.5).save(path)
    CameraCalibration(K2, D2, (640, 480), 0.4).save(path)
    assert np.allclose(load_calibration(path).K, K2)
    assert [p.name for p in tmp_path.iterdir()] == ["cam.yml"]  # no temporary file left behind
