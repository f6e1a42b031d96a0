"""Hand masks inside the depth gate on REAL skin (blender_handar/handmask.py), on real photos made into rectified
pseudo-stereo pairs exactly as tools/bench_real_stereo.py builds them (the hand a layer at 0.45 m, the room at 3 m):
the palm has no holes, the fingers are kept, a wall of the hand's own colour behind it stays out, and masks that
were whole already (renders) are left exactly as the near/far ratio made them."""

import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

from blender_handar.calibration import StereoCalibration  # noqa: E402
from blender_handar.depthseg import DepthSegmenter  # noqa: E402
from blender_handar.handmask import HandMasker, fill_holes, frame_shift, hole_area  # noqa: E402
from blender_handar.stereo import StereoRig  # noqa: E402

W, H, F, B = 640, 480, 600.0, 0.06
# open hands and a two-finger hand, light and dark skin, hands whose near/far ratio mask is full of holes
PHOTOS = ["1528664299.56_pic00034.jpg", "1528664299.56_pic00183.jpg", "1528664299.56_pic00139.jpg",
          "2_pic00007.jpg"]


def _calib():
    K = np.array([[F, 0, W / 2], [0, F, H / 2], [0, 0, 1]], np.float64)
    return StereoCalibration.rectified_identity(K, B, (W, H))


def _photo(name, same_colour_wall=False):
    from bench_real_stereo import make_pair
    from benchlib import REAL, read_labels
    from train_skin_model import cached_hand_mask

    r = next(x for x in read_labels() if x["file"] == name)
    full = cv2.imread(str(REAL / "images" / name))
    m = cached_hand_mask(name, full, r["box"])
    img = cv2.resize(full, (W, H), interpolation=cv2.INTER_AREA)
    m = cv2.resize(m, (W, H), interpolation=cv2.INTER_NEAREST)
    if same_colour_wall:  # the room replaced by a textured wall of the hand's own median colour
        med = np.median(img[m > 127], axis=0)
        tex = cv2.GaussianBlur(np.random.default_rng(0).normal(size=(H, W)).astype(np.float32), (0, 0), 2)
        wall = np.clip(med + 40 * tex[..., None], 0, 255).astype(np.uint8)
        img = np.where(m[..., None] > 127, img, wall)
    left, right = make_pair(img, m, 0.45, 3.0)
    return left, right, m > 127


def _left_mask(left, right, handmask=True):
    seg = DepthSegmenter(StereoRig(_calib(), rectified_input=True))
    seg.pad_left = True  # hands in the left third of the picture get a disparity too
    if not handmask:
        seg.handmask = None
    ms = seg.masks(left, right)
    assert ms is not None
    return cv2.resize(ms[0], (W, H), interpolation=cv2.INTER_NEAREST) > 0


def _regions(hand):
    """(palm disc: 0.8 x the inscribed circle, finger zone: hand pixels beyond 1.6 inscribed radii)."""
    dt = cv2.distanceTransform(hand.astype(np.uint8), cv2.DIST_L2, 5)
    _, r, _, (px, py) = cv2.minMaxLoc(dt)
    yy, xx = np.mgrid[:H, :W]
    d = np.hypot(xx - px, yy - py)
    return d <= 0.8 * r, hand & (d > 1.6 * r)


@pytest.mark.parametrize("name", PHOTOS)
def test_real_photo_pair_palm_without_holes_and_fingers_kept(name):
    left, right, hand = _photo(name)
    palm, fingers = _regions(hand)
    before = _left_mask(left, right, handmask=False)
    after = _left_mask(left, right)
    assert before[palm].mean() < 0.75           # the near/far ratio alone: the palm full of holes (measured 0.27-0.67)
    assert after[palm].mean() > 0.95            # ... filled (measured 0.98-1.0)
    assert after[palm].mean() - before[palm].mean() > 0.25
    assert after[fingers].mean() > 0.65         # the fingers kept (measured 0.72-0.95; before 0.16-0.61)
    assert after[hand].mean() > 0.75            # (measured 0.81-0.96; before 0.25-0.53)
    far = ~cv2.dilate(hand.astype(np.uint8), np.ones((15, 15), np.uint8)).astype(bool)
    assert after[far].mean() < 0.003            # the room (faces, walls at 3 m) stays out


