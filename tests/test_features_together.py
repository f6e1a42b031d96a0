"""Open hands with the fingers held together (issue 4: open = four or five fingers extended, spread or together;
touching fingers count by the width they span) on exact render masks from a held-out synthetic session, and fists
that must stay fists (tests/data/features_together/SOURCE.txt)."""

from __future__ import annotations

from pathlib import Path

import cv2
import pytest

from blender_handar.perception import HandDetector

DATA = Path(__file__).resolve().parent / "data" / "features_together"


def _hand(name):
    m = cv2.imread(str(DATA / f"{name}.png"), cv2.IMREAD_GRAYSCALE)
    assert m is not None
    hands = HandDetector(use_faces=False, adapt=False).hands_from_mask(m)
    assert hands
    return hands[0]


@pytest.mark.parametrize("name", ["open_together_s5_40", "open_together_s5_42"])
def test_fingers_together_with_a_high_palm_circle_is_open(name):
    # the palm circle sits at the knuckles (fingers together widen the top of the palm) and the block of fingers
    # reaches < 2 r beyond it: without the wrist's second look this read as 0 fingers -> grab
    h = _hand(name)
    assert h.extended_fingers >= 4
    assert h.posture == "open"
    assert h.details["wrist_drop"] is not None and h.details["block_start"] < 1.0
    assert any(f[4] == "block" for f in h.details["fingers"])


@pytest.mark.parametrize("name", ["grab_s5_88", "grab_s5_90"])
def test_fists_stay_fists(name):
    # a fist on a forearm as wide as it (88: no narrowing wrist -> no second look) and a plain fist (90)
    h = _hand(name)
    assert h.extended_fingers == 0
    assert h.posture == "grab"
    assert h.details["block_start"] == 1.0


def test_second_look_needs_an_arm_entering_the_picture():
    # the same open hand cut free of the image border (no arm entry): the wrist rule does not apply
    m = cv2.imread(str(DATA / "open_together_s5_40.png"), cv2.IMREAD_GRAYSCALE)
    ys = (m > 0).any(axis=1).nonzero()[0]
    m[ys.max() - 60:] = 0   # forearm cut 60 px above the bottom border
    h = HandDetector(use_faces=False, adapt=False).hands_from_mask(m)[0]
    assert h.details["wrist_drop"] is None and h.details["block_start"] == 1.0


@pytest.mark.parametrize("name, fingers", [("open_together_s11_9", 4), ("three_s11_26", 3)])
def test_fingers_leaving_through_the_top_border_are_not_the_arm(name, fingers):
    # fingers cut by the top border, the arm ending inside the picture: the top border was taken for the arm's
    # entry, the palm circle put on the forearm and the fingers pointed "back" -> 0 fingers (grab)
    h = _hand(name)
    assert h.extended_fingers >= fingers
    assert h.posture != "grab"
    assert h.direction[1] < -0.5   # fingers point up, towards the top border


def test_a_fist_with_the_arm_from_the_top_stays_a_fist():
    m = cv2.imread(str(DATA / "grab_s5_90.png"), cv2.IMREAD_GRAYSCALE)[::-1].copy()   # the arm now enters at the top
    h = HandDetector(use_faces=False, adapt=False).hands_from_mask(m)[0]
    assert h.details["top_entry"]
    assert h.extended_fingers == 0 and h.posture == "grab"
