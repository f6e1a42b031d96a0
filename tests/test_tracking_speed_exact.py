"""Exact speed-ups of the stereo tracker (fourth session): each fast path gives the same numbers, bit for bit, as
the plain computation it replaces (written out here as the reference)."""

import cv2
import numpy as np

from blender_handar.commands.bench import ideal_rig, planar_hand_pair, pose_matrix, truth_hands
from blender_handar.perception.features import cc_stats
from blender_handar.stereo import (StereoRig, StereoSettings, _rng, dense_outline_disparity, fit_disparity_plane,
                                   zncc_sweep)


def _plain_lsq3(A, b, w=None):
    Aw = A if w is None else A * w[:, None]
    M = Aw.T @ A
    try:
        return np.linalg.solve(M, Aw.T @ b)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(A if w is None else A * np.sqrt(w)[:, None],
                               b if w is None else b * np.sqrt(w), rcond=None)[0]


def _plain_fit(samples, threshold_px, iterations=64, irls=0.0):
    """fit_disparity_plane as it was written before the speed-up (np.linalg, copies, bool sums)."""
    p = np.asarray(samples, np.float64).reshape(-1, 3)
    n = len(p)
    if n < 3:
        return None
    rng = _rng()
    u0, v0 = p[:, 0].mean(), p[:, 1].mean()
    A = np.column_stack([p[:, 0] - u0, p[:, 1] - v0, np.ones(n)])
    idx = np.argsort(rng.random((iterations, n)), axis=1)[:, :3] if n < 64 else rng.integers(0, n, (iterations, 3))
    M = A[idx]
    ok = np.abs(np.linalg.det(M)) > 1e-9
    if not np.any(ok):
        return None
    coefs = np.linalg.solve(M[ok], p[idx[ok], 2][..., None])[..., 0]
    score = np.arange(n) if n <= 400 else rng.choice(n, 400, replace=False)
    res = np.abs(A[score] @ coefs.T - p[score, 2:3])
    counts = (res < threshold_px).sum(axis=0)
    inl = np.abs(A @ coefs[int(np.argmax(counts))] - p[:, 2]) < threshold_px
    if inl.sum() < 3:
        return None
    for _ in range(2):
        coef = _plain_lsq3(A[inl], p[inl, 2])
        new = np.abs(A @ coef - p[:, 2]) < threshold_px
        if new.sum() < 3:
            break
        inl = new
    if irls > 0:
        cw = irls * threshold_px
        for _ in range(3):
            r = np.abs(A @ coef - p[:, 2]) / cw
            w = np.where(r < 1.0, (1.0 - r * r) ** 2, 0.0)
            if np.count_nonzero(w) < 3:
                break
            coef = _plain_lsq3(A, p[:, 2], w)
        new = np.abs(A @ coef - p[:, 2]) < threshold_px
        if new.sum() >= 3:
            inl = new
    a, b, c = coef
    return np.array([a, b, c - a * u0 - b * v0]), inl


def test_plane_fit_equals_the_plain_fit():
    rng = np.random.default_rng(11)
    checked = 0
    for n in (3, 5, 40, 63, 64, 150, 400, 401, 900):
        for rep in range(6):
            uv = np.column_stack([rng.uniform(150, 450, n), rng.uniform(100, 380, n)])
            d = 80 + 0.03 * uv[:, 0] - 0.02 * uv[:, 1] + rng.normal(0, 0.2, n)
            out = rng.random(n) < 0.25
            d[out] += rng.normal(0, 6, out.sum())
            if rep == 5:
                uv[:, 0] = uv[0, 0]  # degenerate: all on one column
            samples = np.column_stack([uv, d])
            for irls in (0.0, 5.0):
                a = fit_disparity_plane(samples, 0.6, irls=irls)
                b = _plain_fit(samples, 0.6, irls=irls)
                assert (a is None) == (b is None)
                if a is not None:
                    assert a[0].tobytes() == b[0].tobytes()
                    assert np.array_equal(a[1], b[1])
                    checked += 1
    assert checked > 80


def _hand(seed=0, tilt=(15, -20, 5), z=0.45):
    calib = ideal_rig()
    T = pose_matrix([0.01, 0.0, z], *tilt)
    left, right, truth = planar_hand_pair(calib, T, seed=seed)
    rig = StereoRig(calib)
    hl, _ = truth_hands(calib, truth)
    cnt = np.asarray(hl.contour, np.float64)
    return rig, left, right, cnt, rig.f * rig.B / z


