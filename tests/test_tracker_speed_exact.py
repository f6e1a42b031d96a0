"""The tracker's exact speed-ups give the same numbers as the plain computations they replace (bit for bit)."""

import math

import cv2
import numpy as np

from blender_handar.commands.bench import ideal_rig, planar_hand_pair, pose_matrix
from blender_handar.depthseg import DepthSegmenter
from blender_handar.handmask import frame_shift
from blender_handar.perception.skin import grey_shift
from blender_handar.stereo import StereoRig, zncc_sweep


def _same(a, b):
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _same(a[k], b[k])
    elif isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        assert a.shape == b.shape
        assert np.array_equal(a, b, equal_nan=True)
    else:
        assert a == b


def _hand_pair(seed=0):
    calib = ideal_rig()
    T = pose_matrix([0.01, 0.0, 0.45], 15, -20, 5)
    left, right, truth = planar_hand_pair(calib, T, seed=seed)
    return calib, left, right, truth


def test_zncc_integer_volumes_equal_float_volumes():
    # 8-bit grey views take the integer (uint8/uint16 volumes, int32 sums) path; the same grey values as float32
    # take the float path: every output must be identical, with and without the outline band
    calib, left, right, truth = _hand_pair()
    rig = StereoRig(calib)
    gl, gr = cv2.cvtColor(left, cv2.COLOR_BGR2GRAY), cv2.cvtColor(right, cv2.COLOR_BGR2GRAY)
    P = np.column_stack([truth["outline_palm"], np.zeros(len(truth["outline_palm"])),
                         np.ones(len(truth["outline_palm"]))])
    T = truth["camera_from_palm"]
    X = (T @ P.T).T[:, :3]
    poly = rig.project(X)
    x0, y0 = np.floor(poly.min(axis=0)).astype(int)
    x1, y1 = np.ceil(poly.max(axis=0)).astype(int) + 1
    d0 = rig.f * rig.B / float(T[2, 3])
    checked = 0
    for s in (1.0, 0.5, 1.0 / 3.0):
        for only, band in ((True, 2), (None, 0)):
            a = zncc_sweep(rig, gl, gr, (x0, y0, x1, y1), d0 - 14, d0 + 14, s, 7, left_polygon=poly, only=only,
                           band=band)
            if s == 1.0:  # k = 1: the float views hold exactly the 8-bit values
                b = zncc_sweep(rig, gl.astype(np.float32), gr.astype(np.float32), (x0, y0, x1, y1), d0 - 14,
                               d0 + 14, s, 7, left_polygon=poly, only=only, band=band)
                _same(a, b)
                checked += 1
            assert a is not None and np.isfinite(a["d"]).all()
            good = a["inner"] & (a["peak"] > 0.9) & (a["inside"] if a["inside"] is not None else True)
            assert good.sum() > 50
            assert abs(float(np.median(a["d"][good])) - d0) < 3.0  # a sane disparity (the hand's)
    assert checked == 2


def test_small_with_columns_equals_the_whole_reduction():
    calib, left, right, _ = _hand_pair(seed=2)
    seg = DepthSegmenter(StereoRig(calib))
    assert seg.kw == 3
    ww, wh = seg.work
    full = seg._small(left)
    for (y0, y1), (x0, x1) in (((0, wh), (0, ww)), ((10, 96), (31, 150)), ((2, 40), (0, 17)),
                               ((60, wh), (190, ww)), ((4, 6), (100, 101))):
        part = seg._small(left, None, (y0, y1), (x0, x1))
        assert part.shape[0] == y1 - y0 and part.shape[1] == ww
        assert np.array_equal(part[:, x0:x1], full[y0:y1, x0:x1])


def test_frame_shift_equals_grey_shift_of_the_quarter_grid():
    rng = np.random.default_rng(5)
    for h, w in ((480, 640), (479, 637), (37, 53), (240, 320)):
        img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
        img[: h // 2] = (90, 120, 130)  # a grey-ish region so that the neutral pixels vote
        img[: h // 2] += rng.integers(0, 12, (h // 2, w, 3), dtype=np.uint8)
        ref = grey_shift(cv2.cvtColor(np.ascontiguousarray(img[::4, ::4]), cv2.COLOR_BGR2YCrCb))
        assert frame_shift(img) == ref
    assert ref != (0.0, 0.0)


def test_median_is_np_median():
    import collections

    from blender_handar.stereo import median

    rng = np.random.default_rng(3)
    for t in range(3000):
        n = int(rng.integers(1, 70))
        v = rng.normal(0, 10.0 ** int(rng.integers(-3, 3)), n)
        if t % 7 == 0:
            v = np.round(v)  # ties
        if t % 11 == 0:
            v[rng.integers(0, n)] = np.nan
        if t % 13 == 0:
            v = v.astype(np.float32)
        if t % 17 == 0:
            v = rng.integers(-50, 50, n)
        for x in (v, list(v), collections.deque(v.tolist(), maxlen=80)):
            a, b = float(np.median(x)), median(x)
            assert a == b or (math.isnan(a) and math.isnan(b)), (t, a, b)
    assert math.isnan(median([]))


def test_vnorm_and_cross3_are_numpy_s():
    from blender_handar.pose import cross3, vnorm

    rng = np.random.default_rng(4)
    for _ in range(5000):
        a = rng.normal(0, 10.0 ** int(rng.integers(-6, 4)), 3)
        b = rng.normal(0, 10.0 ** int(rng.integers(-6, 4)), 3)
        assert np.array_equal(cross3(a, b), np.cross(a, b))
        v = rng.normal(0, 10.0 ** int(rng.integers(-6, 4)), int(rng.integers(1, 7)))
        assert vnorm(v) == np.linalg.norm(v)
    m = rng.normal(size=(4, 4))
    assert vnorm(m) == np.linalg.norm(m)
    f32 = rng.normal(size=5).astype(np.float32)
    assert vnorm(f32) == np.linalg.norm(f32)
    assert np.array_equal(cross3([1, 0, 0], [0, 1, 0]), [0.0, 0.0, 1.0])


def test_cc_stats_uint16_labels_equal_int32():
    from blender_handar.depthseg import cc_stats

    rng = np.random.default_rng(6)
    for _ in range(150):
        h, w = int(rng.integers(3, 200)), int(rng.integers(3, 250))
        m = (cv2.GaussianBlur(rng.random((h, w)).astype(np.float32), (0, 0), float(rng.uniform(0.5, 4)))
             > rng.uniform(0.45, 0.55)).astype(np.uint8) * 255
        m[0, 0] = 0  # a background pixel (an all-foreground image has a NaN background centroid)
        for conn in (4, 8):
            a = cv2.connectedComponentsWithStats(m, connectivity=conn)
            b = cc_stats(m, conn)
            assert a[0] == b[0]
            for x, y in zip(a[1:], b[1:]):
                assert np.array_equal(x, y)
            assert b[1].dtype == np.uint16
    big = (rng.random((300, 260)) < 0.5).astype(np.uint8)   # >= 65536 pixels: OpenCV's own int32 labels
    a, b = cv2.connectedComponentsWithStats(big, connectivity=8), cc_stats(big)
    assert a[0] == b[0] and b[1].dtype == np.int32 and all(np.array_equal(x, y) for x, y in zip(a[1:], b[1:]))
