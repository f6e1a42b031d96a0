"""Speed rewrites in stereo.py give exactly the numbers of the plain versions they replace (no timing here)."""

import numpy as np

from blender_handar.stereo import _parabola_peak, _row_extents


def _row_extents_plain(cnt, y0, y1, nbins):
    lo = np.full(nbins, np.inf)
    hi = np.full(nbins, -np.inf)
    if len(cnt):
        b = np.floor((cnt[:, 1] - y0) / max(y1 - y0, 1e-9) * nbins).astype(int)
        ok = (b >= 0) & (b < nbins)
        with np.errstate(invalid="ignore"):   # (NaN x in the test contours)
            np.minimum.at(lo, b[ok], cnt[ok, 0])
            np.maximum.at(hi, b[ok], cnt[ok, 0])
    out = np.column_stack([lo, hi])
    out[~np.isfinite(out)] = np.nan
    return out


def _parabola_peak_plain(z):
    nk = z.shape[0]
    bs = z.argmax(axis=0)
    peak = np.take_along_axis(z, bs[None], 0)[0]
    zm = np.take_along_axis(z, np.clip(bs - 1, 0, nk - 1)[None], 0)[0]
    zp = np.take_along_axis(z, np.clip(bs + 1, 0, nk - 1)[None], 0)[0]
    inner = (bs > 0) & (bs < nk - 1)
    den = zm - 2 * peak + zp
    ok = inner & (den < -1e-9)
    delta = np.where(ok, 0.5 * (zm - zp) / np.where(ok, den, -1.0), 0.0)
    return peak, inner, bs + np.clip(delta, -0.5, 0.5)


def test_row_extents_equal_the_plain_ufunc_at_version():
    rng = np.random.default_rng(3)
    th = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    hand = np.column_stack([300 + 80 * np.cos(th) + rng.normal(0, 3, th.size), 240 + 150 * np.sin(th)])
    cases = [(hand, 100.0, 380.0, 24), (hand, 200.0, 260.0, 24),   # all bands full / points outside the range
             (hand, 500.0, 600.0, 8),                                # no point in range: all NaN
             (np.round(hand), 90.5, 391.25, 17), (np.zeros((0, 2)), 0.0, 10.0, 5),
             (np.array([[np.nan, 120.0], [5.0, 120.0], [np.inf, 300.0], [7.0, 300.0]]), 100.0, 380.0, 4)]
    for cnt, y0, y1, nb in cases:
        a, b = _row_extents(cnt, y0, y1, nb), _row_extents_plain(cnt, y0, y1, nb)
        assert a.shape == b.shape == (nb, 2)
        assert np.array_equal(a, b, equal_nan=True)
    assert np.isnan(_row_extents(hand, 500.0, 600.0, 8)).all()
    assert np.isfinite(_row_extents(hand, 100.0, 380.0, 24)).all()


def test_parabola_peak_equals_take_along_axis_version():
    rng = np.random.default_rng(5)
    for shape in ((11, 700), (8, 3, 250), (3, 1), (1, 40)):
        z = rng.normal(0, 1, shape).astype(np.float32)
        z[:, ::7] = 0.25  # ties: argmax takes the first
        for got, want in zip(_parabola_peak(z), _parabola_peak_plain(z)):
            assert got.shape == want.shape and got.dtype == want.dtype
            assert np.array_equal(got, want)
    peak, inner, m = _parabola_peak(np.array([[0.0], [1.0], [0.5]], np.float32))
    assert inner[0] and 1.0 < m[0] < 1.5 and peak[0] == 1.0
