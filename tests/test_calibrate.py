"""``handar calibrate`` on OpenCV's real stereo pairs (tests/data/opencv_stereo) and on ChArUco boards drawn with
cv2.aruco and photographed synthetically with known intrinsics. Each calibration runs once per module."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from blender_handar.calibrate import (BoardSpec, board_pose, expand_images, render_board_view, run_calibration)
from blender_handar.calibration import CameraCalibration, StereoCalibration, load_calibration
from blender_handar.errors import HandARError

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"


def run_handar(*args):
    """``python -m blender_handar ARGS`` in a subprocess (like conftest's ``handar`` fixture, usable from
    module-scoped fixtures)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "blender_handar", *map(str, args)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=300)


STEREO = DATA / "opencv_stereo"
CHESS = ["--board", "chessboard", "--cols", "9", "--rows", "6", "--square", "0.025"]
LEFT = str(STEREO / "left*.jpg")
RIGHT = str(STEREO / "right*.jpg")
# OpenCV's own reference for the 13 left images (SOURCE.txt, left_intrinsics.yml)
REF_F, REF_CX, REF_CY = 535.916, 342.283, 235.571


def _json(proc):
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stdout  # exactly one JSON object on stdout
    return json.loads(lines[0])


# ---------------------------------------------------------------------------------------------- real chessboards
@pytest.fixture(scope="module")
def left_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("mono") / "left.yml"
    proc = run_handar("calibrate", *CHESS, "--left", LEFT, "--fix-aspect", "--out", out, "--json")
    return _json(proc), out, proc


@pytest.fixture(scope="module")
def stereo_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("stereo")
    out = d / "stereo.yml"
    proc = run_handar("calibrate", *CHESS, "--left", LEFT, "--right", RIGHT, "--out", out, "--json",
                      "--debug-dir", d / "debug")
    return _json(proc), out, d / "debug"


def test_left_camera_matches_opencv_reference(left_run):
    res, out, proc = left_run
    (cam,) = res["cameras"]
    K = np.array(cam["K"])
    assert abs(K[0, 0] - REF_F) / REF_F < 0.01
    assert K[0, 0] == pytest.approx(K[1, 1], rel=1e-9)  # --fix-aspect keeps fx/fy = 1
    assert abs(K[0, 2] - REF_CX) < 3 and abs(K[1, 2] - REF_CY) < 3
    assert res["rms"] < 0.45 and cam["rms"] == pytest.approx(res["rms"])
    assert cam["image_size"] == [640, 480] and len(cam["dist"]) == 5
    assert res["images_used"] == 13 and res["images_rejected"] == []
    assert "R" not in res and "T" not in res and "baseline_m" not in res
    assert len(res["per_view"]) == 13 and all(0 < v["errors"][0] < 1.0 for v in res["per_view"])
    assert Path(res["per_view"][0]["image"]).name == "left01.jpg"
    assert "CALIB_FIX_ASPECT_RATIO" in res["flags"]
    assert "[13/13]" in proc.stderr  # progress on stderr


def test_mono_yaml_read_by_plain_filestorage(left_run):
    res, out, _ = left_run
    fs = cv2.FileStorage(str(out), cv2.FILE_STORAGE_READ)
    K, D, size = fs.getNode("K").mat(), fs.getNode("D").mat(), fs.getNode("image_size").mat()
    fs.release()
    assert K.shape == (3, 3) and np.allclose(K, res["cameras"][0]["K"])
    assert D.shape == (1, 5) and np.allclose(D.ravel(), res["cameras"][0]["dist"])
    assert size.shape == (1, 2) and size.dtype == np.int32 and size.tolist() == [[640, 480]]
    cal = load_calibration(out)
    assert isinstance(cal, CameraCalibration) and cal.rms == pytest.approx(res["rms"])


