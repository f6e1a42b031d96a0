"""A clean open hand's +Y (towards the middle finger) flipping in one frame is a misread, not the hand
(TrackerSettings.axis_flip_deg): the last +Y is kept until the new direction holds axis_jump_frames frames."""
import copy

import numpy as np

from blender_handar.commands.bench import hand_template, ideal_rig, planar_hand_pair, pose_matrix, truth_hands
from blender_handar.pose import rotation_angle_deg
from blender_handar.stereo import StereoSettings
from blender_handar.tracker import Tracker, TrackerSettings
from tests.helpers import Scripted

FPS = 30.0
TEMPLATE = hand_template()


def _flipped_run(n, flip_from, tip_r=0.0, **kw):
    """A still clean open hand (open, 5 fingers) whose detected wrist->fingers direction turns by 180 deg from
    frame ``flip_from`` on (as when the other hand's fingers at the palm make the silhouette's far end)."""
    cal = ideal_rig()
    left, right, truth = planar_hand_pair(cal, pose_matrix([0.0, 0.0, 0.5], -10, 15, 0), template=TEMPLATE)
    sl, sr = [], []
    for k in range(n):
        hl, hr = truth_hands(cal, truth)
        hl, hr = copy.copy(hl), copy.copy(hr)
        if k >= flip_from:
            hl.direction = (-hl.direction[0], -hl.direction[1])
        assert hl.posture == "open" and int(hl.extended_fingers) >= 5
        sl.append([hl])
        sr.append([hr])
    st = TrackerSettings(smoothing=False, axis_jump_frames=4,
                         stereo=StereoSettings(outline_depth_m=0.0, center_from_tip_r=tip_r), **kw)
    tr = Tracker(cal, st, detector=(Scripted(sl), Scripted(sr)))
    res = [tr.process(left, right, k / FPS) for k in range(n)]
    return [np.array(r.anchor.raw_camera_from_palm) for r in res]


def _y_deg(a, b):
    return float(np.degrees(np.arccos(np.clip(a[:3, 1] @ b[:3, 1], -1.0, 1.0))))


def test_clean_open_hand_axis_flip_keeps_the_last_axis_until_it_holds():
    T = _flipped_run(10, 4)
    assert rotation_angle_deg(T[3], T[0]) < 1.0
    assert _y_deg(T[4], T[3]) < 5.0                  # the flipped +Y is not taken at once
    assert _y_deg(T[6], T[3]) < 5.0
    assert _y_deg(T[9], T[3]) > 150.0                # ... but a direction that holds (4 frames here) is


def test_axis_flip_guard_off_takes_the_flip_at_once():
    T = _flipped_run(6, 4, axis_flip_deg=0.0)
    assert _y_deg(T[4], T[3]) > 150.0


def test_axis_flip_keeps_the_position_the_centre_rule_measured_from_the_wrong_end():
    # the far-end centre rule runs along +Y: with +Y flipped it counts from the wrist end (the centre moves)
    kept = _flipped_run(7, 4, tip_r=2.6)
    free = _flipped_run(7, 4, tip_r=2.6, axis_jump_position="none")
    assert np.linalg.norm(free[5][:3, 3] - free[3][:3, 3]) > 0.005
    assert np.linalg.norm(kept[5][:3, 3] - kept[3][:3, 3]) < 0.002
    assert _y_deg(kept[5], kept[3]) < 5.0 and _y_deg(free[5], free[3]) < 5.0
