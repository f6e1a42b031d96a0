"""Two real cameras are not identical: the right one's exposure gain and white balance differ from the left one's.
The depth segmenter's colour model is learnt on the left view, so it measures per-channel gains between the views
on the pixels SGBM matched and scales the right view by them (blender_handar/depthseg.py, DepthSegmenter._right_gain)
before SGBM and the colour back-projection. Real photos made into pseudo-stereo pairs as tools/bench_real_stereo.py
builds them; the right view perturbed by its --right-wb / --right-gain."""

import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
sys.path.insert(0, str(ROOT / "tests"))

from test_handmask import B, F, H, W, _calib, _photo  # noqa: E402

from blender_handar.depthseg import DepthSegmenter  # noqa: E402
from blender_handar.stereo import StereoRig  # noqa: E402

# photos whose hand the tracker lost with --right-wb 1.15,0.9 before the gains (hands found 24 -> 17/24)
PHOTOS = ["2_pic00019.jpg", "1528664299.56_pic00067.jpg"]


def _right_iou(left, right, hand, match_colour=True):
    seg = DepthSegmenter(StereoRig(_calib(), rectified_input=True))
    seg.pad_left = True
    seg.match_colour = match_colour
    ms = seg.masks(left, right)
    assert ms is not None
    mr = cv2.resize(ms[1], (W, H), interpolation=cv2.INTER_NEAREST) > 0
    hand_r = np.roll(hand, -int(round(F * B / 0.45)), axis=1)  # the hand layer in the right view
    return float((mr & hand_r).sum()) / max(1.0, float((mr | hand_r).sum())), seg.right_gain


@pytest.mark.parametrize("name", PHOTOS)
def test_right_camera_white_balance_is_measured_and_its_hand_mask_kept(name):
    from bench_real_stereo import perturb_right

    left, right, hand = _photo(name)
    iou0, g0 = _right_iou(left, right, hand)
    assert g0 is None                         # identical cameras: left alone (the renders' masks stay bit for bit)
    wrong = perturb_right(right, wb=(1.15, 0.9))
    iou_off, _ = _right_iou(left, wrong, hand, match_colour=False)
    iou_on, g = _right_iou(left, wrong, hand)
    assert g is not None
    np.testing.assert_allclose(g, [1 / 0.9, 1.0, 1 / 1.15], rtol=0.02)   # B, G, R: the inverse of the camera's
    assert iou_off < iou0 - 0.15              # without the gains the right mask floods the gate (measured 0.58-0.61)
    assert iou_on > iou0 - 0.02               # with them it is the unperturbed one's


def test_right_camera_darker_found_by_the_tracker():
    """Exposure gain 0.6 on the right camera (SGBM's costs are absolute grey levels): the hand is tracked, with
    the finger count of the matched pair."""
    from bench_real_stereo import flat_settings, perturb_right

    from blender_handar.tracker import Tracker

    left, right, hand = _photo(PHOTOS[0])
    counts = []
    for r in (right, perturb_right(right, gain=0.6)):
        res = Tracker(_calib(), flat_settings(), rectified_input=True, independent=True).process(left, r, 0.0)
        ys, xs = np.nonzero(hand)
        near = [h for h in res.hands if xs.min() <= h.palm_center_px[0] <= xs.max()
                and ys.min() <= h.palm_center_px[1] <= ys.max()]
        assert near, "hand not found"
        counts.append(near[0].extended_fingers)
    assert counts[1] == counts[0]
