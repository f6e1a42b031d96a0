"""The tracker's left-view-only stereo path (TrackerSettings.right_features="depth"): the right mask made only when
asked for, and each left hand's disparity from the depth pass's disparity map."""

import math

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from blender_handar.commands.bench import ideal_rig, procedural_sequence  # noqa: E402
from blender_handar.depthseg import DepthSegmenter  # noqa: E402
from blender_handar.stereo import StereoRig  # noqa: E402
from blender_handar.tracker import Tracker, TrackerSettings  # noqa: E402


@pytest.fixture(scope="module")
def seq():
    cal = ideal_rig()
    return cal, list(procedural_sequence(8, cal))


def test_left_only_masks_equal_both_view_masks_and_the_right_one_comes_on_demand(seq):
    cal, frames = seq
    a, b = DepthSegmenter(StereoRig(cal)), DepthSegmenter(StereoRig(cal))
    a.interval = b.interval = 3
    for i, (left, right, _, _) in enumerate(frames[:4]):
        ma = a.masks(left, right, refresh=i == 0)
        mb = b.masks(left, right, refresh=i == 0, right_view=False)
        assert a.last_cached == b.last_cached == (i in (1, 2))
        assert mb[1] is None and np.array_equal(ma[0], mb[0]) and (ma[0] > 0).sum() > 500
        assert np.array_equal(b.right_mask(), ma[1])          # the same right mask, made when asked for
        assert b.right_mask() is None                         # ... once


def test_blob_disparity_is_the_hands_disparity(seq):
    cal, frames = seq
    seg = DepthSegmenter(StereoRig(cal))
    rig = StereoRig(cal)
    left, right, _, truth = frames[0]
    ml, _ = seg.masks(left, right, right_view=False)
    cs, _ = cv2.findContours((ml > 0).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    c = max(cs, key=len).reshape(-1, 2)
    z = float(truth["palm_center_m"][2])
    d_true = rig.f * rig.B / z + rig.disparity_offset()
    k = seg.work_scale
    uv = cal.K1 @ truth["palm_center_m"]
    disc = seg.blob_disparity(c, (uv[0] / uv[2] / k, uv[1] / uv[2] / k), 0.042 * rig.f / z / k)
    whole = seg.blob_disparity(c)
    # the flat hand tilts: the palm disc's disparity is the palm centre's within ~2 px at ~80 px (1/4-res SGBM)
    assert abs(disc - d_true) < 2.0 and abs(whole - d_true) < 6.0
    assert seg.blob_disparity(c[:2]) is None                  # not a blob
    assert seg.blob_disparity(np.array([[0, 0], [3, 0], [3, 3], [0, 3]])) is None  # nothing near there


def test_depth_right_features_track_without_the_right_mask(seq):
    cal, frames = seq
    st = TrackerSettings(right_features="depth")
    tr = Tracker(cal, st)
    calls = []
    orig = tr.segmenter.right_mask
    tr.segmenter.right_mask = lambda: calls.append(1) or orig()
    errs = []
    for left, right, t, truth in frames:
        res = tr.process(left, right, t)
        a = res.anchor
        assert a is not None and a.raw_camera_from_palm is not None
        errs.append(float(np.linalg.norm(np.asarray(a.raw_camera_from_palm)[:3, 3] - truth["palm_center_m"])))
    assert not calls                                          # one hand: the right mask never made
    assert np.median(errs) < 0.03
    # the outline path on the same pairs: the same left masks, poses as close to the truth
    tr2 = Tracker(cal, TrackerSettings())
    errs2 = []
    for left, right, t, truth in frames:
        a = tr2.process(left, right, t).anchor
        errs2.append(float(np.linalg.norm(np.asarray(a.raw_camera_from_palm)[:3, 3] - truth["palm_center_m"])))
    assert np.median(errs) < np.median(errs2) + 0.005


def test_depth_right_features_step_rounds_the_disparity(seq):
    cal, frames = seq
    tr = Tracker(cal, TrackerSettings(right_features="depth"))
    seen = []
    import blender_handar.tracker as trm

    orig = trm.stereo_hand

    def spy(*a, **k):
        seen.append(k["d0"])
        return orig(*a, **k)

    trm.stereo_hand = spy
    try:
        for left, right, t, _ in frames[:3]:
            tr.process(left, right, t)
    finally:
        trm.stereo_hand = orig
    assert seen and all(abs(d / 1.5 - round(d / 1.5)) < 1e-9 for d in seen)
    assert all(60.0 < d < 120.0 for d in seen) and not math.isnan(seen[0])


def test_right_gains_are_remeasured_every_gain_every_tracking_pass(seq):
    # tracking passes (refresh=False) measure the right camera's gains on the first pass and then on every
    # gain_every-th; passes without tracked hands (refresh=True) always: a gain change is followed within them
    cal, frames = seq
    left, right, _, _ = frames[0]
    dark = cv2.convertScaleAbs(right, alpha=0.7)
    seg = DepthSegmenter(StereoRig(cal))
    seg.interval, seg.gain_every = 1, 3
    calls = []
    orig = seg._right_gain
    seg._right_gain = lambda *a: calls.append(1) or orig(*a)
    seg.masks(left, dark, refresh=False)
    assert len(calls) >= 1 and seg.right_gain is not None and abs(float(seg.right_gain[1]) - 1 / 0.7) < 0.05
    n = len(calls)
    seg.masks(left, right, refresh=False)
    seg.masks(left, right, refresh=False)
    assert len(calls) == n and seg.right_gain is not None     # two passes on the last gains
    seg.masks(left, right, refresh=False)                      # the third: measured, back to matched cameras
    assert len(calls) > n and seg.right_gain is None
    n = len(calls)
    seg.masks(left, dark, refresh=True)                        # no tracked hands: measured on every pass
    assert len(calls) > n and seg.right_gain is not None
