"""Exact speed-ups of the stereo tracker (fourth session): each fast path gives the same numbers, bit for bit, as
the plain computation it replaces (written out here as the reference)."""

import cv2
import numpy as np

from blender_handar.commands.bench import ideal_rig, planar_hand_pair, pose_matrix, truth_hands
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
