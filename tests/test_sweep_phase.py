"""The dense outline sweep's phase invariance (issue 5): its k x k block grid on the right view starts where the
search window puts it (set by d0), and the parabola's sub-pixel disparities lock to that grid; with the sweep run
at every phase of the grid (StereoSettings.dense_phases >= k) the fitted palm plane no longer moves with d0."""

import numpy as np

from blender_handar.commands.bench import ideal_rig, planar_hand_pair, pose_matrix, truth_hands
from blender_handar.stereo import StereoRig, StereoSettings, dense_outline_disparity, fit_disparity_plane


def _hand(seed, tilt, z):
    calib = ideal_rig()
    left, right, truth = planar_hand_pair(calib, pose_matrix([0.01, 0.0, z], *tilt), seed=seed)
    rig = StereoRig(calib)
    hl, _ = truth_hands(calib, truth)
    cnt = rig.rectify_points("left", np.asarray(hl.contour, np.float64).reshape(-1, 2))
    return rig, left, right, cnt, float(hl.palm_radius), rig.f * rig.B / z


def _centre_disparities(case, settings, shifts=(0.0, 0.5, 1.0, 1.5)):
    rig, left, right, cnt, r, d0 = case
    pl = cnt.mean(axis=0)
    out = []
    for sh in shifts:
        samples = dense_outline_disparity(rig, left, right, cnt, r, d0 + sh, settings)
        assert len(samples) > 300
        (a, b, c), _ = fit_disparity_plane(samples, settings.plane_ransac_px, irls=settings.plane_irls)
        out.append(a * pl[0] + b * pl[1] + c)
    return np.array(out)


def test_palm_plane_does_not_move_with_the_search_window_centre():
    case = _hand(2, (0, 0, 30), 0.5)  # palm radius ~50 px: k = 3 working blocks
    k = round(case[4] / StereoSettings().dense_outline_px)
    assert k == 3
    one = _centre_disparities(case, StereoSettings(dense_phases=1))
    every = _centre_disparities(case, StereoSettings(dense_phases=k))
    # one grid phase (HEAD's sweep): the plane's disparity at the palm centre moves by ~0.3 px with d0
    assert np.ptp(one) > 0.15
    # every phase: invariant (the search window's ends may still change a few samples)
    assert np.ptp(every) < 0.02
    assert abs(every.mean() - one.mean()) < 0.3


def test_phase_average_keeps_the_sample_layout():
    rig, left, right, cnt, r, d0 = _hand(4, (-25, -10, 10), 0.55)
    st1, st3 = StereoSettings(dense_phases=1), StereoSettings(dense_phases=3)
    a = dense_outline_disparity(rig, left, right, cnt, r, d0, st1)
    b = dense_outline_disparity(rig, left, right, cnt, r, d0, st3)
    # the same left windows (positions on the reduced grid), fewer or as many (all phases must agree)
    pa = {(round(u, 3), round(v, 3)) for u, v in a[:, :2]}
    pb = {(round(u, 3), round(v, 3)) for u, v in b[:, :2]}
    assert len(pb - pa) < 0.1 * len(pb)
    assert abs(np.median(a[:, 2]) - np.median(b[:, 2])) < 0.2


def test_every_phase_in_one_pass_equals_the_phases_one_by_one():
    # the band sweep's one-pass mode (block means at every full-res column) against the phase-by-phase sweeps
    # (full grids, one right region per phase): the same disparities at k = 3 (the block means round alike),
    # within the reductions' rounding at k = 4
    from blender_handar.stereo import zncc_sweep

    for args, k, tol in (((2, (0, 0, 30), 0.5), 3, 1e-9), ((0, (15, -20, 5), 0.45), 4, 0.05)):
        rig, left, right, cnt, r, d0 = _hand(*args)
        s = StereoSettings().dense_outline_px / r
        assert round(1 / s) == k
        x0, y0 = np.floor(cnt.min(axis=0)).astype(int)
        x1, y1 = np.ceil(cnt.max(axis=0)).astype(int) + 1
        a = (rig, left, right, (x0, y0, x1, y1), d0 - 14, d0 + 14, s, 7)
        one = zncc_sweep(*a, left_polygon=cnt, only=True, band=2, compact=True, phases=k)
        each = zncc_sweep(*a, left_polygon=cnt, only=True, band=2, phases=k)
        plain = zncc_sweep(*a, left_polygon=cnt, only=True, band=2, compact=True)
        sel = each["band"]
        assert len(one["d"]) == sel.sum() > 300
        both = one["inner"] & each["inner"][sel]
        assert both.sum() > 0.9 * len(both)
        assert np.median(np.abs(one["d"][both] - each["d"][sel][both])) <= tol
        # and not the one-phase sweep
        assert np.median(np.abs(one["d"][both] - plain["d"][both])) > 0.05