@pytest.mark.parametrize("name", PHOTOS[:2])
def test_wall_of_the_hands_own_colour_behind_stays_out(name):
    left, right, hand = _photo(name, same_colour_wall=True)
    m = _left_mask(left, right)
    far = ~cv2.dilate(hand.astype(np.uint8), np.ones((15, 15), np.uint8)).astype(bool)
    # the band just left of the hand (as wide as the hand/wall disparity difference, 68 px) is half-occluded: the
    # right camera does not see it, block matching gives it the hand's disparity, and its colour is the hand's
    # (dilate with the anchor at the kernel's left end: marks the pixels that have hand within 70 px to their right)
    occluded = cv2.dilate(hand.astype(np.uint8), np.ones((1, 71), np.uint8), anchor=(0, 0)) > 0
    assert m[far & ~occluded].mean() < 0.001    # colour cannot tell them apart; depth does
    assert m[far].mean() < 0.01
    palm, _ = _regions(hand)
    assert m[palm].mean() > 0.95 and m[hand].mean() > 0.75   # the hand is still found (the depth core)
    assert _left_mask(left, right, handmask=False)[hand].mean() < 0.1   # the near/far ratio alone loses it


def test_whole_masks_are_left_as_the_near_far_ratio_made_them():
    from blender_handar.commands.bench import SKIN_BGR, background, hand_template, ideal_rig, planar_hand_pair, \
        pose_matrix

    cal = ideal_rig()
    bg = background(640, 480, 0)
    rng = np.random.default_rng(5)
    wall = np.clip(np.array(SKIN_BGR, np.float32) * (1 + 0.05 * rng.normal(size=(480, 200, 1))), 0, 255)
    bg[:, 440:640] = wall.astype(np.uint8)
    left, right, _ = planar_hand_pair(cal, pose_matrix([-0.05, 0.0, 0.45], 10, 15, 0), template=hand_template(),
                                      bg=bg)
    on, off = DepthSegmenter(StereoRig(cal)), DepthSegmenter(StereoRig(cal))
    off.handmask = None
    assert isinstance(on.handmask, HandMasker)
    a, b = on.masks(left, right), off.masks(left, right)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert a[0].any()


def test_fill_holes_fills_enclosed_small_holes_only():
    m = np.zeros((60, 60), np.uint8)
    cv2.circle(m, (30, 30), 20, 255, -1)
    m[25:29, 25:29] = 0          # a small enclosed hole (a highlight on the palm)
    m[40:43, 0:30] = 0           # a notch open to the border (the gap between fingers): stays
    out = fill_holes(m, 0.3)
    assert out[26, 26] == 255 and out[41, 15] == 0
    assert hole_area(m) == 16 and hole_area(out) == 0
    big = np.zeros((60, 60), np.uint8)
    cv2.circle(big, (30, 30), 25, 255, -1)
    cv2.circle(big, (30, 30), 18, 0, -1)   # a ring: the hole is larger than 0.3 x the mask
    assert np.array_equal(fill_holes(big, 0.3), big)


def test_frame_shift_matches_the_detectors_grey_world_shift():
    from blender_handar.perception.skin import grey_shift

    img = cv2.resize(cv2.imread(str(ROOT / "tests/data/real_hands/images" / PHOTOS[0])), (W, H))
    small = cv2.resize(img, (213, 160), interpolation=cv2.INTER_LINEAR)
    ref = grey_shift(cv2.cvtColor(small, cv2.COLOR_BGR2YCrCb))
    got = frame_shift(img)
    assert abs(got[0] - ref[0]) <= 1.5 and abs(got[1] - ref[1]) <= 1.5
    assert frame_shift(np.full((48, 64, 3), 128, np.uint8)) == (0.0, 0.0)


def test_table_is_cached_per_histogram_set():
    hm = HandMasker()
    rng = np.random.default_rng(1)
    hist = [rng.random((32, 32)).astype(np.float32) for _ in range(3)]
    img = np.full((48, 64, 3), 120, np.uint8)
    t1 = hm.table(hist, img)
    assert hm.table(hist, img) is t1
    assert set(np.unique(t1)) <= {0.0, 64.0, 128.0, 255.0}
    hist2 = [h.copy() for h in hist]
    assert hm.table(hist2, img) is not t1
