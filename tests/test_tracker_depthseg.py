"""Depth-gated segmentation: the colour model is learnt from what is near, so a skin-coloured wall far behind the
hand is not segmented, and the tracker finds the hand end to end (real perception, procedural stereo pair)."""

import cv2
import numpy as np

from blender_handar.commands.bench import SKIN_BGR, background, hand_template, ideal_rig, planar_hand_pair, \
    pose_matrix
from blender_handar.stereo import StereoRig
from blender_handar.tracker import DepthSegmenter, Tracker, TrackerSettings


def scene():
    cal = ideal_rig()
    bg = background(640, 480, 0)
    rng = np.random.default_rng(5)
    wall = np.clip(np.array(SKIN_BGR, np.float32) * (1 + 0.05 * rng.normal(size=(480, 200, 1))), 0, 255)
    bg[:, 440:640] = wall.astype(np.uint8)          # a skin-coloured door on the right, far away (bg shifts 8 px)
    T = pose_matrix([-0.05, 0.0, 0.45], 10, 15, 0)
    left, right, truth = planar_hand_pair(cal, T, template=hand_template(), bg=bg)
    return cal, left, right, truth


def test_depth_gated_masks_keep_the_hand_and_drop_the_far_wall():
    cal, left, right, truth = scene()
    seg = DepthSegmenter(StereoRig(cal))
    ml, mr = seg.masks(left, right)
    ml = cv2.resize(ml, (640, 480), interpolation=cv2.INTER_NEAREST)      # work resolution -> input
    mr = cv2.resize(mr, (640, 480), interpolation=cv2.INTER_NEAREST)
    # hand pixels: the rendered hand region (where the views differ from the background)
    u, v = (600 * truth["palm_center_m"][:2] / truth["palm_center_m"][2] + [320, 240]).astype(int)
    assert ml[v - 10:v + 10, u - 10:u + 10].mean() > 200           # the palm is in the mask
    assert ml[:, 560:].mean() < 10 and mr[:, 560:].mean() < 10      # the wall is not
    # the tracker (depth segmentation, default) reports the anchor with a pose
    # end to end the palm centre of this flat, non-anatomical hand is ~3 cm off (the detector's distance-transform
    # centre sits near the knuckles); depth (z) is what the stereo part gets right
    tr = Tracker(cal, TrackerSettings())
    a = tr.process(left, right, 0.0).anchor
    assert a is not None and a.camera_from_palm is not None
    assert np.linalg.norm(np.array(a.palm_center_m) - truth["palm_center_m"]) < 0.045
    assert abs(a.palm_center_m[2] - truth["palm_center_m"][2]) < 0.012


def test_nothing_near_gives_no_masks():
    cal = ideal_rig()
    bg = background(640, 480, 1)
    seg = DepthSegmenter(StereoRig(cal))
    assert seg.masks(bg, np.roll(bg, -8, axis=1)) is None


def _two_hands(cal, T_far, T_near):
    from blender_handar.commands.bench import render_plane

    tex, alpha, A, _ = hand_template()
    bg = background(640, 480, 2)
    out = []
    R = np.eye(4)
    R[:3, :3], R[:3, 3] = cal.R, np.asarray(cal.T).reshape(3)
    for K, M, b in ((cal.K1, np.eye(4), bg), (cal.K2, R, np.roll(bg, -8, axis=1))):
        img = render_plane(K, M @ T_far, tex, alpha, A, (640, 480), b)
        out.append(render_plane(K, M @ T_near, tex, alpha, A, (640, 480), img))
    return out


def test_touching_hands_at_different_depths_are_split_and_one_tilted_hand_is_not():
    cal = ideal_rig()
    seg = DepthSegmenter(StereoRig(cal))
    # the near hand (0.36 m) overlaps the far one (0.50 m) in the image: one blob by colour
    left, right = _two_hands(cal, pose_matrix([-0.06, 0.0, 0.50]), pose_matrix([0.05, 0.06, 0.36], 0, 0, 60))
    ml, _ = seg.masks(left, right)
    n, _, st, _ = cv2.connectedComponentsWithStats((ml > 0).astype(np.uint8))
    assert sum(a > 0.02 * ml.size for a in st[1:, cv2.CC_STAT_AREA]) >= 2
    seg.split_depth_px = 0.0
    ml0, _ = seg.masks(left, right)
    n0, _, st0, _ = cv2.connectedComponentsWithStats((ml0 > 0).astype(np.uint8))
    assert sum(a > 0.02 * ml0.size for a in st0[1:, cv2.CC_STAT_AREA]) == 1     # without the split: merged
    # a single strongly tilted hand spans depths but is one hand
    seg = DepthSegmenter(StereoRig(cal))
    left, right, _ = planar_hand_pair(cal, pose_matrix([0.0, 0.0, 0.42], 0, 50, 0), template=hand_template())
    ml, _ = seg.masks(left, right)
    n, _, st, _ = cv2.connectedComponentsWithStats((ml > 0).astype(np.uint8))
    assert sum(a > 0.02 * ml.size for a in st[1:, cv2.CC_STAT_AREA]) == 1


