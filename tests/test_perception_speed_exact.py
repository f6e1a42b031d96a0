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


def _silhouettes(root, n=40):
    d = np.load(os.path.join(str(root), "tests", "data", "silhouettes", "silhouettes_train.npz"))["images"]
    return [d[i] for i in range(0, len(d), max(1, len(d) // n))][:n]


def test_give_up_bounds_and_no_change(root):
    from blender_handar.perception.features import analyse_mask
    masks = _silhouettes(root)
    img = _photo(root)
    hands = HandDetector().detect(img)
    m = np.zeros(img.shape[:2], np.uint8)
    cv2.drawContours(m, [hands[0].contour.reshape(-1, 1, 2)], -1, 1, -1)
    masks.append(m)
    n = 0
    for m in masks:
        ref = analyse_mask(m)
        seen = []
        h = analyse_mask(m, give_up=lambda r, ar: seen.append((r, ar)) or False)
        assert (h is None) == (ref is None)
        if ref is None:
            continue
        n += 1
        assert h.to_json() == ref.to_json() and np.array_equal(h.contour, ref.contour)
        # the bounds the hook sees hold for what is reported
        assert seen and all(r >= ref.palm_radius and ar <= ref.details["area_ratio"] for r, ar in seen)
        assert analyse_mask(m, give_up=lambda r, ar: True) is None
        # a hook that rejects only what the hand turns out to be (radius above its own) keeps it
        assert analyse_mask(m, give_up=lambda r, ar: r < 0.999 * ref.palm_radius) is not None
    assert n >= 30


def test_give_up_stops_on_a_thin_strand():
    from blender_handar.perception.features import analyse_mask
    # a thin noise strand with a small blob: enlarged up to 6x for the analysis, far from compact
    m = np.zeros((60, 90), np.uint8)
    cv2.polylines(m, [np.array([[5, 50], [30, 10], [55, 45], [85, 8]], np.int32).reshape(-1, 1, 2)], False, 1, 3)
    cv2.circle(m, (30, 12), 3, 1, -1)
    ref = analyse_mask(m)
    assert ref is not None and ref.details["area_ratio"] > 17.0   # a detector rejects it (score <= 5 / ar < 0.3)
    seen = []
    assert analyse_mask(m, give_up=lambda r, ar: seen.append(ar) or ar > 17.0) is None
    assert len(seen) == 1 and seen[0] <= ref.details["area_ratio"]
