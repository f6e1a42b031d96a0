"""Stereo on exact geometry: point rectification and triangulation through a real (rotated, distorted) rig,
association with the depth gate, and the dense palm plane that makes the palm centre consistent."""

import cv2
import numpy as np
import pytest

from blender_handar.calibration import StereoCalibration
from blender_handar.commands.bench import hand_template, ideal_rig, planar_hand_pair, pose_matrix, truth_hands
from blender_handar.pose import angle_deg, unrectify_points
from blender_handar.stereo import (StereoRig, StereoSettings, associate, dense_palm_disparity, fit_disparity_plane,
                                   plane_from_disparity, stereo_hand)


def raw_rig(distortion=True):
    K1 = np.array([[610.0, 0, 318], [0, 612, 244], [0, 0, 1]])
    K2 = np.array([[598.0, 0, 325], [0, 600, 236], [0, 0, 1]])
    D1 = np.array([[-0.12, 0.05, 0.001, -0.0005, 0.0]]) if distortion else np.zeros((1, 5))
    D2 = np.array([[-0.10, 0.03, -0.0008, 0.0004, 0.0]]) if distortion else np.zeros((1, 5))
    R = cv2.Rodrigues(np.radians([1.5, -2.0, 0.8]))[0]
    T = np.array([[-0.061], [0.0015], [0.002]])
    return StereoCalibration(K1, D1, K2, D2, R, T, (640, 480))


def project(cal, X, side):
    X = np.asarray(X, np.float64).reshape(-1, 3)
    if side == "left":
        return cv2.projectPoints(X, np.zeros(3), np.zeros(3), cal.K1, cal.D1)[0].reshape(-1, 2)
    rvec = cv2.Rodrigues(cal.R)[0]
    return cv2.projectPoints(X, rvec, cal.T, cal.K2, cal.D2)[0].reshape(-1, 2)


def test_triangulation_through_a_distorted_rotated_rig_is_exact():
    cal = raw_rig()
    rig = StereoRig(cal)
    rng = np.random.default_rng(0)
    X = np.column_stack([rng.uniform(-0.12, 0.12, 40), rng.uniform(-0.1, 0.1, 40), rng.uniform(0.25, 0.8, 40)])
    pl = rig.rectify_points("left", project(cal, X, "left"))
    pr = rig.rectify_points("right", project(cal, X, "right"))
    assert np.max(np.abs(pl[:, 1] - pr[:, 1])) < 0.01            # rectified: same rows
    Xr = rig.triangulate(pl, pl[:, 0] - pr[:, 0])
    Xl = unrectify_points(Xr, rig.R1)
    assert np.max(np.linalg.norm(Xl - X, axis=1)) < 2e-5          # < 0.02 mm
    # and back to raw left pixels
    assert np.max(np.abs(rig.unrectify_left(pl) - project(cal, X, "left"))) < 0.01


def test_rectified_identity_rig_and_bad_rectified_flag():
    cal = ideal_rig()
    rig = StereoRig(cal, rectified_input=True)
    assert rig.rectified_input and np.allclose(rig.R1, np.eye(3)) and abs(rig.B - 0.06) < 1e-12
    X = rig.triangulate([[320 + 60, 240]], [72.0])[0]
    assert np.allclose(X, [0.05, 0, 0.5])


def test_association_uses_rows_size_and_the_depth_gate():
    from types import SimpleNamespace as H

    cal = ideal_rig()
    rig = StereoRig(cal)
    st = StereoSettings()
    hand_l = H(palm_center=(300, 200), palm_radius=40, posture="open", extended_fingers=5)
    hand_r = H(palm_center=(228, 201), palm_radius=41, posture="open", extended_fingers=5)   # d = 72 -> 0.5 m
    wall_l = H(palm_center=(500, 300), palm_radius=90, posture="other", extended_fingers=0)
    wall_r = H(palm_center=(490, 300), palm_radius=90, posture="other", extended_fingers=0)  # d = 10 -> 3.6 m
    pairs = associate(rig, [hand_l, wall_l], [wall_r, hand_r], st)
    assert [(i, j) for i, j, *_ in pairs] == [(0, 1)]
    off_row = H(palm_center=(228, 260), palm_radius=40, posture="open", extended_fingers=5)
    assert associate(rig, [hand_l], [off_row], st) == []
    tiny = H(palm_center=(228, 200), palm_radius=10, posture="open", extended_fingers=5)
    assert associate(rig, [hand_l], [tiny], st) == []


FLAT_HAND = dict(outline_depth_m=0.0, center_from_tip_r=0.0)   # the procedural hand is flat: its outline lies on the palm's front


