"""Blocks of fingers held together (features.py step 3b): a long block counts as many fingers as fit side by side
(floor(width / BLOCK_FINGER r)), a short one - possibly a fist's row of knuckles - by GROUP_WIDTH as before.
Drawn masks: palm, forearm entering from the bottom border, a block of fingers, optionally a thumb at 45 degrees."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from blender_handar.perception import HandDetector
from blender_handar.perception import features as F


def _mask(block_w: float, block_len: float, thumb: bool, R: int = 50) -> np.ndarray:
    """640x480 mask; the palm about 2R x 2.2R, block_w / block_len in R (the block's length above the palm)."""
    m = np.zeros((480, 640), np.uint8)
    cx, cy = 320, 300
    cv2.ellipse(m, (cx, cy), (R, int(1.1 * R)), 0, 0, 360, 255, -1)
    cv2.rectangle(m, (cx - R, cy - int(0.6 * R)), (cx + R, cy + int(0.6 * R)), 255, -1)
    cv2.rectangle(m, (cx - int(0.75 * R), cy), (cx + int(0.75 * R), 479), 255, -1)   # forearm
    bw, top = block_w * R, cy - R - block_len * R
    cv2.rectangle(m, (int(cx - bw / 2), int(top + 0.3 * R)), (int(cx + bw / 2), int(cy - 0.5 * R)), 255, -1)
    cv2.ellipse(m, (cx, int(top + 0.3 * R)), (int(bw / 2), int(0.3 * R)), 0, 180, 360, 255, -1)
    if thumb:
        p1 = (cx - int(2.2 * R), cy - int(1.3 * R))
        cv2.line(m, (cx - int(0.8 * R), cy), p1, 255, int(0.5 * R))
        cv2.circle(m, p1, int(0.25 * R), 255, -1)
    return m


def _hand(m):
    hands = HandDetector(use_faces=False, adapt=False).hands_from_mask(m)
    assert hands
    return hands[0]


def _block(h):
    blocks = [f for f in h.details["fingers"] if f[4] == "block"]
    assert len(blocks) == 1
    return blocks[0]


def test_four_fingers_held_together_without_thumb_are_an_open_hand():
    # four fingers together, about 1.45 palm radii wide (as on synthetic hands): 4 fit; by GROUP_WIDTH it was 3
    # ('other', not the registration posture)
    h = _hand(_mask(1.45, 2.3, thumb=False))
    n, _, length, width, _ = _block(h)
    assert length >= F.BLOCK_FINE_LEN and 1.3 <= width <= 1.6
    assert n == 4 and round(width / F.GROUP_WIDTH) == 3
    assert h.extended_fingers == 4 and h.posture == "open"


def test_thumb_and_four_fingers_together_count_five():
    h = _hand(_mask(1.45, 2.3, thumb=True))
    assert _block(h)[0] == 4
    assert h.extended_fingers == 5 and h.posture == "open"
    assert len(h.fingertips) == 5


@pytest.mark.parametrize("block_w, expect", [(0.8, None), (1.1, 3)])
def test_narrower_blocks_count_fewer(block_w, expect):
    # two fingers together stay separate residual fingers here (no block); three together count 3
    h = _hand(_mask(block_w, 2.3, thumb=True))
    blocks = [f for f in h.details["fingers"] if f[4] == "block"]
    if expect is None:
        assert not blocks and h.extended_fingers == 2
    else:
        assert blocks[0][0] == expect and h.extended_fingers == expect + 1


def test_short_block_counts_by_group_width():
    # a block shorter than BLOCK_FINE_LEN r (it may be a fist's knuckles seen from above): round(width / GROUP_WIDTH)
    h = _hand(_mask(1.6, 1.3, thumb=False))
    n, _, length, width, _ = _block(h)
    assert length < F.BLOCK_FINE_LEN
    assert math.floor(width / F.BLOCK_FINGER) != round(width / F.GROUP_WIDTH)   # (the test tells the rules apart)
    assert n == round(width / F.GROUP_WIDTH)