def test_compact_band_sweep_equals_the_grids_on_the_band():
    # the outline band's centres as flat arrays: the full-grid sweep's entries there, same dtype, same order
    for seed, tilt, s in ((0, (15, -20, 5), 0.25), (1, (-10, 25, 0), 1.0 / 3.0), (2, (0, 0, 30), 0.5)):
        rig, left, right, cnt, d0 = _hand(seed, tilt)
        x0, y0 = np.floor(cnt.min(axis=0)).astype(int)
        x1, y1 = np.ceil(cnt.max(axis=0)).astype(int) + 1
        for img_l, img_r in ((left, right), (left.astype(np.float32), right.astype(np.float32))):
            if img_l.dtype != np.uint8 and s != 1.0 / 3.0:
                continue
            args = (rig, img_l, img_r, (x0, y0, x1, y1), d0 - 14, d0 + 14, s, 7)
            full = zncc_sweep(*args, left_polygon=cnt, only=True, band=2)
            comp = zncc_sweep(*args, left_polygon=cnt, only=True, band=2, compact=True)
            sel = full["band"]
            assert comp["compact"] and sel.sum() > 100
            iy, ix = np.nonzero(sel)
            assert np.array_equal(comp["iy"], iy) and np.array_equal(comp["ix"], ix)
            for key in ("x", "y", "d", "peak", "inner", "texture", "support"):
                ref = np.broadcast_to(full[key], sel.shape)[sel]
                assert ref.dtype == comp[key].dtype, key
                assert np.array_equal(ref, comp[key]), key


def test_outline_samples_from_the_compact_sweep_equal_the_grids():
    # dense_outline_disparity reads the compact sweep; the same samples as from the full grids (plane_source
    # "both" still takes the full-grid path: its palm disc is inside the band's complement)
    rig, left, right, cnt, d0 = _hand(3, (10, 15, -5))
    st = StereoSettings()
    pl = cnt.mean(axis=0)
    out = dense_outline_disparity(rig, left, right, cnt, 60.0, d0, st, center=pl, direction=np.array([0.0, -1.0]),
                                  exclude=[(pl[0] + 40.0, pl[1], 20.0)])
    both, _ = dense_outline_disparity(rig, left, right, cnt, 60.0, d0, st, center=pl,
                                      direction=np.array([0.0, -1.0]), exclude=[(pl[0] + 40.0, pl[1], 20.0)],
                                      disc=(pl[0], pl[1], 30.0))
    assert len(out) > 100
    assert out.tobytes() == both.tobytes()