@pytest.mark.parametrize("source,tol", [("both", 2.5), ("palm", 1.5), ("outline", 6.0)])
@pytest.mark.parametrize("angles", [(0, 0, 0), (30, 0, 0), (0, 40, 10), (-35, 20, -15)])
def test_dense_palm_plane_recovers_a_tilted_palm(angles, source, tol):
    cal = ideal_rig()
    rig = StereoRig(cal)
    T = pose_matrix([0.02, 0.01, 0.5], *angles)
    left, right, truth = planar_hand_pair(cal, T, template=hand_template())
    # the right palm centre is 4 px off along its row (silhouettes differ between views): the plane fixes it
    hl, hr = truth_hands(cal, truth, right_offset_px=4.0)
    pl, pr = rig.rectify_points("left", [hl.palm_center])[0], rig.rectify_points("right", [hr.palm_center])[0]
    # outline only: the procedural hand's edges are antialiased against a background at another depth, the
    # mixed pixels are left out of the matching (outline_erode_px=1)
    st = StereoSettings(plane_source=source, outline_erode_px=1, **FLAT_HAND)
    sh = stereo_hand(rig, hl, hr, pl, pr, left, right, st)
    assert sh.plane_inliers > 50
    n = sh.plane_normal
    assert min(angle_deg(n, truth["palm_normal"]), angle_deg(-n, truth["palm_normal"])) < tol
    # naive triangulation is ~30 mm off; the plane puts the centre within a few mm (procedural outline bias)
    assert np.linalg.norm(sh.palm_center - truth["palm_center_m"]) < (0.002 if source == "palm" else 0.006)
    naive = rig.triangulate(pl, pl[0] - pr[0])[0]
    assert np.linalg.norm(naive - truth["palm_center_m"]) > 0.015
    tips = [p for p in sh.fingertips if p is not None]
    assert len(tips) == 5
    tip_err = max(np.linalg.norm(a - b) for a, b in zip(sh.fingertips, truth["fingertips_m"]))
    # exact matched detections; with outline samples the tips take their depth from the (procedural, antialiased)
    # finger edges around them
    assert tip_err < (1e-3 if source == "palm" else 0.03)


def test_dense_palm_plane_through_a_rotated_rig_is_reported_unrectified():
    cal = raw_rig(distortion=False)   # rendering by homography: no distortion, but a rotated, offset right camera
    rig = StereoRig(cal)
    T = pose_matrix([0.0, 0.02, 0.45], 20, -25, 5)
    left, right, truth = planar_hand_pair(cal, T, template=hand_template())
    hl, hr = truth_hands(cal, truth)
    pl, pr = rig.rectify_points("left", [hl.palm_center])[0], rig.rectify_points("right", [hr.palm_center])[0]
    # the textured palm disc is exact on this flat hand, so the check is sharp: R1 here is a ~2 deg rotation
    sh = stereo_hand(rig, hl, hr, pl, pr, left, right, StereoSettings(plane_source="palm", **FLAT_HAND))
    n = unrectify_points(sh.plane_normal, rig.R1)
    assert np.degrees(np.arccos((np.trace(rig.R1) - 1) / 2)) > 1.5
    assert min(angle_deg(n, truth["palm_normal"]), angle_deg(-n, truth["palm_normal"])) < 1.0
    assert np.linalg.norm(unrectify_points(sh.palm_center, rig.R1) - truth["palm_center_m"]) < 0.003


def test_disparity_plane_conversion_is_exact():
    cal = ideal_rig()
    rig = StereoRig(cal)
    n = np.array([0.3, -0.2, -0.93]); n /= np.linalg.norm(n)
    P0 = np.array([0.02, -0.01, 0.5])
    uv = np.array([[u, v] for u in range(280, 360, 8) for v in range(200, 280, 8)], float)
    rays = np.column_stack([(uv[:, 0] - 320) / 600, (uv[:, 1] - 240) / 600, np.ones(len(uv))])
    s = (P0 @ n) / (rays @ n)
    X = rays * s[:, None]
    d = 600 * 0.06 / X[:, 2]
    coef, inl = fit_disparity_plane(np.column_stack([uv, d]), 0.1)
    assert inl.all()
    point, normal = plane_from_disparity(rig, coef)
    assert angle_deg(normal, n) < 1e-6 or angle_deg(-normal, n) < 1e-6
    assert abs((point - P0) @ normal) < 1e-9