def test_depth_reuse_between_full_passes_keeps_the_hand():
    cal, left, right, truth = scene()
    seg = DepthSegmenter(StereoRig(cal))
    seg.interval = 2
    full = seg.masks(left, right, refresh=True)
    assert not seg.last_cached
    reused = seg.masks(left, right, refresh=False)       # the depth of the last pass, gate widened a little
    assert seg.last_cached
    for a, b in zip(full, reused):
        inter = np.logical_and(a > 0, b > 0).sum()
        assert inter > 0.95 * (a > 0).sum() and (b > 0).sum() < 1.1 * (a > 0).sum()
    seg.masks(left, right, refresh=False)                 # interval 2: the next one is a full pass again
    assert not seg.last_cached
    seg.masks(left, right, refresh=True)
    assert not seg.last_cached


def test_outline_hands_give_the_right_view_outline_and_palm_disc():
    from blender_handar.tracker import outline_hands

    m = np.zeros((160, 213), np.uint8)
    cv2.circle(m, (60, 80), 20, 255, -1)                  # a "palm" ...
    cv2.rectangle(m, (55, 20), (65, 80), 255, -1)         # ... with a "finger"
    cv2.circle(m, (170, 80), 3, 255, -1)                  # a speck: far too small next to it
    hs = outline_hands(m)
    assert len(hs) == 1
    h = hs[0]
    assert abs(h.palm_center[0] - 60) <= 2 and abs(h.palm_center[1] - 80) <= 3 and 18 <= h.palm_radius <= 21
    assert h.contour[:, 1].min() <= 21 and h.posture is None and h.fingertips == []
    h3 = h.scaled(3.0)
    assert abs(h3.palm_radius - 3 * h.palm_radius) < 1e-9 and h3.contour[:, 1].min() == 3 * h.contour[:, 1].min()


def test_masks_on_the_gate_box_equal_the_whole_frame_masks():
    # the colour/gate work runs on the gate's bounding box only (and the reduction on its rows): the masks must be
    # the same as over the whole frame, on fresh and on reused-depth pairs, with two hands and a far wall
    cal, left, right, _ = scene()
    l2, r2 = _two_hands(cal, pose_matrix([-0.06, 0.0, 0.50]), pose_matrix([0.05, 0.06, 0.36], 0, 0, 60))
    a, b = DepthSegmenter(StereoRig(cal)), DepthSegmenter(StereoRig(cal))
    b.roi = False
    a.interval = b.interval = 3
    for i, (l, r) in enumerate([(left, right), (left, right), (l2, r2), (l2, r2), (l2, r2)]):
        ma, mb = a.masks(l, r, refresh=i in (0, 2)), b.masks(l, r, refresh=i in (0, 2))
        assert a.last_cached == b.last_cached == (i in (1, 3, 4))
        assert all((x > 0).sum() > 500 and np.array_equal(x, y) for x, y in zip(ma, mb))


def test_a_hand_in_the_left_third_of_the_picture_is_near():
    # StereoSGBM gives no disparity in its first numDisparities columns (the left ~30 % at 160 px wide) unless the
    # views are padded (pad_left, on by default): a hand there must then still be found
    cal = ideal_rig()
    T = pose_matrix([-0.17, 0.0, 0.45], 0, 10, 0)                   # palm centre at u ~ 93 px (low-res ~ 23)
    left, right, truth = planar_hand_pair(cal, T, template=hand_template(), bg=background(640, 480, 3))
    u, v = (600 * truth["palm_center_m"][:2] / truth["palm_center_m"][2] + [320, 240]).astype(int)
    assert u < 120
    seg = DepthSegmenter(StereoRig(cal))
    seg.pad_left = True
    ms = seg.masks(left, right)
    assert ms is not None
    ml = cv2.resize(ms[0], (640, 480), interpolation=cv2.INTER_NEAREST)
    assert ml[v - 10:v + 10, u - 10:u + 10].mean() > 200


def test_pad_left_leaves_the_picture_right_of_the_band_alone():
    # pad_left fills only the blind band (its own SGBM on the left strip): a hand right of the band and a far
    # background give the same masks, bit for bit, with and without it; a hand in the band is found only with it
    cal = ideal_rig()
    bg = background(640, 480, 3)
    left, right, _ = planar_hand_pair(cal, pose_matrix([0.02, 0.0, 0.45], 0, 10, 0), template=hand_template(), bg=bg)
    a, b = DepthSegmenter(StereoRig(cal)), DepthSegmenter(StereoRig(cal))
    assert b.pad_left  # on by default
    a.pad_left = False
    ma, mb = a.masks(left, right), b.masks(left, right)
    assert (ma[0] > 0).sum() > 500 and all(np.array_equal(x, y) for x, y in zip(ma, mb))
    left, right, _ = planar_hand_pair(cal, pose_matrix([-0.17, 0.0, 0.45], 0, 10, 0), template=hand_template(), bg=bg)
    a.hist = b.hist = None
    ma, mb = a.masks(left, right), b.masks(left, right)
    assert mb is not None and (mb[0] > 0).sum() > 300
    assert ma is None or (ma[0] > 0).sum() < 0.5 * (mb[0] > 0).sum()
