"""Hand perception: finger counting and postures on drawn masks, robustness on odd images, accuracy on the real
photos and silhouettes (thresholds = the levels measured by tools/bench_perception.py, see the README (Hand perception))."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from blender_handar.perception import HandDetector, SkinModel, analyse_mask, hand_mask

ROOT = Path(__file__).resolve().parents[1]
SKIN_BGR = (120, 150, 215)  # a typical light skin tone (B, G, R)


def draw_hand(img, n_fingers, cx=320, cy=300, R=45, together=False, thumb=False, arm=True, color=255,
              angle0=-90.0):
    """Palm disc, forearm to the bottom border, ``n_fingers`` fingers fanned (or side by side) above the palm."""
    cv2.circle(img, (cx, cy), R, color, -1)
    if arm:
        cv2.rectangle(img, (cx - int(0.75 * R), cy), (cx + int(0.75 * R), img.shape[0] - 1), color, -1)
    fw = int(0.42 * R)
    L = 1.9 * R
    if together:
        xs = np.linspace(-0.55 * R, 0.55 * R, n_fingers) if n_fingers > 1 else [0.0]  # touching
        for x in xs:
            x0 = int(cx + x)
            cv2.line(img, (x0, cy - int(0.5 * R)), (x0, int(cy - R - L)), color, fw + 3)
    else:
        for i in range(n_fingers):
            a = math.radians(angle0 + (i - (n_fingers - 1) / 2) * 22)
            p0 = (int(cx + 0.8 * R * math.cos(a)), int(cy + 0.8 * R * math.sin(a)))
            p1 = (int(cx + (R + L) * math.cos(a)), int(cy + (R + L) * math.sin(a)))
            cv2.line(img, p0, p1, color, fw)
    if thumb:
        a = math.radians(angle0 - 80)
        p0 = (int(cx + 0.7 * R * math.cos(a)), int(cy + 0.7 * R * math.sin(a)))
        p1 = (int(cx + 2.3 * R * math.cos(a)), int(cy + 2.3 * R * math.sin(a)))
        cv2.line(img, p0, p1, color, fw + 2)
    return img


def mask_with(n, **kw):
    return draw_hand(np.zeros((480, 640), np.uint8), n, **kw)


@pytest.mark.parametrize("n", [0, 1, 2, 3, 4])
def test_count_fanned_fingers(n):
    hand = analyse_mask(mask_with(n))
    assert hand is not None
    assert hand.extended_fingers == n
    assert len(hand.fingertips) == n
    # fingers point up, the wrist is below
    assert hand.direction[1] < -0.8


def test_five_with_thumb_and_handedness():
    hand = analyse_mask(mask_with(4, thumb=True))
    assert hand.extended_fingers == 5
    assert hand.thumb_index is not None and hand.fingertip_names[hand.thumb_index] == "thumb"
    # thumb on the image left with the fingers up and the palm towards the camera: a LEFT hand (the camera faces
    # the user; verified on the synthetic GT: 195/198 correct on both sides, tools/bench_features.py)
    assert hand.fingertips[hand.thumb_index][0] < hand.palm_center[0]
    assert hand.handedness == "left"
    mirrored = analyse_mask(cv2.flip(mask_with(4, thumb=True), 1))
    assert mirrored.handedness == "right"


def test_fingers_held_together_count_by_width():
    hand = analyse_mask(mask_with(4, together=True))
    assert hand.extended_fingers >= 4
    det = HandDetector()
    hands = det.hands_from_mask(mask_with(4, together=True))
    assert hands and hands[0].posture == "open"


def test_postures_from_masks():
    det = HandDetector()
    assert det.hands_from_mask(mask_with(0))[0].posture == "grab"
    assert det.hands_from_mask(mask_with(1))[0].posture == "point"
    assert det.hands_from_mask(mask_with(4, thumb=True))[0].posture == "open"
    assert det.hands_from_mask(mask_with(2))[0].posture == "other"


def test_forearm_is_cut_and_palm_stays_on_the_palm():
    m = np.zeros((600, 800), np.uint8)
    draw_hand(m, 3, cx=300, cy=200, R=40, arm=False)
    # a long, wide forearm (as wide as the palm near the camera) to the bottom-right corner
    cv2.line(m, (300, 200), (790, 599), 255, 95)
    hand = analyse_mask(m)
    assert hand.extended_fingers == 3
    assert math.hypot(hand.palm_center[0] - 300, hand.palm_center[1] - 200) < 30
    assert hand.direction[1] < 0  # towards the fingers, away from the arm


def test_hand_cut_by_top_border_still_counts():
    m = np.zeros((400, 400), np.uint8)
    draw_hand(m, 3, cx=200, cy=150, R=40)
    m[:60] = 0  # finger tips leave the picture
    hand = analyse_mask(m)
    assert hand is not None and hand.direction[1] < 0


def test_to_json_contract():
    hands = HandDetector().hands_from_mask(mask_with(4, thumb=True))
    j = hands[0].to_json()
    for key, typ in [("posture", str), ("extended_fingers", int), ("confidence", float), ("bbox", list),
                     ("palm_center", list), ("palm_radius", float), ("fingertips", list), ("handedness", str)]:
        assert isinstance(j[key], typ), key
    assert j["posture"] in ("open", "point", "grab", "other")
    assert j["handedness"] in ("left", "right", "unknown")
    assert len(j["bbox"]) == 4 and len(j["palm_center"]) == 2
    assert all(len(t) == 2 for t in j["fingertips"])
    assert 0.0 <= j["confidence"] <= 1.0


def skin_scene(n=4, size=(480, 640), thumb=True, **kw):
    img = np.full(size + (3,), (200, 200, 205), np.uint8)  # light grey wall
    m = draw_hand(np.zeros(size, np.uint8), n, thumb=thumb, **kw)
    img[m > 0] = SKIN_BGR
    return img


def test_detect_on_drawn_colour_scene_and_mask_size():
    det = HandDetector()
    img = skin_scene(4)
    hands = det.detect(img)
    assert len(hands) == 1
    assert hands[0].posture == "open"
    seg = det.segment(img)
    assert seg.shape == img.shape[:2] and seg.dtype == np.uint8 and set(np.unique(seg)) <= {0, 255}
    hm = hand_mask(hands, (img.shape[1], img.shape[0]))
    assert hm.shape == img.shape[:2] and hm[300, 320] == 255 and hm[10, 10] == 0


@pytest.mark.parametrize("name", ["empty", "black", "white", "all_skin", "tiny", "gray", "16bit", "4k", "bgra",
                                  "float"])
def test_robust_to_odd_images(name):
    det = HandDetector()
    img = {
        "empty": np.zeros((0, 0, 3), np.uint8),
        "black": np.zeros((480, 640, 3), np.uint8),
        "white": np.full((480, 640, 3), 255, np.uint8),
        "all_skin": np.full((480, 640, 3), SKIN_BGR, np.uint8),
        "tiny": skin_scene(2, size=(24, 30), R=3, cx=15, cy=12),
        "gray": cv2.cvtColor(skin_scene(4), cv2.COLOR_BGR2GRAY),
        "16bit": skin_scene(4).astype(np.uint16) * 257,
        "4k": skin_scene(4, size=(2160, 3840), cx=1900, cy=1200, R=180),
        "bgra": cv2.cvtColor(skin_scene(4), cv2.COLOR_BGR2BGRA),
        "float": skin_scene(4).astype(np.float32) / 255.0,
    }[name]
    hands = det.detect(img)
    assert isinstance(hands, list) and len(hands) <= 2
    seg = det.segment(img)
    assert seg.shape == img.shape[:2]
    if name in ("black", "white", "all_skin", "empty", "gray"):
        assert hands == []  # no colour, or nothing hand-shaped: nothing reported
    if name in ("16bit", "4k", "bgra", "float"):
        assert len(hands) == 1 and hands[0].extended_fingers == 5
        x, y, w, h = hands[0].bbox
        assert x + w <= img.shape[1] and y + h <= img.shape[0]


def test_two_touching_hands_and_border_cut():
    img = np.full((480, 640, 3), (200, 200, 205), np.uint8)
    m = np.zeros((480, 640), np.uint8)
    draw_hand(m, 4, cx=220, cy=300, R=40, thumb=True)
    draw_hand(m, 1, cx=330, cy=300, R=40)  # palms touch
    img[m > 0] = SKIN_BGR
    hands = HandDetector().detect(img)
    assert 1 <= len(hands) <= 2
    m2 = np.zeros((480, 640), np.uint8)
    draw_hand(m2, 3, cx=20, cy=300, R=45)  # half outside the left border
    img2 = np.full((480, 640, 3), (200, 200, 205), np.uint8)
    img2[m2 > 0] = SKIN_BGR
    HandDetector().detect(img2)  # no exception


def test_skin_model_adapts_to_a_person():
    model = SkinModel()
    img = np.full((60, 80, 3), (90, 140, 200), np.uint8)
    from blender_handar.perception.skin import shifted_ycc
    before = model.probability(img).mean()
    assert model.learn_person(shifted_ycc(img), np.full((60, 80), 255, np.uint8))
    after = model.probability(img).mean()
    assert after > before
    model.reset()
    assert model.person is None


def test_rare_background_colour_is_not_skin():
    """A saturated pink the training photos rarely showed as background (a shirt, a poster) had a non-skin likelihood
    near 0 and came out as skin (posterior 219 of 255 without the flat share NONSKIN_FLOOR); now it is well below
    skin, which stays high."""
    from blender_handar.perception import skin
    img = np.full((60, 60, 3), 128, np.uint8)  # grey: no grey-world shift
    img[:20, :20] = (180, 150, 255)  # pink (B, G, R)
    img[30:50, :20] = SKIN_BGR
    p = SkinModel(model=skin.load_model(), image_weight=0.0).probability(img)
    assert skin.NONSKIN_FLOOR > 0
    assert p[:20, :20].mean() < 0.5 * p[30:50, :20].mean() and p[30:50, :20].mean() > 200


def test_relearning_recovers_the_fingers_and_not_the_wall():
    """Per-image re-learning: from a seed on part of the hand (the palm and arm the first look found, the fingers
    lost), the hand's own (Y, Cr, Cb) histogram against the rest of the picture grows the seed over the whole hand
    and not into a wall whose chroma is close to the hand's but whose brightness is not."""
    from blender_handar.perception.skin import shifted_ycc
    img = np.full((120, 160, 3), (150, 175, 205), np.uint8)  # beige wall, close to skin in chroma
    m = draw_hand(np.zeros((120, 160), np.uint8), 3, cx=80, cy=75, R=14, arm=True)
    shade = np.random.default_rng(0).uniform(0.7, 0.95, (120, 160, 1))  # shaded skin
    hand = np.clip(np.array((95, 120, 185), np.float32)[None, None, :] * shade, 0, 255).astype(np.uint8)
    img[m > 0] = hand[m > 0]
    seed = np.zeros_like(m)
    seed[62:] = (m[62:] > 0)  # the first look found the palm and the arm, not the fingers
    det = HandDetector()
    grown = det._relearn(shifted_ycc(img), seed, 2)
    fingers, wall = (m > 0) & (seed == 0), cv2.dilate(m, np.ones((5, 5), np.uint8)) == 0
    assert grown[fingers].mean() > 0.8
    assert grown[wall].mean() < 0.01


