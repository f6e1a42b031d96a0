"""Hand features and posture rules (blender_handar/perception/features.py, posture.py) on hand-drawn masks with
known finger counts, palm centre and thumb side, robustness on degenerate masks, and accuracy on a fixed subsample
of the real silhouettes (threshold = the level measured by tools/bench_features.py)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from blender_handar.perception import HandDetector, analyse_mask
from blender_handar.perception.posture import classify

ROOT = Path(__file__).resolve().parents[1]


def draw(n=5, size=(480, 640), c=(320, 260), R=40, up=(0.0, -1.0), spread=20.0, together=False, thumb=True,
         arm=True, finger_w=0.45, finger_len=2.0, thumb_side=-1, arm_len=6.0, anatomic=False):
    """A hand mask: palm ellipse (half width R, half length 1.1 R) centred at ``c``; ``n`` fingers in total (the
    thumb first when ``thumb``) as capsules ``finger_w`` R wide and ``finger_len`` R long from the knuckle line,
    fanned by ``spread`` degrees or side by side (``together``); the thumb sticks out at 65 degrees on the
    ``thumb_side`` (-1 = image left for a hand pointing up); a forearm (1.4 R wide) runs ``arm_len`` R below.
    ``anatomic``: the palm is a rounded box from 1.0 R above to 1.2 R below ``c`` (the heel of the hand), the
    wrist 1.4 R wide there and the forearm widening to 1.7 R, as on real hands."""
    m = np.zeros(size, np.uint8)
    u = np.array(up, np.float64) / np.hypot(*up)
    sx = np.array([-u[1], u[0]])  # image right for a hand pointing up
    C = np.array(c, np.float64)
    ang = math.degrees(math.atan2(u[1], u[0])) + 90.0
    if anatomic:
        P = lambda a, b: (C + a * sx * R + b * u * R)  # noqa: E731
        poly = [P(-1, 0.8), P(1, 0.8), P(1, -0.9), P(0.7, -1.2), P(-0.7, -1.2), P(-1, -0.9)]
        cv2.fillPoly(m, [np.round(poly).astype(np.int32)], 255)
        if arm:
            poly = [P(-0.7, -1.2), P(0.7, -1.2), P(0.85, -arm_len), P(-0.85, -arm_len)]
            cv2.fillPoly(m, [np.round(poly).astype(np.int32)], 255)
        arm = False
    else:
        cv2.ellipse(m, (int(C[0]), int(C[1])), (int(R), int(1.1 * R)), ang, 0, 360, 255, -1)
    if arm:
        p1 = C - u * arm_len * R
        cv2.line(m, tuple(int(v) for v in C - 0.6 * R * u), tuple(int(v) for v in p1), 255, int(1.4 * R))
    w = max(1, int(round(finger_w * R)))
    nf = n - (1 if thumb and n > 0 else 0)
    for i in range(nf):
        if together:
            off = (i - (nf - 1) / 2) * finger_w * R * 0.98
            base = C + u * 0.9 * R + sx * off
            d = u
        else:
            a = math.radians((i - (nf - 1) / 2) * spread)
            d = u * math.cos(a) + sx * math.sin(a)
            base = C + u * 0.8 * R + sx * (i - (nf - 1) / 2) * 0.45 * R
        tip = base + d * finger_len * R
        cv2.line(m, tuple(int(v) for v in base), tuple(int(v) for v in tip), 255, w)
    if thumb and n > 0:
        a = math.radians(65.0 * thumb_side)
        d = u * math.cos(a) + sx * math.sin(a)
        base = C + sx * thumb_side * 0.6 * R
        tip = base + d * 1.6 * R
        cv2.line(m, tuple(int(v) for v in base), tuple(int(v) for v in tip), 255, int(round(0.55 * R)))
    return m


@pytest.mark.parametrize("n", [0, 1, 2, 3, 4, 5])
def test_fanned_fingers_counted(n):
    hand = analyse_mask(draw(n, thumb=n == 5))
    assert hand is not None
    assert hand.extended_fingers == n
    assert len(hand.fingertips) == n
    assert hand.direction[1] < -0.8  # fingers up, the wrist below


@pytest.mark.parametrize("R", [6, 12, 90])
def test_count_is_scale_independent(R):
    h, w = int(14 * R), int(12 * R)
    m = draw(5, size=(h, w), c=(w // 2, int(6 * R)), R=R, arm_len=10)
    hand = analyse_mask(m)
    assert hand is not None and hand.extended_fingers == 5
    assert abs(hand.palm_radius - R) < 0.35 * R


@pytest.mark.parametrize("up", [(1.0, 0.0), (-0.7, -0.7), (0.0, 1.0)])
def test_rotated_hand_with_arm_from_the_border(up):
    m = draw(3, thumb=False, up=up, c=(320, 240), R=35)
    hand = analyse_mask(m)
    assert hand.extended_fingers == 3
    u = np.array(up) / np.hypot(*up)
    assert float(np.dot(hand.direction, u)) > 0.8


@pytest.mark.parametrize("n", [2, 3, 4])
def test_fingers_held_together_count_by_width(n):
    hand = analyse_mask(draw(n, thumb=False, together=True))
    assert hand.extended_fingers == n
    assert len(hand.fingertips) == n


def test_open_hand_fingers_together_is_open_and_thumb_counts():
    m = draw(5, together=True)
    hand = analyse_mask(m)
    assert hand.extended_fingers == 5
    assert classify(hand)[0] == "open"
    hands = HandDetector().hands_from_mask(m)
    assert hands and hands[0].posture == "open"


def test_palm_centre_is_the_palm_not_the_knuckles():
    # fingers held together (a block about 0.9 palm widths wide) on an anatomic palm, arm from the bottom border:
    # the reported palm centre stays on the palm (within half a palm radius of the ellipse's centre), not at the
    # knuckle line 1.1 R above it; the block counts 4 fingers
    C, R = (320, 300), 40
    m = draw(4, c=C, R=R, thumb=False, together=True, anatomic=True)
    hand = analyse_mask(m)
    assert hand.extended_fingers == 4
    err = math.hypot(hand.palm_center[0] - C[0], hand.palm_center[1] - C[1])
    assert err < 0.5 * R, err
    assert hand.palm_center[1] > C[1] - 0.8 * R
    assert abs(hand.palm_radius - R) < 0.25 * R
    # spread fingers, thumb out, no forearm: the palm circle itself
    hand = analyse_mask(draw(5, c=C, R=R, arm=False))
    assert math.hypot(hand.palm_center[0] - C[0], hand.palm_center[1] - C[1]) < 0.3 * R


def test_forearm_cut_and_palm_stays_on_the_palm():
    m = draw(4, c=(300, 200), R=40, up=(-0.5, -0.87), arm_len=12)  # long arm to the bottom-right
    hand = analyse_mask(m)
    assert hand.extended_fingers == 4
    assert math.hypot(hand.palm_center[0] - 300, hand.palm_center[1] - 200) < 0.5 * 40
    # the reported outline stops at the wrist
    assert hand.bbox[1] + hand.bbox[3] < 200 + 3 * 40


def test_hand_cut_by_the_border():
    m = draw(5, c=(320, 150), R=40)
    m[:40] = 0  # fingertips leave the picture at the top
    hand = analyse_mask(m)
    assert hand is not None and hand.direction[1] < 0
    assert hand.extended_fingers >= 4
    m2 = draw(3, thumb=False, c=(25, 300), R=45)  # half outside the left border
    assert analyse_mask(m2) is not None


def test_thumb_and_handedness_from_the_thumb_side():
    # palm towards the camera, fingers up: a left hand shows its thumb on the image left
    hand = analyse_mask(draw(5, thumb_side=-1))
    assert hand.thumb_index is not None and hand.fingertip_names[hand.thumb_index] == "thumb"
    assert hand.fingertips[hand.thumb_index][0] < hand.palm_center[0]
    assert hand.handedness == "left"
    mirrored = analyse_mask(cv2.flip(draw(5, thumb_side=-1), 1))
    assert mirrored.handedness == "right"
    # no thumb told apart (fingers evenly fanned): unknown
    assert analyse_mask(draw(3, thumb=False)).handedness == "unknown"


def test_postures():
    assert classify(analyse_mask(draw(0)))[0] == "grab"
    assert classify(analyse_mask(draw(1, thumb=False)))[0] == "point"
    assert classify(analyse_mask(draw(5)))[0] == "open"
    assert classify(analyse_mask(draw(4, thumb=False)))[0] == "open"
    assert classify(analyse_mask(draw(2, thumb=False)))[0] == "other"
    thumb_only = analyse_mask(draw(1, thumb=True))
    assert thumb_only.extended_fingers == 1 and classify(thumb_only)[0] == "other"
    for n in range(6):
        p, conf = classify(analyse_mask(draw(n, thumb=n == 5)))
        assert 0.0 < conf <= 1.0


@pytest.mark.parametrize("reach,expected", [(1.0, 0), (2.0, 1)])
def test_thumb_across_a_fist_is_not_extended(reach, expected):
    """A fist (palm + arm, no fingers) with a lone thumb pointing sideways (100 degrees from the hand axis): short,
    its tip within SIDE_TIP_MIN palm radii of the centre (lying across the fist) it is not extended; reaching out
    far it is (the 'thumb' posture)."""
    R, c = 40, np.array([320.0, 260.0])
    m = draw(0)
    a = math.radians(100.0)
    d = np.array([-math.sin(a), -math.cos(a)])   # to the image left and a little down
    base = c + d * 0.6 * R
    tip = c + d * (reach + 0.75) * R
    cv2.line(m, tuple(int(v) for v in base), tuple(int(v) for v in tip), 255, int(0.5 * R))
    hand = analyse_mask(m)
    assert hand.extended_fingers == expected, hand.details["fingers"]
    assert classify(hand)[0] == ("grab" if expected == 0 else "other")


def test_forearm_wider_than_the_hand_is_not_the_palm():
    """A forearm widening towards the camera (bottom border, 110-130 px wide) carries a narrower edge-on hand (60 px)
    with the thumb out: the distance-transform maximum sits on the forearm and the hand looks like a far-reaching
    "finger block"; the palm must be found in the hand and only the thumb counted."""
    m = np.zeros((480, 640), np.uint8)
    cv2.fillPoly(m, [np.array([[285, 290], [355, 290], [385, 479], [255, 479]], np.int32)], 255)
    cv2.ellipse(m, (320, 215), (30, 100), 0, 0, 360, 255, -1)
    cv2.line(m, (335, 180), (410, 150), 255, 18)
    for hand in (analyse_mask(m), HandDetector(use_faces=False, adapt=False).hands_from_mask(m)[0]):
        assert hand.extended_fingers == 1, hand.details["fingers"]
        assert abs(hand.palm_center[0] - 320) < 15 and 150 < hand.palm_center[1] < 260, hand.palm_center


@pytest.mark.parametrize("name", ["empty", "pixel", "full", "tiny", "line", "huge", "bool3"])
def test_robust_to_degenerate_masks(name):
    if name == "empty":
        m = np.zeros((100, 100), np.uint8)
    elif name == "pixel":
        m = np.zeros((100, 100), np.uint8)
        m[50, 50] = 1
    elif name == "full":
        m = np.full((120, 160), 255, np.uint8)
    elif name == "tiny":
        m = np.ones((4, 5), np.uint8)
    elif name == "line":
        m = np.zeros((50, 50), np.uint8)
        m[10:40, 25] = 1
    elif name == "huge":
        m = draw(5, size=(2160, 3840), c=(1900, 1000), R=160)
    else:
        m = np.dstack([draw(3, thumb=False) > 0] * 3)
    hand = analyse_mask(m)
    if name in ("empty", "pixel", "tiny", "line"):
        assert hand is None
    if name == "full":
        assert hand is None or hand.extended_fingers == 0
    if name == "huge":
        assert hand.extended_fingers == 5
        x, y, w, h = hand.bbox
        assert 0 <= x and x + w <= 3840 and y + h <= 2160
    if name == "bool3":
        assert hand.extended_fingers == 3
    if hand is not None:
        assert 0 <= hand.extended_fingers <= 5 and len(hand.fingertips) <= 5
        hand.to_json()


def test_offset_and_image_size_map_back():
    m = draw(4, thumb=False, size=(300, 300), c=(150, 130), R=30)
    a = analyse_mask(m)
    b = analyse_mask(m, offset=(400, 250), image_size=(1000, 800))
    assert a.extended_fingers == b.extended_fingers == 4
    assert abs(b.palm_center[0] - a.palm_center[0] - 400) < 1.0
    assert abs(b.palm_center[1] - a.palm_center[1] - 250) < 1.0


def test_ragged_arm_beats_knuckles_on_the_top_border():
    """A fist whose knuckles are cut by the top border, the forearm leaving through the bottom with small holes
    (a ragged mask edge): the arm enters at the bottom (the holes do not split it into finger-like runs)."""
    from blender_handar.perception.features import _arm_entry
    m = np.zeros((60, 60), np.uint8)
    m[0:25, 15:45] = 1          # knuckles against the top border, 30 px wide
    m[20:60, 20:40] = 1         # forearm, 20 px wide, to the bottom border
    for x in (24, 30, 36):
        m[54:, x:x + 2] = 0     # 2 px holes where it leaves the picture
    run, pt = _arm_entry(m, 12.0, 0, 0, 60, 60)
    assert pt[1] == 59 and run == 20
    m[54:, 20:40] = 0
    m[54:, 20:22] = m[54:, 38:40] = 1   # two thin pieces far apart are not an arm: the top wins
    assert _arm_entry(m, 12.0, 0, 0, 60, 60)[1][1] == 0


def test_finger_along_the_border_is_not_the_arm():
    """A thumb lying along the right border gives a long run there; the arm is where the hand also covers the run's
    span further in (here: the forearm leaving through the bottom)."""
    from blender_handar.perception.features import _arm_entry
    m = np.zeros((60, 60), np.uint8)
    m[20:46, 8:38] = 1          # palm
    m[5:40, 54:60] = 1          # thumb along the right border (35 px run)
    m[30:40, 37:55] = 1         # ... joined to the palm
    m[45:60, 15:31] = 1         # forearm, 16 px, to the bottom border
    run, pt = _arm_entry(m, 12.0, 0, 0, 60, 60)
    assert pt[1] == 59 and run == 16
    m[5:40, 30:54] = 1          # a wide part behind that run: an arm entering from the side after all
    assert _arm_entry(m, 12.0, 0, 0, 60, 60)[1][0] >= 54


def test_fingers_cut_off_by_an_occluder_still_count():
    """The other hand's finger (0.6 R wide) lies across the finger roots: the four finger pieces beyond it are
    separate from the hand; pieces within PIECE_GAP palm radii are bridged back, so five fingers count, each once."""
    m = draw(5)
    cv2.line(m, (200, 195), (440, 195), 0, 24)
    assert cv2.connectedComponents((m > 0).astype(np.uint8))[0] - 1 == 5
    hand = analyse_mask(m)
    assert hand.extended_fingers == 5
    assert len(hand.details["fingers"]) == 5, hand.details["fingers"]   # not stumps + pieces capped at five


def test_arm_through_a_corner():
    """A forearm leaving through the bottom-left corner leaves a short run on each border (9 px, less than 0.7 r
    each): the entry is still found, at the corner (by the chord between the runs' far ends, or by the longer
    runs a few rows further in)."""
    from blender_handar.perception.features import _arm_entry
    m = np.zeros((60, 60), np.uint8)
    cv2.line(m, (0, 59), (35, 24), 1, 9)
    cv2.circle(m, (38, 20), 12, 1, -1)
    assert m[59].sum() < 0.7 * 14 and m[:, 0].sum() < 0.7 * 14
    run, pt = _arm_entry(m, 14.0, 0, 0, 60, 60)
    assert run >= 12 and pt[0] < 10 and pt[1] > 50


def test_silhouettes_subset_accuracy():
    """Every 10th real silhouette (973 masks) through HandDetector.hands_from_mask, as tools/bench_features.py
    does. Achieved 93.2 % (all 9,724: 92.4 %, target 90 %; see tools/bench_features.py)."""
    sys.path.insert(0, str(ROOT / "tools"))
    import bench_features
    r = bench_features.eval_sil(step=10, montage=None)
    assert r["acc"] >= 0.93, r["acc"]
