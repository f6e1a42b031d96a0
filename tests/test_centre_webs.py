"""The open hand's palm centre from its finger webs and palm width (stereo._center_from_webs, _mid_mean)."""

import numpy as np

from blender_handar.calibration import StereoCalibration
from blender_handar.stereo import StereoRig, _center_from_webs, _mid_mean

F, Z = 600.0, 0.4
R3 = 0.04  # palm radius: the palm body below is 2 radii (80 mm) wide


def _rig():
    return StereoRig(StereoCalibration.rectified_identity(np.array([[F, 0, 320], [0, F, 240], [0, 0, 1]]), 0.06,
                                                          (640, 480)))


def _px(rig, pts):
    """(across a, along b) metres on a fronto-parallel palm at depth Z (+b = up the image) -> rectified pixels."""
    return np.array([[F * a / Z + rig.cx, -F * b / Z + rig.cy] for a, b in pts])


def _hand(webs=(-0.005, 0.0, 0.0), tips=(0.06, 0.08, 0.075, 0.07)):
    """A flat right hand: palm body 80 mm wide from the wrist (b = -0.09) up to the finger webs (little-ring,
    ring-middle, middle-index at ``webs``), four straight fingers up to ``tips``; the thumb's tip out to the side."""
    w1, w2, w3 = webs
    h1, h2, h3, h4 = tips
    outline = [(-0.04, -0.09), (-0.04, h1), (-0.022, h1), (-0.022, w1), (-0.018, w1), (-0.018, h2), (-0.002, h2),
               (-0.002, w2), (0.002, w2), (0.002, h3), (0.018, h3), (0.018, w3), (0.022, w3), (0.022, h4),
               (0.04, h4), (0.04, -0.09)]
    valleys = [(-0.02, w1), (0.0, w2), (0.02, w3), (0.05, -0.045)]   # the last: thumb-index, a radius lower
    fingertips = [(-0.031, h1), (-0.01, h2), (0.01, h3), (0.031, h4), (0.075, -0.04)]  # thumb last
    return outline, valleys, fingertips


def _run(rig, outline, valleys, tips, thumb=4, far=None, start=(0.005, -0.02)):
    normal = np.array([0.0, 0.0, -1.0])
    axis = np.array([0.0, -1.0, 0.0])          # +Y: up the image
    centre = np.array([start[0], -start[1], Z])
    return _center_from_webs(rig, _px(rig, outline), _px(rig, valleys), _px(rig, tips), thumb, centre, normal,
                             axis, R3, 0.6, far=far)


def test_centre_is_a_fixed_share_of_the_palm_width_below_the_deepest_web():
    rig = _rig()
    outline, valleys, tips = _hand()
    for start in ((0.005, -0.02), (0.005, -0.045), (-0.01, 0.0)):   # wherever the detector's centre was ...
        c = _run(rig, outline, valleys, tips, start=start)
        # ... 0.6 x 80 mm below the deepest web (-5 mm), on the plane; unchanged across the hand
        assert c is not None
        assert abs(c[1] - (0.005 + 0.6 * 0.08)) < 1e-4, c
        assert abs(c[0] - start[0]) < 1e-9 and abs(c[2] - Z) < 1e-9
    # the thumb-index valley is not a finger web, named thumb or not (it lies a palm radius below the webs)
    c2 = _run(rig, outline, valleys, tips, thumb=None)
    assert c2 is not None and abs(c2[1] - (0.005 + 0.6 * 0.08)) < 1e-4
    # a wider palm puts the centre further below the webs
    wide = [(a * 1.2 if abs(a) > 0.039 else a, b) for a, b in outline]
    c3 = _run(rig, wide, valleys, tips)
    assert c3 is not None and abs(c3[1] - (0.005 + 0.6 * 0.096)) < 1e-4


def test_no_centre_without_two_webs_or_with_fingers_too_short_for_the_palm():
    rig = _rig()
    outline, valleys, tips = _hand()
    assert _run(rig, outline, valleys[:1] + valleys[3:], tips) is None   # one finger web (fingers held together)
    far = np.array([-0.01, -0.08, Z])                                    # the middle fingertip, 8 cm up
    assert _run(rig, outline, valleys, tips, far=far) is not None        # an 80 mm finger on an 80 mm palm
    # webs filled 50 mm up (a skin-coloured background between the fingers): their neighbouring fingertips only
    # 10-25 mm beyond them (0.25-0.6 palm radii): at most one counts as a web
    outline, valleys, tips = _hand(webs=(0.05, 0.05, 0.05))
    assert _run(rig, outline, valleys, tips) is None
    # longer fingers next to them (45-55 mm), but the far end 55 mm beyond the deepest web on an 80 mm palm:
    # too short a middle finger - counted only when nobody says where the far end is
    outline, valleys, tips = _hand(webs=(0.035, 0.035, 0.035), tips=(0.08, 0.09, 0.085, 0.08))
    assert _run(rig, outline, valleys, tips) is not None
    assert _run(rig, outline, valleys, tips, far=np.array([-0.01, -0.09, Z])) is None
    assert _run(rig, outline, valleys, tips, far=np.array([-0.01, -0.11, Z])) is not None   # 75 mm: counts


def test_mid_mean_is_robust_and_moves_by_small_steps():
    assert _mid_mean([1.0]) == 1.0
    assert abs(_mid_mean([1.0, 2.0, 3.0, 100.0]) - 2.5) < 1e-12      # an outlier left out
    # values from two states (a web that comes and goes): the mean of the middle half shifts gradually as the
    # share changes, where a median jumps from one state to the other
    a, b = 118.0, 121.4
    seq = [[a] * (10 - k) + [b] * k for k in range(11)]
    steps = np.abs(np.diff([_mid_mean(s) for s in seq]))
    assert steps.max() < 0.5 * (b - a)
    assert np.abs(np.diff([np.median(s) for s in seq])).max() >= 0.5 * (b - a)


def test_centre_seen_on_the_mid_plane_moves_to_the_front_along_the_normal_not_the_ray():
    from blender_handar.stereo import _front_from_mid

    a = np.radians(40.0)
    n = np.array([np.sin(a), 0.0, -np.cos(a)])       # a palm tilted by 40 deg about the image's vertical
    M = np.array([0.05, 0.02, 0.45])                 # the silhouette's point on the mid-plane
    d = 0.0085
    shift = d * n                                    # n points towards the camera here (n @ M < 0)
    assert n @ M < 0
    P = M * (float(n @ (M + shift)) / float(n @ M))  # its view ray meets the front plane here ...
    assert abs(n @ P - n @ (M + shift)) < 1e-12
    assert np.linalg.norm((P - M) - (P - M) @ n * n) > 0.5 * d * np.tan(a)   # ... a good way to the side
    Q = _front_from_mid(P, n, shift)
    assert np.allclose(Q, M + shift, atol=1e-12)     # the same point of the palm, half a thickness out
    # a palm facing the camera square on: the ray and the normal agree
    n0 = np.array([0.0, 0.0, -1.0])
    P0 = np.array([0.0, 0.0, 0.4])
    assert np.allclose(_front_from_mid(P0, n0, d * n0), P0)