# --- accuracy on real data (numbers measured by tools/bench_perception.py; thresholds = achieved levels) -------

def _bench():
    sys.path.insert(0, str(ROOT / "tools"))
    import bench_perception
    return bench_perception


def test_real_photos_accuracy_and_no_faces():
    r = _bench().eval_real()
    # achieved levels (targets 0.90 / 0.95; the gap is reported in the README (Hand perception))
    assert r["count_acc"] >= 0.87, r["count_acc"]
    assert r["posture_acc"] >= 0.91, r["posture_acc"]
    assert r["largest_ok"] >= 21
    # one hand per photo: any other reported hand (a face, a neck, a sofa) is a false hand
    assert r["fp"] == 0 and r["face_fp"] == 0


def test_silhouettes_accuracy_subset():
    r = _bench().eval_sil(step=10)
    assert r["acc"] >= 0.78, r["acc"]  # target 0.90: gap reported in the README (Hand perception)


def test_flat_skin_coloured_poster_is_not_a_hand():
    img = np.full((480, 640, 3), (200, 200, 205), np.uint8)
    cv2.rectangle(img, (30, 60), (230, 300), SKIN_BGR, -1)  # flat paint, hand-sized, skin-coloured
    m = draw_hand(np.zeros((480, 640), np.uint8), 4, cx=450, cy=300, R=45, thumb=True)
    shade = np.linspace(0.75, 1.1, 480)[:, None, None]  # a real hand is shaded
    hand = np.clip(np.array(SKIN_BGR, np.float32)[None, None, :] * shade, 0, 255).astype(np.uint8)
    img[m > 0] = np.broadcast_to(hand, img.shape)[m > 0]
    det = HandDetector()
    hands = det.detect(img)
    assert len(hands) == 1 and hands[0].palm_center[0] > 330
    assert any("flat colour" in why for _, why in det.rejected_candidates())