def test_outline_plane_is_moved_to_the_palm_front():
    cal = ideal_rig()
    rig = StereoRig(cal)
    T = pose_matrix([0.0, 0.0, 0.5], 10, 10, 0)
    left, right, truth = planar_hand_pair(cal, T, template=hand_template())
    hl, hr = truth_hands(cal, truth)
    pl, pr = rig.rectify_points("left", [hl.palm_center])[0], rig.rectify_points("right", [hr.palm_center])[0]
    kw = dict(plane_source="outline", outline_erode_px=1)
    flat = stereo_hand(rig, hl, hr, pl, pr, left, right, StereoSettings(outline_depth_m=0.0, **kw))
    moved = stereo_hand(rig, hl, hr, pl, pr, left, right, StereoSettings(outline_depth_m=0.012, **kw))
    n = truth["palm_normal"]                      # towards the camera
    assert abs((moved.palm_center - flat.palm_center) @ n - 0.012) < 0.002


def test_dense_disparity_is_empty_on_a_textureless_region():
    cal = ideal_rig()
    rig = StereoRig(cal)
    flat = np.full((480, 640, 3), 128, np.uint8)
    assert len(dense_palm_disparity(rig, flat, flat, (320, 240), 40, 72, StereoSettings())) == 0


def test_prior_plane_from_outlines_and_the_warped_sweep():
    from blender_handar.stereo import outline_prior_plane

    cal = ideal_rig()
    rig = StereoRig(cal)
    T = pose_matrix([0.0, 0.0, 0.45], 0, 45, 0)                     # strongly tilted: disparity varies a lot
    left, right, truth = planar_hand_pair(cal, T, template=hand_template())
    hl, hr = truth_hands(cal, truth)
    prior = outline_prior_plane(np.asarray(hl.contour, float), np.asarray(hr.contour, float))
    assert prior is not None
    # the prior plane's normal is already within a few degrees
    _, n_prior = plane_from_disparity(rig, prior)
    assert min(angle_deg(n_prior, truth["palm_normal"]), angle_deg(-n_prior, truth["palm_normal"])) < 6
    pl, pr = rig.rectify_points("left", [hl.palm_center])[0], rig.rectify_points("right", [hr.palm_center])[0]
    st = StereoSettings(dense_residual_px=4.0, outline_erode_px=1, **FLAT_HAND)
    sh = stereo_hand(rig, hl, hr, pl, pr, left, right, st)
    n = sh.plane_normal
    assert min(angle_deg(n, truth["palm_normal"]), angle_deg(-n, truth["palm_normal"])) < 3.0
    assert np.linalg.norm(sh.palm_center - truth["palm_center_m"]) < 0.004


def test_band_only_sweep_matches_the_full_sweep_on_the_band():
    from blender_handar.stereo import zncc_sweep

    cal = ideal_rig()
    rig = StereoRig(cal)
    T = pose_matrix([0.02, 0.0, 0.45], 15, -10, 0)
    left, right, truth = planar_hand_pair(cal, T, template=hand_template())
    hl, _ = truth_hands(cal, truth)
    cnt = np.asarray(hl.contour, np.float64)
    x0, y0 = np.floor(cnt.min(axis=0)).astype(int)
    x1, y1 = np.ceil(cnt.max(axis=0)).astype(int) + 1
    d0 = 600 * 0.06 / 0.45
    args = (rig, left, right, (x0, y0, x1, y1), d0 - 14, d0 + 14, 0.34, 7)
    full = zncc_sweep(*args, left_polygon=cnt)
    band = zncc_sweep(*args, left_polygon=cnt, only=True, band=2)
    inside = full["inside"].astype(np.uint8)
    ring = (inside & (1 - cv2.erode(inside, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5)), borderValue=0))) > 0
    assert ring.sum() > 50
    np.testing.assert_allclose(band["peak"][ring], full["peak"][ring], atol=1e-5)
    np.testing.assert_allclose(band["d"][ring & full["inner"]], full["d"][ring & full["inner"]], atol=1e-6)
    assert not band["inner"][~ring].any() and (band["peak"][~ring] == -1).all()


def test_weighted_plane_refinement_is_continuous_and_ignores_gross_outliers():
    # a hand that is not quite flat: a middle strip 1 px of disparity off the rest (near-equal consensus sets for a 0.6 px
    # RANSAC); plus 20 % gross mismatches. The refined plane averages the parts and ignores the mismatches.
    rng = np.random.default_rng(3)
    uv = np.column_stack([rng.uniform(200, 400, 400), rng.uniform(150, 350, 400)])
    d = 90 + 0.02 * uv[:, 0] - 0.01 * uv[:, 1] + np.where(np.abs(uv[:, 0] - 300) < 50, 1.0, 0.0)
    bad = rng.random(400) < 0.2
    d[bad] += rng.choice([-1, 1], bad.sum()) * rng.uniform(8, 15, bad.sum())
    samples = np.column_stack([uv, d])
    coef, _ = fit_disparity_plane(samples, 0.6, irls=5.0)
    ls, *_ = np.linalg.lstsq(np.column_stack([uv[~bad], np.ones((~bad).sum())]), d[~bad], rcond=None)
    at = np.array([300.0, 250.0, 1.0])
    assert abs(at @ coef - at @ ls) < 0.1          # between the two parts, not on one of them
    # removing a few samples moves the refined plane a little; RANSAC alone may jump to the other part
    coef2, _ = fit_disparity_plane(samples[10:], 0.6, irls=5.0)
    assert abs(at @ coef2 - at @ coef) < 0.05
    raw, _ = fit_disparity_plane(samples, 0.6)
    assert abs(at @ raw - at @ ls) > 0.2           # the plain consensus fit sits on one part


