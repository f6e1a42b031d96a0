"""The palm's +Y through the middle finger's base (stereo._middle_base, _axis_through_middle)."""

import math
from types import SimpleNamespace

import numpy as np

from blender_handar.calibration import StereoCalibration
from blender_handar.stereo import StereoRig, _axis_through_middle, _middle_base

F, Z = 600.0, 0.4
R3 = 0.04  # palm radius (m)
NORMAL = np.array([0.0, 0.0, -1.0])


def _rig():
    return StereoRig(StereoCalibration.rectified_identity(np.array([[F, 0, 320], [0, F, 240], [0, 0, 1]]), 0.06,
                                                          (640, 480)))


# a flat open hand in its own coordinates (a across, b along +Y from the palm centre, metres); the thumb at -a.
# The fingers lean 10 mm towards the thumb (their tips' order across the hand still follows their angle about the
# palm centre); the thumb-index valley lies lower than the three finger webs.
WEBS = [(-0.011, 0.05), (0.011, 0.05), (0.031, 0.043)]           # index-middle, middle-ring, ring-little
THUMB_WEB = (-0.035, 0.01)
TIPS = [(-0.085, -0.01), (-0.055, 0.12), (-0.01, 0.135), (0.03, 0.128), (0.065, 0.105)]  # thumb first
BASE = (0.0, 0.05)  # the middle finger's base: between its two webs


def _frame(theta_deg, centre=(0.01, 0.0)):
    """Hand coordinates -> camera points: the palm fronto-parallel at depth Z, +Y turned ``theta_deg`` clockwise
    from up the image."""
    t = math.radians(theta_deg)
    yv = np.array([math.sin(t), -math.cos(t), 0.0])
    av = np.array([math.cos(t), math.sin(t), 0.0])
    c3 = np.array([centre[0], centre[1], Z])
    return (lambda pts, mirror=1.0: np.array([c3 + mirror * a * av + b * yv for a, b in pts])), c3, yv, av


def _px(P):
    P = np.asarray(P, np.float64).reshape(-1, 3)
    return np.column_stack([F * P[:, 0] / P[:, 2] + 320, F * P[:, 1] / P[:, 2] + 240])


def _turn(v, deg):
    t = math.radians(deg)
    return np.array([v[0] * math.cos(t) - v[1] * math.sin(t), v[0] * math.sin(t) + v[1] * math.cos(t), 0.0])


def test_middle_base_between_its_webs_for_either_side_and_a_rough_axis():
    rig = _rig()
    for mirror in (1.0, -1.0):              # the thumb on either side: left or right hand, palm or back in view
        for theta in (0.0, 25.0, -30.0):
            to3, c3, yv, av = _frame(theta)
            valleys = _px(to3([THUMB_WEB] + WEBS, mirror))
            tips = _px(to3(TIPS, mirror))
            for err in (0.0, 8.0, -8.0):    # the detector's +Y a few degrees off
                b = _middle_base(rig, valleys, tips, 0, c3, NORMAL, _turn(yv, err), R3)
                assert b is not None
                assert float(np.linalg.norm(b - to3([BASE], mirror)[0])) < 1e-6, (mirror, theta, err, b)
            # fingertips in a different order in the list: the same base (the thumb named by its index)
            perm = [3, 1, 0, 4, 2]
            b2 = _middle_base(rig, valleys[::-1], tips[perm], perm.index(0), c3, NORMAL, yv, R3)
            assert b2 is not None and float(np.linalg.norm(b2 - to3([BASE], mirror)[0])) < 1e-6


def test_middle_base_needs_the_thumb_four_fingers_and_both_webs():
    rig = _rig()
    to3, c3, yv, av = _frame(10.0)
    valleys = _px(to3([THUMB_WEB] + WEBS))
    tips = _px(to3(TIPS))
    assert _middle_base(rig, valleys, tips, None, c3, NORMAL, yv, R3) is None        # no thumb: which side?
    assert _middle_base(rig, valleys, tips[:4], 0, c3, NORMAL, yv, R3) is None       # three fingers
    assert _middle_base(rig, _px(to3([THUMB_WEB, WEBS[1], WEBS[2]])), tips, 0, c3, NORMAL, yv, R3) is None
    two = tips.copy()
    two[2] = two[1] + 2.0                                                            # one finger seen twice
    assert _middle_base(rig, valleys, two, 0, c3, NORMAL, yv, R3) is None


def _detector_hand(to3, c3, yv, av, theta, shift_m):
    """The detector's view: its palm centre ``shift_m`` across towards the thumb, its direction from where the arm
    (on the palm's true axis) enters through the bottom border to that centre."""
    c_true = _px(c3)[0]
    d = _px(c3 + 0.01 * yv)[0] - c_true
    d /= np.linalg.norm(d)
    entry = c_true - d * (479.0 - c_true[1]) / -d[1]          # the true axis line at the bottom border
    c_det = _px(c3 - shift_m * av)[0]
    direction = (c_det - entry) / np.linalg.norm(c_det - entry)
    return SimpleNamespace(palm_center=tuple(c_det), direction=tuple(direction),
                           valleys=[tuple(p) for p in _px(to3([THUMB_WEB] + WEBS))],
                           fingertips=[tuple(p) for p in _px(to3(TIPS))], thumb_index=0)


def _lift(uv):
    return np.array([(uv[0] - 320) / F * Z, (uv[1] - 240) / F * Z, Z])


def _deg(u, v):
    return math.degrees(math.acos(max(-1.0, min(1.0, float(u @ v) / np.linalg.norm(u) / np.linalg.norm(v)))))


def test_axis_through_the_middle_base_undoes_a_centre_pulled_towards_the_thumb():
    rig = _rig()
    for theta in (0.0, 12.0, -12.0):
        to3, c3, yv, av = _frame(theta)
        hand = _detector_hand(to3, c3, yv, av, theta, 0.008)
        d = np.asarray(hand.direction)
        old = _lift(np.asarray(hand.palm_center) + 10 * d) - _lift(np.asarray(hand.palm_center))
        old /= np.linalg.norm(old)
        assert _deg(old, yv) > 2.0                                # the detector's +Y: tilted by the centre's error
        new, through, base = _axis_through_middle(rig, hand, c3, NORMAL, old, R3, 20.0)
        assert through is not None and np.allclose(new, through)
        # the middle finger's base lies on the true +Y line through the true centre (stereo_hand puts the palm
        # centre across the hand there: StereoSettings.center_on_middle)
        assert abs(float((base - c3) @ np.cross(yv, NORMAL))) < 5e-4
        assert _deg(new, yv) < 0.2, (theta, _deg(new, yv))
        assert abs(float(new @ NORMAL)) < 1e-9                    # on the palm plane
        # beyond the allowed turn, or without the webs: the detector's direction stays
        same, none, _ = _axis_through_middle(rig, hand, c3, NORMAL, old, R3, 1.0)
        assert none is None and np.allclose(same, old)
        hand.thumb_index = None
        same, none, base = _axis_through_middle(rig, hand, c3, NORMAL, old, R3, 20.0)
        assert none is None and base is None and np.allclose(same, old)
