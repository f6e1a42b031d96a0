"""The speed shortcuts in perception must not change results (untimed: behaviour only)."""

import glob
import os

import cv2
import numpy as np

from blender_handar.perception.detector import HandDetector


def _photo(root):
    paths = sorted(glob.glob(os.path.join(str(root), "tests", "data", "real_hands", "images", "*.jpg")))
    assert paths
    return cv2.resize(cv2.imread(paths[0]), (640, 480), interpolation=cv2.INTER_AREA)


def _key(hands):
    return [(h.to_json(), h.contour.tobytes()) for h in hands]


def test_labelling_reuse_only_for_the_same_mask(root):
    img = _photo(root)
    d = HandDetector(adapt=False)
    p, small, s, faces = d.probability(img)
    m = d._candidate_mask(p, faces)
    d._cc_cache = None
    ref = _key(d._hands_from_small_mask(m, s, faces, (640, 480)))
    assert ref, "the photo shows a hand"
    # a stale labelling of another mask of the same shape must not be reused
    fake = np.zeros_like(m)
    fake[10:60, 10:60] = 1
    n, lab, st, _ = cv2.connectedComponentsWithStats(fake, connectivity=8)
    d._cc_cache = (fake, (n, lab, st))
    assert _key(d._hands_from_small_mask(m, s, faces, (640, 480))) == ref
    # ... while the labelling of the same mask gives the same hands
    n, lab, st, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    d._cc_cache = (m.copy(), (n, lab, st))
    assert _key(d._hands_from_small_mask(m, s, faces, (640, 480))) == ref
    assert d._cc_cache is None  # consumed


def test_hands_from_mask_reuses_nothing_between_masks(root):
    img = _photo(root)
    d = HandDetector()
    hands = d.detect(img)
    assert hands
    m = np.zeros(img.shape[:2], np.uint8)
    cv2.drawContours(m, [hands[0].contour.reshape(-1, 1, 2)], -1, 255, -1)
    a = _key(HandDetector().hands_from_mask(m))
    d2 = HandDetector()
    d2.detect(img)            # leaves its own state behind
    assert _key(d2.hands_from_mask(m)) == a
    assert a, "the hand drawn from its own contour is found again"