def test_thin_strand_between_two_blobs_is_cut_but_fingers_stay():
    from blender_handar.perception.detector import cut_bridges
    m = np.zeros((120, 200), np.uint8)
    cv2.circle(m, (50, 70), 22, 1, -1)               # two palms ...
    cv2.circle(m, (150, 70), 22, 1, -1)
    cv2.line(m, (72, 70), (128, 70), 1, 2)           # ... joined by a 2-px stick
    cv2.rectangle(m, (46, 10), (53, 48), 1, -1)      # a finger on the first palm (8 px wide: solid)
    cv2.line(m, (150, 48), (150, 20), 1, 3)          # a thin finger on the second, touching only its palm
    assert cv2.connectedComponents(m)[0] - 1 == 1
    out = cut_bridges(m, 5, 50)
    n, lab = cv2.connectedComponents(out)
    assert n - 1 == 2
    assert out[30, 150] == 1 and out[30, 50] == 1    # fingers kept
    assert out[70, 100] == 0                         # the stick is gone
    assert int(m.sum() - out.sum()) < 150            # only the stick


def test_pointing_finger_touching_the_other_palm_is_cut():
    m = np.zeros((192, 256), np.uint8)
    cv2.circle(m, (70, 100), 24, 1, -1)                   # open palm + forearm
    cv2.rectangle(m, (55, 100), (85, 191), 1, -1)
    for dx in (-18, -6, 6, 18):
        cv2.rectangle(m, (70 + dx - 3, 40), (70 + dx + 3, 90), 1, -1)
    cv2.circle(m, (190, 100), 20, 1, -1)                  # pointer fist + forearm, index finger on the palm
    cv2.rectangle(m, (180, 100), (200, 191), 1, -1)
    cv2.rectangle(m, (80, 96), (175, 104), 1, -1)
    assert cv2.connectedComponents(m)[0] - 1 == 1
    det = HandDetector()
    out = det._cut_finger_bridges(m)
    assert cv2.connectedComponents(out)[0] - 1 == 2
    assert out[60, 64] == 1 and out[60, 88] == 1           # the open hand keeps its fingers
    det.finger_bridge = 0
    assert det._cut_finger_bridges(m) is m
