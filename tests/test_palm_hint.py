"""features.analyse_mask(palm_hint=): where the other hand's fist covers the palm, the fingers held together are
the widest part, far from the wrist, and took the palm circle; a tracker's last palm centre puts it back."""

import cv2
import numpy as np

from blender_handar.perception import HandDetector
from blender_handar.perception.features import analyse_mask


def covered_palm() -> np.ndarray:
    """A palm (disc) joined to a wider block of fingers above it only by a narrow strip on one side (the rest of
    the knuckle line under the other hand's fist), the forearm down to the bottom border."""
    m = np.zeros((160, 120), np.uint8)
    cv2.circle(m, (60, 100), 18, 1, -1)                 # the palm that is still visible
    cv2.rectangle(m, (35, 18), (85, 62), 1, -1)          # four fingers held together, wider than the palm
    cv2.rectangle(m, (35, 62), (44, 92), 1, -1)          # the narrow strip joining them (beside the fist)
    cv2.rectangle(m, (49, 112), (71, 159), 1, -1)        # the forearm, through the bottom border
    return m


def test_without_a_hint_the_finger_block_takes_the_palm_circle():
    h = analyse_mask(covered_palm())
    assert h is not None and h.palm_center[1] < 62 and not h.details["palm_hint"]


def test_the_hint_puts_the_palm_circle_back_on_the_palm():
    h = analyse_mask(covered_palm(), palm_hint=(60, 100))
    assert h is not None and h.details["palm_hint"]
    assert h.palm_center[1] > 80 and np.hypot(h.palm_center[0] - 60, h.palm_center[1] - 100) < 15   # on the palm


def test_a_hint_near_the_chosen_circle_changes_nothing():
    m = covered_palm()
    plain = analyse_mask(m)
    near = analyse_mask(m, palm_hint=plain.palm_center)
    assert not near.details["palm_hint"]
    assert near.palm_center == plain.palm_center and near.extended_fingers == plain.extended_fingers
    assert np.array_equal(near.contour, plain.contour)


def test_hands_from_mask_passes_hints_to_the_blob_that_holds_them():
    m = np.zeros((160, 213), np.uint8)
    m[:, :120] = covered_palm() * 255
    det = HandDetector(use_faces=False, adapt=False)
    (plain,) = det.hands_from_mask(m)
    (hinted,) = det.hands_from_mask(m, palm_hints=[(60, 100)])
    (elsewhere,) = det.hands_from_mask(m, palm_hints=[(180, 100)])   # on no blob: ignored
    assert plain.palm_center[1] < 62 and hinted.palm_center[1] > 80
    assert elsewhere.palm_center == plain.palm_center