def test_stereo_baseline_and_json(stereo_run):
    res, out, _ = stereo_run
    assert res["baseline_m"] == pytest.approx(0.084, abs=0.003)
    T = np.array(res["T"])
    R = np.array(res["R"])
    assert T.shape == (3,) and R.shape == (3, 3) and np.allclose(R @ R.T, np.eye(3), atol=1e-9)
    assert res["baseline_m"] == pytest.approx(np.linalg.norm(T))
    assert T[0] < 0  # right camera sits to the right of the left one: x_right = R x_left + T
    assert len(res["cameras"]) == 2 and res["images_used"] == 13 and res["images_rejected"] == []
    assert 0 < res["rms"] < 1.0
    assert all(len(v["errors"]) == 2 for v in res["per_view"])
    assert res["rectified_y_error_px"] < 0.5


def test_stereo_yaml_has_every_documented_key(stereo_run):
    res, out, _ = stereo_run
    fs = cv2.FileStorage(str(out), cv2.FILE_STORAGE_READ)
    shapes = {"K1": (3, 3), "K2": (3, 3), "R": (3, 3), "T": (3, 1), "E": (3, 3), "F": (3, 3), "R1": (3, 3),
              "R2": (3, 3), "P1": (3, 4), "P2": (3, 4), "Q": (4, 4), "D1": (1, 5), "D2": (1, 5)}
    for key, shape in shapes.items():
        m = fs.getNode(key).mat()
        assert m is not None and m.shape == shape, key
    size = fs.getNode("image_size").mat()
    fs.release()
    assert size.dtype == np.int32 and size.tolist() == [[640, 480]]
    cal = load_calibration(out)
    assert isinstance(cal, StereoCalibration)
    assert np.allclose(cal.R, res["R"]) and np.allclose(cal.T.ravel(), res["T"])
    assert np.allclose(cal.P2, res["rectification"]["P2"])
    assert cal.baseline_m == pytest.approx(res["baseline_m"])
    # F agrees with the corners: undistorted right corners lie on the epipolar lines of the left ones
    a = _find(cv2.imread(str(STEREO / "left01.jpg"), 0))
    b = _find(cv2.imread(str(STEREO / "right01.jpg"), 0))
    ua = cv2.undistortPoints(a, cal.K1, cal.D1, P=cal.K1).reshape(-1, 2)
    ub = cv2.undistortPoints(b, cal.K2, cal.D2, P=cal.K2).reshape(-1, 2)
    lines = cv2.computeCorrespondEpilines(ua.reshape(-1, 1, 2), 1, cal.F).reshape(-1, 3)
    dist = np.abs(np.sum(lines[:, :2] * ub, axis=1) + lines[:, 2])  # lines are normalised (a^2 + b^2 = 1)
    assert dist.mean() < 0.5


