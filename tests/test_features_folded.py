"""A thumb folded across the palm whose side shows beside two raised fingers (features.py FOLDED_TIP / FOLDED_LEN):
not counted; a thumb held out is. Drawn masks: palm, forearm from the bottom border, two fingers in a V, a thumb
stub or a thumb held out on the image's left."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from blender_handar.perception import HandDetector
from blender_handar.perception import features as F


def _mask(thumb_len: float, thumb_angle: float = 55.0, n_fingers: int = 2, R: int = 40) -> np.ndarray:
    """640x480: palm ellipse (R x 1.1 R) at (320, 280), forearm below, ``n_fingers`` fingers 0.45 R wide and 2.2 R
    long fanned 22 degrees apart from the knuckle line, a thumb ``thumb_len`` R long (0 = none) from the palm's
    left side, ``thumb_angle`` degrees from the hand's axis, 0.55 R wide."""
    m = np.zeros((480, 640), np.uint8)
    cx, cy = 320, 280
    cv2.ellipse(m, (cx, cy), (R, int(1.1 * R)), 0, 0, 360, 255, -1)
    cv2.line(m, (cx, cy + int(0.6 * R)), (cx, 479), 255, int(1.4 * R))
    for i in range(n_fingers):
        a = math.radians((i - (n_fingers - 1) / 2) * 22.0)
        base = (cx + (i - (n_fingers - 1) / 2) * 0.5 * R, cy - 0.8 * R)
        tip = (base[0] + 2.2 * R * math.sin(a), base[1] - 2.2 * R * math.cos(a))
        cv2.line(m, tuple(int(v) for v in base), tuple(int(v) for v in tip), 255, int(0.45 * R))
    if thumb_len > 0:
        a = math.radians(thumb_angle)
        base = (cx - 0.6 * R, cy)
        tip = (base[0] - (0.6 + thumb_len) * R * math.sin(a), base[1] - (0.6 + thumb_len) * R * math.cos(a))
        cv2.line(m, tuple(int(v) for v in base), tuple(int(v) for v in tip), 255, int(0.55 * R))
    return m


def _hand(m):
    hands = HandDetector(use_faces=False, adapt=False).hands_from_mask(m)
    assert hands
    return hands[0]


def test_folded_thumb_beside_two_fingers_is_not_counted():
    h = _hand(_mask(thumb_len=0.4))
    # (the stub does stick out as a finger would: it is the rule that drops it)
    stubs = [p for p in h.details["protrusions"] if p[0] >= F.FINGER_LEN and p[1] >= F.TIP_MIN and p[1] < 2.1]
    assert stubs, h.details["protrusions"]
    assert h.extended_fingers == 2
    assert len(h.fingertips) == 2


def test_thumb_held_out_beside_two_fingers_counts():
    h = _hand(_mask(thumb_len=1.5))
    assert h.extended_fingers == 3


@pytest.mark.parametrize("n_fingers, expect", [(1, 2), (3, 4)])
def test_rule_needs_exactly_two_other_fingers(n_fingers, expect):
    # the same stub beside one finger or beside three is left alone (a short thumb of an open hand, a pistol)
    h = _hand(_mask(thumb_len=0.4, n_fingers=n_fingers))
    assert h.extended_fingers == expect