def test_integer_sweep_equals_the_float_sweep_at_full_scale():
    # k = 1: the float views hold exactly the 8-bit values, so the integer (stacked-plane) path and the float
    # (volume) path must agree everywhere, full grids and compact band
    rig, left, right, cnt, d0 = _hand(4)
    gl, gr = cv2.cvtColor(left, cv2.COLOR_BGR2GRAY), cv2.cvtColor(right, cv2.COLOR_BGR2GRAY)
    x0, y0 = np.floor(cnt.min(axis=0)).astype(int)
    x1, y1 = np.ceil(cnt.max(axis=0)).astype(int) + 1
    box = (x0, y0, x0 + (x1 - x0) // 2, y0 + (y1 - y0) // 2)
    for kw in ({}, {"only": True, "band": 2}, {"only": True, "band": 2, "compact": True}):
        a = zncc_sweep(rig, gl, gr, box, d0 - 6, d0 + 6, 1.0, 7, left_polygon=cnt, **kw)
        b = zncc_sweep(rig, gl.astype(np.float32), gr.astype(np.float32), box, d0 - 6, d0 + 6, 1.0, 7,
                       left_polygon=cnt, **kw)
        assert a.keys() == b.keys()
        for k in a:
            if isinstance(a[k], np.ndarray):
                assert np.array_equal(a[k], b[k], equal_nan=True), (kw, k)
            else:
                assert a[k] == b[k]


def test_fingertip_depths_at_once_equal_one_median_per_fingertip():
    from blender_handar.stereo import _tip_depths, median

    rng = np.random.default_rng(7)
    for rep in range(300):
        n, t = int(rng.integers(0, 300)), int(rng.integers(1, 6))
        samples = np.column_stack([rng.uniform(0, 100, n), rng.uniform(0, 100, n),
                                   np.round(rng.normal(60, 3, n), int(rng.integers(0, 3)))])  # ties too
        if rep % 50 == 7 and n:
            samples[0, 2] = np.nan
        tips, radius = rng.uniform(0, 100, (t, 2)), float(rng.uniform(2, 30))
        ref = np.full(t, np.nan)
        sel = np.hypot(samples[None, :, 0] - tips[:, 0:1], samples[None, :, 1] - tips[:, 1:2]) <= radius
        for k in np.flatnonzero(np.count_nonzero(sel, axis=1) >= 3):
            ref[k] = median(samples[sel[k], 2])
        out = np.full(t, np.nan)
        _tip_depths(samples, tips, radius, out)
        assert out.tobytes() == ref.tobytes()


def _plain_right_gain(seg, ll, rl, d):
    """DepthSegmenter._right_gain as it was written before the speed-up (float copies, numpy reductions)."""
    ys, xs = np.nonzero(d[::4, ::4] >= 1.0)
    ys, xs = 4 * ys, 4 * xs
    if ys.size < 0.003 * d.size:
        return None
    xr = np.round(xs - d[ys, xs]).astype(np.intp)
    ok = xr >= 0
    a = ll[ys[ok], xs[ok]].astype(np.float32)
    b = rl[ys[ok], xr[ok]].astype(np.float32)
    good = (a.max(axis=1) < 250) & (b.max(axis=1) < 250) & (a.min(axis=1) > 8) & (b.min(axis=1) > 8)
    if good.sum() < 0.002 * d.size:
        return None
    g = np.clip(np.median(a[good] / b[good], axis=0), 0.5, 2.0)
    return None if np.abs(g - 1.0).max() <= seg.match_tol else g.astype(np.float32)


def test_right_gain_equals_the_plain_estimate():
    from blender_handar.depthseg import DepthSegmenter

    calib = ideal_rig()
    seg = DepthSegmenter(StereoRig(calib))
    rng = np.random.default_rng(3)
    found = 0
    for i, z in enumerate((0.35, 0.5)):
        left, right, _ = planar_hand_pair(calib, pose_matrix([0.0, 0.01, z], 10, 20, 0), seed=i)
        ll = cv2.resize(left, seg.low, interpolation=cv2.INTER_AREA)
        rl = cv2.resize(right, seg.low, interpolation=cv2.INTER_AREA)
        d, _ = seg._disparity(ll, rl)
        for gain in ((1.0, 1.0, 1.0), (1.2, 0.9, 1.0), (0.6, 0.6, 0.6), (1.6, 1.0, 0.8)):
            r = cv2.convertScaleAbs(rl.astype(np.float32) * np.array(gain, np.float32))
            for rr in (r, np.clip(r.astype(int) + rng.integers(-3, 4, r.shape), 0, 255).astype(np.uint8)):
                a, b = seg._right_gain(ll, rr, d), _plain_right_gain(seg, ll, rr, d)
                assert (a is None) == (b is None)
                if a is not None:
                    assert a.dtype == b.dtype and a.tobytes() == b.tobytes()
                    found += 1
    assert found >= 6


def test_quarter_pixel_disparities_by_opencv_equal_numpy():
    # the depth pass's dq: 4 d rounded half to even, saturated, on near pixels (d > 0 there), 0 elsewhere
    rng = np.random.default_rng(2)
    for off in (0.0, 0.37, 1.25, -0.5):
        d = (rng.integers(-16, 16 * 80, (120, 160)) / 16.0 - off).astype(np.float32)  # SGBM's 1/16 steps
        near = ((d >= 10.6) & (d <= 70.0)).astype(np.uint8)
        ref = np.where(near > 0, np.clip(np.round(d * 4), 0, 255), 0).astype(np.uint8)
        assert np.array_equal(cv2.multiply(cv2.convertScaleAbs(d, alpha=4.0), near), ref)
        ys, xs = np.nonzero(near)
        yb, xb = near.view(bool).nonzero()
        assert np.array_equal(ys, yb) and np.array_equal(xs, xb)


def _plain_split(self, m, dq, full_size=None):
    """DepthSegmenter._split_by_depth as it was written before the speed-up (statistics, numpy bit ops)."""
    # the mask's pixels with a disparity (dq is uint8: 0 = none): their count and range, by OpenCV on the crop
    has = cv2.bitwise_and(cv2.compare(m, 0, cv2.CMP_GT), cv2.compare(dq, 0, cv2.CMP_GT))
    if cv2.countNonZero(has) < 50:
        return m
    v_min, v_max = cv2.minMaxLoc(dq, has)[:2]
    if (int(v_max) - int(v_min)) / 4.0 < self.split_depth_px:  # no blob can hold two groups that far apart: nothing to cut
        return m
    n, lab, st, _ = cc_stats(m)
    k = np.ones((3, 3), np.uint8)
    big = np.flatnonzero(st[1:, cv2.CC_STAT_AREA] >= 0.02 * (full_size or m.size)) + 1
    for j in (int(q) for q in big):
        bx, by, bw, bh = (int(q) for q in st[j, :4])  # the blob's box: all per-pixel work below on it only
        blob = lab[by:by + bh, bx:bx + bw] == j
        dqb = dq[by:by + bh, bx:bx + bw]
        v = dqb[blob & (dqb > 0)]
        if len(v) < 50:
            continue
        t, _ = cv2.threshold(v.reshape(-1, 1), 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
        # order statistics from the histogram (v is uint8): the two groups' sizes and medians
        cnt = np.bincount(v, minlength=256)
        cum = np.cumsum(cnt)
        n_lo = int(cum[int(t)])
        n_hi = len(v) - n_lo
        if min(n_lo, n_hi) < 0.15 * len(v):
            continue

        def kth(q):  # the q-th smallest value of v (0-based)
            return int(np.searchsorted(cum, q, side="right"))

        med_lo = 0.5 * (kth((n_lo - 1) // 2) + kth(n_lo // 2))
        med_hi = 0.5 * (kth(n_lo + (n_hi - 1) // 2) + kth(n_lo + n_hi // 2))
        if (med_hi - med_lo) / 4.0 < self.split_depth_px:
            continue
        # two groups, not one hand spanning depths (a tilted hand): a clear valley between the two peaks
        hist = cnt.reshape(128, 2).sum(axis=1).astype(np.float64)
        hist = np.convolve(hist, np.ones(3) / 3.0, mode="same")
        tb = int(t) // 2
        p_lo, p_hi = int(np.argmax(hist[:tb + 1])), tb + 1 + int(np.argmax(hist[tb + 1:]))
        if p_hi - p_lo < 2 or hist[p_lo:p_hi + 1].min() > 0.5 * min(hist[p_lo], hist[p_hi]):
            continue
        # pixels without a disparity go with their nearest labelled neighbour (a small dilation of each side);
        # on the blob's box plus a margin (the dilations must not be cut by the box)
        x0, y0 = max(0, bx - 5), max(0, by - 5)
        x1, y1 = min(m.shape[1], bx + bw + 5), min(m.shape[0], by + bh + 5)
        blob = lab[y0:y1, x0:x1] == j
        dqb = dq[y0:y1, x0:x1]
        b8 = blob.view(np.uint8)                               # 0/1, for OpenCV's bitwise operations
        near_side = (blob & (dqb > t)).view(np.uint8)
        far_side = (blob & (dqb > 0) & (dqb <= t)).view(np.uint8)
        for _ in range(3):
            grow_n = cv2.bitwise_and(cv2.dilate(near_side, k), b8) & (1 - far_side)
            grow_f = cv2.bitwise_and(cv2.dilate(far_side, k), b8) & (1 - near_side)
            near_side, far_side = near_side | grow_n, far_side | grow_f
        seam = cv2.bitwise_and(cv2.dilate(near_side, k), cv2.dilate(far_side, k))  # a seam between them
        m[y0:y1, x0:x1][(b8 & seam) > 0] = 0
    return m


def _two_depth_masks(rng, n_noise):
    """A work-resolution mask crop with two touching blobs at two depths (a pointer on a palm), one tilted blob
    (depth spread, one group), and ``n_noise`` small blobs; dq in quarter pixels (0: no disparity)."""
    m = np.zeros((140, 170), np.uint8)
    dq = np.zeros(m.shape, np.uint8)
    cx, cy = int(rng.integers(50, 70)), int(rng.integers(55, 80))
    cv2.circle(m, (cx, cy), int(rng.integers(28, 36)), 255, -1)
    cv2.circle(dq, (cx, cy), 36, int(rng.integers(60, 80)), -1)
    px, py = cx + int(rng.integers(25, 35)), cy - int(rng.integers(0, 15))
    cv2.ellipse(m, (px, py), (26, 18), 30, 0, 360, 255, -1)
    cv2.ellipse(dq, (px, py), (28, 20), 30, 0, 360, int(rng.integers(95, 120)), -1)
    yy, xx = np.mgrid[0:140, 0:170]
    tilt = (xx > 125) & (yy > 20) & (yy < 120)
    m[tilt] = 255
    dq[tilt] = (50 + 0.6 * (yy[tilt] - 20)).astype(np.uint8)
    for _ in range(n_noise):
        x, y = int(rng.integers(0, 165)), int(rng.integers(0, 135))
        m[y:y + 3, x:x + 3] = 255
    spread = rng.integers(-5, 6, m.shape)               # matching noise: each group a spread of disparities
    dq = np.where(dq > 0, np.clip(dq.astype(int) + spread, 1, 255), 0).astype(np.uint8)
    holes = rng.random(m.shape) < 0.05
    dq[holes] = 0                                      # pixels without a disparity
    return m, dq


def test_depth_split_equals_the_plain_split():
    from blender_handar.depthseg import DepthSegmenter

    seg = DepthSegmenter(StereoRig(ideal_rig()))
    rng = np.random.default_rng(4)
    cut = 0
    for rep in range(24):
        m, dq = _two_depth_masks(rng, n_noise=[0, 3, 12][rep % 3])   # few labels / many labels (statistics path)
        a = seg._split_by_depth(m.copy(), dq, 213 * 160)
        b = _plain_split(seg, m.copy(), dq, 213 * 160)
        assert np.array_equal(a, b)
        cut += not np.array_equal(a, m)
    assert cut >= 12  # the touching pair is cut in most of them