def test_palm_centre_is_moved_to_the_middle_of_the_palm_width():
    from blender_handar.stereo import _center_across

    rig = StereoRig(StereoCalibration.rectified_identity(np.array([[600.0, 0, 320], [0, 600, 240], [0, 0, 1]]), 0.06,
                                                         (640, 480)))
    z = 0.4
    # a palm 80 mm wide (x from -40 to 40 mm) running up the image, fingers beyond; a thumb sticking out sideways
    pts_m = [(-0.04, 0.05), (-0.04, 0.005), (-0.07, 0.003), (-0.07, -0.008), (-0.04, -0.01), (-0.04, -0.08),
             (0.04, -0.08), (0.04, 0.05)]
    cnt = np.array([[600 * x / z + rig.cx, 600 * y / z + rig.cy] for x, y in pts_m])
    normal = np.array([0.0, 0.0, -1.0])
    axis = np.array([0.0, -1.0, 0.0])
    r3 = 0.04                                        # palm radius: the palm is 2 radii wide
    off = np.array([0.012, 0.0, z])                  # the detector's centre 12 mm off the palm's middle
    c = _center_across(rig, cnt, off, normal, axis, r3)
    assert abs(c[0]) < 1e-3 and abs(c[1]) < 1e-9 and abs(c[2] - z) < 1e-9
    # an implausible width (a slice through merged fingers / a blob much wider than a palm): unchanged
    wide = cnt.copy()
    wide[:, 0] = (wide[:, 0] - rig.cx) * 3 + rig.cx
    assert np.allclose(_center_across(rig, wide, off * [3, 1, 1], normal, axis, r3), off * [3, 1, 1])
    leak = cnt.copy()  # a palm 2.5 radii wide (a background leak along one side): unchanged too
    leak[cnt[:, 0] > rig.cx, 0] += 600 * 0.0205 / z
    assert np.allclose(_center_across(rig, leak, off, normal, axis, r3), off)


def test_a_sideways_thumb_is_left_out_of_the_palm_plane_up_to_the_palm():
    from types import SimpleNamespace

    from blender_handar.stereo import _hand_axis

    rig = StereoRig(StereoCalibration.rectified_identity(np.array([[600.0, 0, 320], [0, 600, 240], [0, 0, 1]]), 0.06,
                                                         (640, 480)))
    pc, r = np.array([320.0, 240.0]), 40.0

    def covered(excl, p):
        return any(np.hypot(p[0] - ex, p[1] - ey) <= er for ex, ey, er in excl)

    def hand(thumb):
        tips = [thumb, (320.0, 100.0), (350.0, 105.0)]
        return SimpleNamespace(palm_center=tuple(pc), direction=(0.0, -1.0), thumb_index=0, fingertips=tips)

    # a full thumb sticking out sideways near the palm (2.5 r across, 0.3 r along the fingers): its outline up to
    # 0.7 r from the palm centre is left out, the fingers and the palm's other side are kept
    thumb = (320.0 - 2.5 * r, 240.0 - 0.3 * r)
    direction, excl = _hand_axis(rig, hand(thumb), pc, r, StereoSettings())
    assert np.allclose(direction, [0.0, -1.0])
    u = (np.array(thumb) - pc) / np.linalg.norm(np.array(thumb) - pc)
    base = pc + 0.5 * r * u                          # the thumb's root, 0.5 r from the palm centre
    assert covered(excl, thumb) and covered(excl, base)
    assert not covered(excl, (320.0, 100.0)) and not covered(excl, (320.0 + r, 240.0)) and not covered(excl, pc)
    # the older exclusion (half way to the centre) stops short of the root: thumb_to_r 0 keeps it
    _, old = _hand_axis(rig, hand(thumb), pc, r, StereoSettings(thumb_to_r=0.0))
    assert covered(old, thumb) and not covered(old, base)
    # a 'thumb' far along the fingers (a misread finger): only the short exclusion
    _, up = _hand_axis(rig, hand((320.0 - 1.5 * r, 240.0 - 2.5 * r)), pc, r, StereoSettings())
    assert len(up) == 3