def _find(gray):
    ok, c = cv2.findChessboardCorners(gray, (9, 6), cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not ok:
        return None
    return cv2.cornerSubPix(gray, c, (5, 5), (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 1e-4))


@pytest.mark.parametrize("maps", ["plain OpenCV", "StereoCalibration.rectify_maps"])
def test_rectified_pairs_share_rows(stereo_run, maps):
    """Rectify every pair with maps built from the YAML (by plain OpenCV, or by HandAR's own rectify_maps), find
    the corners again in the rectified images: matching corners must lie on the same row."""
    _, out, _ = stereo_run
    if maps == "plain OpenCV":
        fs = cv2.FileStorage(str(out), cv2.FILE_STORAGE_READ)
        m = {k: fs.getNode(k).mat() for k in ("K1", "D1", "K2", "D2", "R1", "R2", "P1", "P2")}
        w, h = (int(v) for v in fs.getNode("image_size").mat().ravel())
        fs.release()
        m1 = cv2.initUndistortRectifyMap(m["K1"], m["D1"], m["R1"], m["P1"], (w, h), cv2.CV_32FC1)
        m2 = cv2.initUndistortRectifyMap(m["K2"], m["D2"], m["R2"], m["P2"], (w, h), cv2.CV_32FC1)
    else:
        m1, m2 = load_calibration(out).rectify_maps()  # CV_16SC2 maps, as the frame sources use them
    dys, epi = [], []
    for lp in sorted(STEREO.glob("left*.jpg")):
        gl = cv2.remap(cv2.imread(str(lp), 0), *m1, cv2.INTER_LINEAR)
        gr = cv2.remap(cv2.imread(str(lp).replace("left", "right"), 0), *m2, cv2.INTER_LINEAR)
        a, b = _find(gl), _find(gr)
        if a is None or b is None:
            continue
        if (a[-1] - a[0]).ravel() @ (b[-1] - b[0]).ravel() < 0:
            b = b[::-1]
        dys.append(np.abs(a[:, 0, 1] - b[:, 0, 1]))
        epi.append(np.mean(a[:, 0, 0] - b[:, 0, 0]))  # disparity of a board in front: positive
    assert len(dys) >= 10
    assert np.concatenate(dys).mean() < 0.5
    assert min(epi) > 0


def test_debug_overlays_written(stereo_run):
    _, _, debug = stereo_run
    assert len(list(debug.glob("*_corners.jpg"))) == 26
    rect = sorted(debug.glob("*_rectified.jpg"))
    assert len(rect) == 13 and cv2.imread(str(rect[0])).shape == (480, 1280, 3)


def test_readable_report_without_json(tmp_path):
    proc = run_handar("calibrate", *CHESS, "--left", str(STEREO / "left0[1-5].jpg"), "--right",
                      str(STEREO / "right0[1-5].jpg"), "--out", tmp_path / "s.yml")
    assert proc.returncode == 0, proc.stderr
    assert not proc.stdout.lstrip().startswith("{")
    for text in ("left01.jpg / right01.jpg", "baseline", "left camera: fx", "right camera: fx",
                 "mean |y_left - y_right|", "written:"):
        assert text in proc.stdout
    assert "[5/5]" in proc.stderr and "[5/5]" not in proc.stdout


@pytest.fixture(scope="module")
def swapped_pairs(tmp_path_factory):
    """The 13 real pairs with pair 03's right image replaced by right07: a mislabelled pair."""
    d = tmp_path_factory.mktemp("swapped")
    for p in STEREO.glob("*.jpg"):
        shutil.copy(p, d / p.name)
    shutil.copy(STEREO / "right07.jpg", d / "right03.jpg")
    return d


def test_outlier_pair_flagged_then_dropped(swapped_pairs, tmp_path):
    args = [*CHESS, "--left", str(swapped_pairs / "left*.jpg"), "--right", str(swapped_pairs / "right*.jpg"),
            "--json"]
    kept = _json(run_handar("calibrate", *args, "--out", tmp_path / "a.yml"))
    assert kept["outliers"] == ["left03.jpg / right03.jpg"]
    assert kept["images_used"] == 13
    dropped = _json(run_handar("calibrate", *args, "--drop-outliers", "--out", tmp_path / "b.yml"))
    assert dropped["images_used"] == 12
    assert sorted(Path(n).name for n in dropped["images_rejected"]) == ["left03.jpg", "right03.jpg"]
    assert dropped["rms"] < kept["rms"] / 2
    assert dropped["baseline_m"] == pytest.approx(0.084, abs=0.003)
    assert [v["dropped"] for v in dropped["per_view"]].count(True) == 1


def test_board_not_found_is_listed_and_skipped(tmp_path):
    for p in sorted(STEREO.glob("left0[1-6].jpg")):
        shutil.copy(p, tmp_path / p.name)
    cv2.imwrite(str(tmp_path / "left07.jpg"), np.full((480, 640), 128, np.uint8))  # no board in it
    res = _json(run_handar("calibrate", *CHESS, "--left", str(tmp_path / "left*.jpg"), "--out",
                           tmp_path / "c.yml", "--json"))
    assert [Path(n).name for n in res["images_rejected"]] == ["left07.jpg"]
    assert res["images_used"] == 6
    assert res["rejected"][0]["reason"] == "board not found"


def test_fixed_intrinsics_from_a_file(stereo_run, tmp_path):
    """--intrinsics keeps both cameras from an existing (here: the stereo fixture's) file; the extrinsics come out
    the same."""
    res, out, _ = stereo_run
    again = _json(run_handar("calibrate", *CHESS, "--left", LEFT, "--right", RIGHT, "--intrinsics", out,
                             "--out", tmp_path / "again.yml", "--json"))
    assert np.allclose(again["cameras"][0]["K"], res["cameras"][0]["K"])
    assert again["baseline_m"] == pytest.approx(res["baseline_m"], abs=1e-4)
    assert again["intrinsics_from"] == [str(out)]


def test_rational_and_zero_tangent_models(tmp_path):
    """8 coefficients, tangential ones zero; the pair step must use all 8 too (with 5 it diverges)."""
    res = _json(run_handar("calibrate", *CHESS, "--left", LEFT, "--right", RIGHT, "--rational", "--zero-tangent",
                           "--out", tmp_path / "r.yml", "--json"))
    for cam in res["cameras"]:
        dist = cam["dist"]
        assert len(dist) == 8 and dist[2] == 0 and dist[3] == 0 and dist[0] != 0
    assert set(res["flags"]) >= {"CALIB_RATIONAL_MODEL", "CALIB_ZERO_TANGENT_DIST"}
    assert res["rms"] < 1.0 and res["baseline_m"] == pytest.approx(0.084, abs=0.003)
    assert res["rectified_y_error_px"] < 0.5
    assert load_calibration(tmp_path / "r.yml").D2.shape == (1, 8)


def test_high_resolution_images_scale_the_intrinsics(tmp_path):
    """Photos above 1600 px are searched downscaled and refined at full resolution: the same views enlarged 2.6x
    give K scaled by 2.6 (pixel centres: c' = 2.6 (c + 0.5) - 0.5)."""
    s = 2.6
    names = [f"left0{i}.jpg" for i in range(1, 7)]
    for n in names:
        g = cv2.imread(str(STEREO / n), 0)
        cv2.imwrite(str(tmp_path / n), cv2.resize(g, None, fx=s, fy=s, interpolation=cv2.INTER_CUBIC))
    small = _json(run_handar("calibrate", *CHESS, "--left", str(STEREO / "left0[1-6].jpg"), "--fix-aspect",
                             "--out", tmp_path / "a.yml", "--json"))
    big = _json(run_handar("calibrate", *CHESS, "--left", str(tmp_path / "left*.jpg"), "--fix-aspect",
                           "--out", tmp_path / "b.yml", "--json"))
    Ks, Kb = np.array(small["cameras"][0]["K"]), np.array(big["cameras"][0]["K"])
    assert big["cameras"][0]["image_size"] == [1664, 1248] and big["images_used"] == 6
    assert Kb[0, 0] == pytest.approx(s * Ks[0, 0], rel=0.005)
    assert abs(Kb[0, 2] - (s * (Ks[0, 2] + 0.5) - 0.5)) < 2 * s and abs(Kb[1, 2] - (s * (Ks[1, 2] + 0.5) - 0.5)) < 2 * s
    assert big["rms"] < s * 0.45


# ------------------------------------------------------------------------------------------------ bad input
@pytest.fixture(scope="module")
def bad_dirs(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    (d / "blank").mkdir()
    for i in range(3):
        cv2.imwrite(str(d / "blank" / f"img{i}.png"), np.full((480, 640), 200, np.uint8))
    (d / "sizes").mkdir()
    for p in sorted(STEREO.glob("left0[1-3].jpg")):
        shutil.copy(p, d / "sizes" / p.name)
    cv2.imwrite(str(d / "sizes" / "left04.jpg"), cv2.resize(cv2.imread(str(STEREO / "left04.jpg")), (320, 240)))
    (d / "unreadable").mkdir()
    for p in sorted(STEREO.glob("left0[1-3].jpg")):
        shutil.copy(p, d / "unreadable" / p.name)
    (d / "unreadable" / "left04.jpg").write_bytes(b"\xff\xd8\xff this is no jpeg")
    (d / "few").mkdir()
    for p in sorted(STEREO.glob("left0[1-2].jpg")):
        shutil.copy(p, d / "few" / p.name)
    (d / "corrupt.yml").write_text("%YAML:1.0\n---\nK: !!opencv-matrix\n   rows: 3\n   cols: [ 1, 2\n")
    return d


CHARUCO = ["--board", "charuco", "--cols", "5", "--rows", "7", "--square", "0.04", "--marker", "0.02"]


@pytest.mark.parametrize("name, args, message", [
    ("no match", [*CHESS, "--left", "{d}/nothing*.jpg"], "no file matches"),
    ("never found", [*CHESS, "--left", "{d}/blank/*.png"], "was not found in any of the 3 images"),
    ("counts differ", [*CHESS, "--left", str(STEREO / "left0*.jpg"), "--right", RIGHT], "left/right counts differ"),
    ("sizes differ", [*CHESS, "--left", "{d}/sizes/*.jpg"], "image sizes differ"),
    ("unreadable image", [*CHESS, "--left", "{d}/unreadable/*.jpg"], "cannot read image"),
    ("corrupt yaml", [*CHESS, "--left", LEFT, "--intrinsics", "{d}/corrupt.yml"], "not a readable OpenCV"),
    ("missing yaml", [*CHESS, "--left", LEFT, "--intrinsics", "{d}/none.yml"], "calibration file not found"),
    ("bad dictionary", [*CHARUCO, "--dictionary", "DICT_7X7_9999", "--left", LEFT], "unknown ArUco dictionary"),
    ("marker >= square", ["--board", "charuco", "--cols", "5", "--rows", "7", "--square", "0.04", "--marker",
                          "0.04", "--left", LEFT], "must be smaller than --square"),
    ("no marker", ["--board", "charuco", "--cols", "5", "--rows", "7", "--square", "0.04", "--left", LEFT],
     "needs --marker"),
    ("too few views", [*CHESS, "--left", "{d}/few/*.jpg"], "found in only 2"),
    ("bad square", [*CHESS[:-1], "-0.1", "--left", LEFT], "--square must be a positive"),
])
def test_bad_input_is_one_line_error(bad_dirs, tmp_path, name, args, message):
    out = tmp_path / "keep.yml"
    out.write_text("previous calibration\n")
    args = [a.replace("{d}", str(bad_dirs)) if isinstance(a, str) else a for a in args]
    proc = run_handar("calibrate", *args, "--out", out, "--json")
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    errors = [ln for ln in proc.stderr.splitlines() if "error" in ln]
    assert len(errors) == 1 and message in errors[0], proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    assert out.read_text() == "previous calibration\n"  # nothing lost


def test_out_in_a_file_is_refused_before_any_work(tmp_path):
    (tmp_path / "file").write_text("x")
    proc = run_handar("calibrate", *CHESS, "--left", LEFT, "--out", tmp_path / "file" / "cal.yml", "-q")
    assert proc.returncode == 2 and "cannot write into" in proc.stderr and "Traceback" not in proc.stderr
    assert "corners" not in proc.stderr  # refused before the detection


def test_corner_order_matched_across_a_pair():
    """A chessboard found rotated 180 degrees in one image (or 90 for a square board) is reordered to match."""
    from blender_handar.calibrate import _match_order
    cols, rows = 4, 3
    a = np.array([[[30.0 * c + 100, 30.0 * r + 50]] for r in range(rows) for c in range(cols)], np.float32)
    b = a + np.float32([-40, 0.5])
    assert np.allclose(_match_order(a, b[::-1], cols, rows), b)
    sq = np.array([[[30.0 * c, 30.0 * r]] for r in range(4) for c in range(4)], np.float32)
    rot = sq.reshape(4, 4, 2)
    turned = np.rot90(rot, 1).reshape(-1, 1, 2)  # the same corners, listed starting from another corner
    assert np.allclose(_match_order(sq, turned, 4, 4), sq)


def test_mixed_left_right_folder_as_one_camera_warns(tmp_path):
    for n in ("left01.jpg", "left03.jpg", "left06.jpg", "right01.jpg"):
        shutil.copy(STEREO / n, tmp_path / n)
    proc = run_handar("calibrate", *CHESS, "--left", tmp_path, "--out", tmp_path / "m.yml", "--json")
    assert _json(proc)["images_used"] == 4 and "ONE camera" in proc.stderr


def test_help_explains_counts():
    proc = run_handar("calibrate", "--help")
    assert proc.returncode == 0 and "INNER corners" in proc.stdout and "--drop-outliers" in proc.stdout


def test_expand_images(tmp_path):
    for n in ("left1.png", "left2.png", "left10.png", "right1.png", "right2.png", "right10.png", "notes.txt"):
        (tmp_path / n).write_bytes(b"x")
    left, right = expand_images(tmp_path)  # a folder with left*/right*: split into a pair
    assert [Path(p).name for p in left] == ["left1.png", "left2.png", "left10.png"]  # natural order
    assert [Path(p).name for p in right] == ["right1.png", "right2.png", "right10.png"]
    left, right = expand_images(tmp_path, split_pairs=False)
    assert len(left) == 6 and right is None
    left, right = expand_images([str(tmp_path / "left1*"), str(tmp_path / "left2.png"), str(tmp_path / "left1.png")],
                                str(tmp_path / "r*"))  # several entries, duplicates removed, sorted
    assert [Path(p).name for p in left] == ["left1.png", "left2.png", "left10.png"] and len(right) == 3
    with pytest.raises(HandARError, match="counts differ"):
        expand_images(str(tmp_path / "left*"), str(tmp_path / "right1*"))
    with pytest.raises(HandARError, match="no file matches"):
        expand_images(str(tmp_path / "*.jpg"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(HandARError, match="no images"):
        expand_images(tmp_path / "empty")
    with pytest.raises(HandARError, match="no such image file"):
        expand_images(tmp_path / "missing.png")


# ------------------------------------------------------------------------------------ ChArUco, synthetic photos
BOARD = BoardSpec("charuco", 5, 7, 0.04, 0.02, "DICT_6X6_250")
K_LEFT = np.array([[612.0, 0, 324.5], [0, 606.0, 238.0], [0, 0, 1]])
D_LEFT = np.array([-0.12, 0.05, 0.0005, -0.0004, 0.0])
K_RIGHT = np.array([[598.0, 0, 315.0], [0, 596.0, 244.0], [0, 0, 1]])
D_RIGHT = np.array([-0.10, 0.03, 0.0, 0.0, 0.0])
R_LR = cv2.Rodrigues(np.array([0.01, -0.04, 0.005]))[0]          # right camera from left camera
T_LR = -R_LR @ np.array([0.09, 0.002, 0.001])                     # right camera 9 cm to the right
# (distance m, tilt x deg, tilt y deg, roll deg, board centre offset x/y in the left camera, m)
POSES = [(0.45, 0, 0, 0, (0.045, 0)), (0.42, 28, 0, 5, (0.06, 0.0)), (0.42, -28, 0, -5, (0.02, 0)),
         (0.45, 0, 30, 10, (0.04, 0.02)), (0.45, 0, -30, -10, (0.05, -0.02)), (0.5, 20, 20, 30, (0.08, 0.04)),
         (0.5, -20, 20, -20, (0.0, 0.04)), (0.5, 20, -22, 85, (0.08, -0.04)),
         (0.38, 5, -5, 0, (0.16, 0.0))]  # the last: the board runs out of the right image (partial view)


@pytest.fixture(scope="module")
def charuco_views(tmp_path_factory):
    d = tmp_path_factory.mktemp("charuco")
    for i, (dist, rx, ry, rz, off) in enumerate(POSES):
        rvec, tvec = board_pose(BOARD, dist, rx, ry, rz, off)
        R = cv2.Rodrigues(rvec)[0]
        views = ((K_LEFT, D_LEFT, rvec, tvec, "left"),
                 (K_RIGHT, D_RIGHT, cv2.Rodrigues(R_LR @ R)[0], R_LR @ tvec + T_LR, "right"))
        for K, D, rv, tv, side in views:
            img = render_board_view(BOARD, K, D, rv, tv, (640, 480), noise_sigma=2.0, blur_sigma=0.7, seed=i)
            cv2.imwrite(str(d / f"{side}{i:02d}.jpg"), img, [cv2.IMWRITE_JPEG_QUALITY, 95])
    return d


def _check_intrinsics(K, K_true, tol_f=0.01, tol_c=3.0):
    K = np.asarray(K)
    assert abs(K[0, 0] - K_true[0, 0]) / K_true[0, 0] < tol_f, K
    assert abs(K[1, 1] - K_true[1, 1]) / K_true[1, 1] < tol_f, K
    assert abs(K[0, 2] - K_true[0, 2]) < tol_c and abs(K[1, 2] - K_true[1, 2]) < tol_c, K


def test_charuco_one_camera_recovers_known_intrinsics(charuco_views, tmp_path):
    out = tmp_path / "cam.yml"
    res = _json(run_handar("calibrate", *CHARUCO, "--dictionary", "DICT_6X6_250", "--left",
                           str(charuco_views / "left*.jpg"), "--out", out, "--json"))
    _check_intrinsics(res["cameras"][0]["K"], K_LEFT)
    assert res["rms"] < 0.3 and res["images_used"] == len(POSES)
    assert res["board"]["dictionary"] == "DICT_6X6_250"
    assert isinstance(load_calibration(out), CameraCalibration)


@pytest.fixture(scope="module")
def charuco_stereo(charuco_views):
    left, right = expand_images(charuco_views)  # the folder alone: split into left*/right*
    messages = []
    return run_calibration(BOARD, left, right, progress=messages.append), messages


def test_charuco_stereo_recovers_known_rig(charuco_stereo, tmp_path):
    result, messages = charuco_stereo
    cal = result.calibration
    assert isinstance(cal, StereoCalibration)
    _check_intrinsics(cal.K1, K_LEFT)
    _check_intrinsics(cal.K2, K_RIGHT)
    assert cal.baseline_m == pytest.approx(np.linalg.norm(T_LR), abs=0.001)
    angle = np.degrees(np.linalg.norm(cv2.Rodrigues(cal.R @ R_LR.T)[0]))
    assert angle < 0.2
    assert result.rectified_y_error_px < 0.2
    # the partial view: matched by id, fewer corners than the 24 of a full board, and still used
    corners = [len(v.obj) for v in result.views]
    assert len(corners) == len(POSES) and min(corners) < 24 and max(corners) == 24
    assert any("[9/9]" in m for m in messages)
    data = result.to_json()
    assert data["baseline_m"] == pytest.approx(cal.baseline_m) and len(data["cameras"]) == 2
    json.dumps(data)  # serialisable
    result.save(tmp_path / "rig.yml")
    back = load_calibration(tmp_path / "rig.yml")
    assert np.allclose(back.P1, cal.P1) and np.allclose(back.Q, cal.Q)


def test_charuco_ids_point_at_the_true_corners(charuco_views):
    """Detected ids name the right board corners (what stereo matching by id relies on), also in the partial
    view where the board runs out of the left image."""
    from blender_handar.calibrate import BoardDetector, read_gray
    det = BoardDetector(BOARD)
    rvec, tvec = board_pose(BOARD, *POSES[8][:4], POSES[8][4])
    R = cv2.Rodrigues(rvec)[0]
    found = {}
    for side, K, D, rv, tv in (("left", K_LEFT, D_LEFT, rvec, tvec),
                               ("right", K_RIGHT, D_RIGHT, cv2.Rodrigues(R_LR @ R)[0], R_LR @ tvec + T_LR)):
        d = det.detect(read_gray(str(charuco_views / f"{side}08.jpg")))
        assert d is not None
        truth = cv2.projectPoints(BOARD.object_points()[d.ids], rv, tv, K, D)[0]
        assert np.abs(truth - d.image_points).max() < 0.5, side  # sub-pixel, and the ids are right
        found[side] = set(d.ids.tolist())
    assert len(found["left"]) < 24 == len(found["right"]) and found["left"] < found["right"]


@pytest.mark.parametrize("marker", [0.02, 0.034])
def test_charuco_corners_are_subpixel_accurate(marker):
    """Detected ChArUco corners against the projected truth, also with big markers (a narrow white margin that a
    too-wide cornerSubPix window would reach into)."""
    from blender_handar.calibrate import BoardDetector
    spec = BoardSpec("charuco", 5, 7, 0.04, marker)
    det = BoardDetector(spec)
    errors = []
    for i, (dist, rx, ry, rz, off) in enumerate(POSES[1:4]):
        rvec, tvec = board_pose(spec, dist, rx, ry, rz, off)
        img = render_board_view(spec, K_LEFT, D_LEFT, rvec, tvec, (640, 480), noise_sigma=2.0, blur_sigma=0.7, seed=i)
        d = det.detect(img)
        assert d is not None and len(d.ids) == 24
        truth = cv2.projectPoints(spec.object_points()[d.ids], rvec, tvec, K_LEFT, D_LEFT)[0]
        errors.append(np.linalg.norm((d.image_points - truth).reshape(-1, 2), axis=1))
    errors = np.concatenate(errors)
    assert errors.mean() < 0.1 and errors.max() < 0.3


def test_legacy_charuco_layout():
    """Boards printed by OpenCV < 4.6 with an even number of rows have another layout: --legacy finds them."""
    from blender_handar.calibrate import BoardDetector
    new, old = BoardSpec("charuco", 5, 6, 0.04, 0.02), BoardSpec("charuco", 5, 6, 0.04, 0.02, legacy=True)
    rvec, tvec = board_pose(old, 0.45, 10, -10, 0)
    img = render_board_view(old, K_LEFT, None, rvec, tvec, (640, 480))
    found = BoardDetector(old).detect(img)
    assert found is not None and len(found.ids) == 20
    wrong = BoardDetector(new).detect(img)
    assert wrong is None or len(wrong.ids) < 20


def test_board_spec_validation():
    with pytest.raises(HandARError, match="unknown ArUco dictionary"):
        BoardSpec("charuco", 5, 7, 0.04, 0.02, "DICT_NOPE")
    with pytest.raises(HandARError, match="smaller than --square"):
        BoardSpec("charuco", 5, 7, 0.04, 0.05)
    with pytest.raises(HandARError, match="has 50 markers"):
        BoardSpec("charuco", 11, 11, 0.04, 0.02, "DICT_4X4_50").charuco_board()
    assert BoardSpec("charuco", 5, 7, 0.04, 0.02, "6x6_250").dictionary == "DICT_6X6_250"
    assert BoardSpec("chessboard", 9, 6, 0.025).object_points()[10].tolist() == pytest.approx([0.025, 0.025, 0])
