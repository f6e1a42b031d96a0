"""A hand in front of a wall of nearly its own colour (issue 4): the first look's chroma model cannot tell them apart
(the grey-world shift turns the hand grey, the dominant-colour suppression takes the hand with the wall); the
detector's wall look (skin.uniform_wall) models the wall finely and finds the hand."""

import cv2
import numpy as np
import pytest

from blender_handar.perception import HandDetector, detector, skin
from tests.helpers import on_palm, paint_hand


def _hand_on_wall(wall_ycc=(192, 146, 117), hand_ycc=(138, 149, 114), seed=0, fingers=5):
    """640x480 BGR: a plaster wall (luminance texture, chroma noise ~1 level) and a shaded hand of ``fingers``
    spread fingers on a forearm entering from the bottom, 2-4 chroma levels from the wall; JPEG q85."""
    rng = np.random.default_rng(seed)
    h, w = 480, 640
    tex = cv2.GaussianBlur(rng.normal(0, 1, (h, w)).astype(np.float32), (0, 0), 6)
    ycc = np.empty((h, w, 3), np.float32)
    ycc[..., 0] = wall_ycc[0] + 12 * tex / tex.std()
    ycc[..., 1] = wall_ycc[1] + rng.normal(0, 0.8, (h, w))
    ycc[..., 2] = wall_ycc[2] + rng.normal(0, 0.8, (h, w))
    m = np.zeros((h, w), np.uint8)
    cx, cy, r = 330, 250, 58
    cv2.circle(m, (cx, cy), r, 255, -1)
    cv2.rectangle(m, (cx - 45, cy), (cx + 45, h), 255, -1)   # forearm to the bottom border
    for k, ang in enumerate(np.linspace(-70, 50, 5)[:fingers]):
        a = np.deg2rad(ang - 90)
        length = 95 if k else 70    # (the first: the thumb)
        p0 = (int(cx + 0.8 * r * np.cos(a)), int(cy + 0.8 * r * np.sin(a)))
        p1 = (int(cx + (r + length) * np.cos(a)), int(cy + (r + length) * np.sin(a)))
        cv2.line(m, p0, p1, 255, 22)
    return paint_hand(ycc, m, (cx, cy), rng, hand_ycc, 90.0), (cx, cy, r)


def test_uniform_wall_models_the_wall_not_the_hand():
    img, (cx, cy, r) = _hand_on_wall()
    ycc = cv2.cvtColor(img, cv2.COLOR_BGR2YCrCb)
    wall, share, models = skin.uniform_wall(ycc)
    assert 0.6 < share < 0.95
    assert wall[40, 40] == 255 and wall[cy, cx] == 0
    # a picture without a dominant uniform colour has no wall
    noise = np.random.default_rng(1).integers(0, 256, (120, 160, 3), dtype=np.uint8)
    assert skin.uniform_wall(cv2.cvtColor(noise, cv2.COLOR_BGR2YCrCb)) is None


@pytest.mark.parametrize("seed", [0, 1])
def test_hand_before_a_wall_of_nearly_its_colour(seed):
    img, palm = _hand_on_wall(seed=seed)
    first = HandDetector()
    first.wall_look = False
    assert not on_palm(first.detect(img), palm)   # the first look alone misses it
    assert detector.WALL_LOOK and HandDetector().wall_look
    hands = HandDetector().detect(img)
    assert len(hands) == 1 and on_palm(hands, palm)
    assert hands[0].extended_fingers == 5 and hands[0].posture == "open"


def test_a_shaded_patch_of_the_walls_own_colour_is_no_hand():
    img, _ = _hand_on_wall(hand_ycc=(192, 146, 117), fingers=0)   # a fingerless "hand" of the wall's colour, shaded
    img = cv2.GaussianBlur(img, (0, 0), 3)
    assert HandDetector().detect(img) == []
