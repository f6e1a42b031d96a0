"""Stereo for hands: rectify detected points, associate hands across the two views, match their features,
triangulate, and fit the palm plane from dense disparity over the palm. No bpy.

Everything 3D here is in the RECTIFIED left camera frame (x_rect = R1 @ x_left, OpenCV axes, metres);
:mod:`.pose` turns it into the unrectified left camera frame.

Speed: nothing here remaps whole images. Detected points are rectified with ``cv2.undistortPoints`` (exact for
points), and only the small palm region of each view is resampled (``cv2.remap`` on a slice of the rectification
maps, computed once) for dense matching, at reduced resolution.
"""

from __future__ import annotations

import dataclasses
import math
import threading

import cv2
import numpy as np

from .errors import HandARError
from .pose import cross3, vnorm


@dataclasses.dataclass
class StereoSettings:
    z_min_m: float = 0.2            # depth gate: hands are within arm's reach ...
    z_max_m: float = 0.85           # ... and skin-coloured walls, doors and faces further away are rejected
    max_row_error_px: float = 12.0  # association without outlines: |v_left - v_right| of the palm centres
    min_row_overlap: float = 0.6    # association: vertical overlap of the two rectified outlines
    tip_row_error_px: float = 6.0   # fingertip / valley matching along epipolar rows
    tip_depth_window_m: float = 0.12  # a fingertip's depth must be this close to the palm's
    dense_palm_px: float = 14.0     # dense palm disparity: working resolution, in pixels across the palm radius
    dense_window: int = 7           # ZNCC window (pixels at dense_scale), odd
    dense_residual_px: float = 0.0  # >0: warp the right view by a prior plane from the outlines, search +- this
    dense_search_px: float = 14.0   # +- disparity search around the palm centres' disparity (full-res px)
    dense_min_zncc: float = 0.85
    dense_min_texture: float = 4.0  # grey-level standard deviation in a window below which a pixel is not used
    plane_ransac_px: float = 0.6    # inlier threshold of the RANSAC plane, in full-res disparity pixels
    plane_irls: float = 5.0         # >0: Tukey-weighted refinement of an outline plane (the palm disc is flat:
    #                                 RANSAC alone), scale this many RANSAC thresholds
    palm_sample_fraction: float = 0.8  # dense samples inside this fraction of the palm radius
    min_plane_points: int = 12
    plane_for_open_only: bool = True  # palm plane (pose) for open(-ish, >= 3 fingers) hands only; others (point,
    #                                   grab): fingertip depths only, a fraction of the work
    center_from_tip_r: float = 3.3  # open hand: palm centre this many palm radii from the far end (0: off);
    #                                 synthetic GT masks give 3.17-3.34 (far end / track median radius), end to end
    #                                 3.38-3.43 (masks a little thinner): 3.2 -> 3.3 held-out seed 23 7.2 -> 5.5 mm
    center_from_webs: float = 0.6   # open hand with >= 2 finger webs (valleys between two neighbouring long
    #                                 fingers): palm centre this many palm WIDTHS below the deepest web (0: off;
    #                                 then the far-end rule above). The palm centre (the largest circle inside
    #                                 the palm body: no fingers, thumb or forearm) touches the palm's two sides
    #                                 and its top at the finger bases, so it lies about half a palm width below
    #                                 the webs; webs and the palm's width do not move with finger flexion (the
    #                                 far end does) or with the wrist and thumb (the distance-transform radius
    #                                 does). The DEEPEST web: a skin mask fills the shadowed V between fingers
    #                                 (segmented webs 5-13 mm above the ground-truth masks' on the synthetic
    #                                 sessions), which only makes webs shallower. Off the synthetic GT masks' and
    #                                 segmented masks' (deepest web - true centre) / width: 0.55-0.66 / 0.6-0.7
    #                                 (_center_from_webs); needs the far-end rule on (center_from_tip_r)
    center_on_middle: bool = True   # ... and then the palm centre across the hand on the line through that base
    #                                 along +Y (the palm frame's definition): 19 sessions centre <= 5 mm 5 -> 6,
    #                                 mean 11.22 -> 11.01 mm (static54 5.9 -> 4.0, static55 9.3 -> 7.9), held-out =
    axis_from_webs: float = 20.0    # open hand, thumb and four fingers apart with the middle finger's two webs
    #                                 seen: +Y from the arm's end of the detector's wrist->fingers line to the middle
    #                                 finger's base (_axis_through_middle), when within this many degrees of the
    #                                 detector's direction (0: off). The detector's line runs through its palm
    #                                 centre, which sits across the hand towards the thumb: +Y tilted 2-4 deg
    tip_dense_radius: float = 0.6   # fingertip depth from dense outline samples within this many radii
    center_across: bool = True      # open hand: palm centre across the hand = the middle of the palm's width
    center_across_still_width: float = 2.5  # a still anchor's (span_limit_m given) slice across the palm counts
    #                                 when at most this many radii wide (else CENTER_ACROSS_MAX_W 2.4): the widest
    #                                 slice that counts on a still hand flickers about the limit (static: 2.39/2.42)
    #                                 -> 2 modes
    plane_source: str = "outline"   # palm plane from: "outline" (silhouette band), "palm" (palm disc), "both"
    outline_depth_m: float = 0.0085 # outline (mid-plane) -> palm front surface, towards the camera
    center_mid_plane: bool = True   # the palm centre (from the silhouette) lifted onto the outline's mid-plane,
    #                                 then moved along the normal to the front (not along its view ray: on a hand
    #                                 tilted by a the ray lands outline_depth_m x tan(a) to the side, 8.5 mm at 45 deg)
    palm_faces_camera: bool = True
    dense_outline_px: float = 16.0  # outline disparity: working resolution in pixels across the palm radius
    dense_phases: int = 1           # outline sweep at this many phases of the right view's k x k block grid,
    #                                 the parabolas' sub-pixel disparities averaged (>= k: every phase, in one
    #                                 pass for the 8-bit band sweep; zncc_sweep, _phase_averaged_sweep; 1: off).
    #                                 The grid's phase follows the search window (d0), and the parabola locks to
    #                                 it: with one phase a 0.5-0.75 px move of d0 moves the plane. OFF by default:
    #                                 8 (every phase for k <= 8) adds ~2-3 ms/pair to the stereo stage (handar
    #                                 bench 142/129 -> 97/105 pairs/s mean; sessions static53 4.0 -> 6.1-7.4,
    #                                 sample demo 5.0 -> 7.3-8.3 ms stereo), and two 19-session means get worse.
    #                                 Measured at 8 (bench_tracking, 19 sessions, each with d0 + 0, +-0.5, +-0.75
    #                                 px): spread over those d0 of the tracking centre median <= 0.05 mm on all
    #                                 10 statics but held_static23 (HEAD 0-1.45 mm), normal median spread mean
    #                                 0.69 -> 0.21 deg (held_static41 1.71 -> 0, static53 2.39 -> 0.14), static55
    #                                 usable spread 36.7 -> 0 %; demos not (demo64 usable spread 0 -> 21 %, its
    #                                 anchor-claim frames). Means over the shifts, 19 sessions: tracking pose 91.2
    #                                 -> 91.7 %, usable 85.4 -> 86.1 %, centre 14.84 -> 14.74 mm, normal 3.00 ->
    #                                 2.86, rotation 8.07 -> 8.68 deg (held_demo23, a wrong-hand session with 0 %
    #                                 usable whose HEAD rotation swings 52 -> 113 deg with d0; 18 sessions: 4.26 ->
    #                                 4.14), static filtered jitter 2.72 -> 2.65 mm, 0.88 -> 0.74 deg; independent
    #                                 pose 86.2 -> 85.5 % (demo64, held_demo23), usable 75.0 -> 74.3 % (held_static23
    #                                 82 -> 71 % while its centre/normal medians improve 17 -> 16 mm, 5.8 -> 5.4
    #                                 deg), centre 15.3 -> 15.0 mm, normal 3.28 -> 3.18, rotation 10.0 -> 8.8 deg.
    #                                 bench_real_stereo: palm normal median 5.0 -> 4.6 deg, open hands' plane 1.3 mm
    #                                 / 1.4 deg -> 0.6 mm / 1.1 deg. 2 phases: ~half the cost, mixed (demo64 usable
    #                                 spread 0 -> 25 %, tracking centre mean 14.84 -> 15.04 mm)
    outline_max_r: float = 0.0      # outline samples within this many palm radii of the palm centre (0: all)
    outline_min_along: float | None = -1.5  # outline samples beyond this many radii along wrist->fingers from
    #                                 the palm centre (None: all): the wrist bends, the forearm's outline is not
    #                                 in the palm plane (e2e: static normal 2.4 -> 2.1 deg, rotation jitter 0.43
    #                                 -> 0.34; held-out tilted static seed 41 rotation 1.6 -> 0.8, seed 23 4.0 ->
    #                                 3.5 deg normal; demo/demo7/sample/static3 within 0.1 deg)
    span_margin_r: float = 0.1      # span limit (see stereo_hand's ``span_limit_m``) minus this many palm radii
    thumb_to_r: float = 0.7         # a thumb sticking out sideways near the palm (its tip >= thumb_min_lateral_r
    thumb_min_lateral_r: float = 1.2  # radii across the wrist->fingers axis, < thumb_max_along_r radii along it
    thumb_max_along_r: float = 1.0  # from the palm centre): its outline within thumb_exclude_r radii of the
    thumb_exclude_r: float = 0.6    # segment tip -> thumb_to_r radii from the centre is out of the palm plane
    #                                 (other thumbs, or thumb_to_r 0: 0.6 r discs from the tip half way to the
    #                                 centre). With the left depth band (pad_left) the full thumb is in the mask
    #                                 and pulled the plane: sample demo normal 3.4 -> 3.1 deg, static3 3.1 -> 2.9
    rim_radius_m: float = 0.0       # > 0: the outline is the hand's occluding contour, not its mid-plane: the edge
    #                                 of a palm or finger is rounded (radius ~ half its thickness), and on a tilted
    #                                 hand the view ray grazes it in front of the mid-plane on one side and behind
    #                                 it on the other, which turns an outline plane towards the camera; the samples
    #                                 are moved onto the mid-plane first (rim_corrected). The synthetic outline
    #                                 samples' offsets from the true mid-plane regress on this model with a radius
    #                                 of 9.3-9.5 mm. OFF by default. Measured at 0.009 (bench_tracking, 9 sessions,
    #                                 tracking mode): palm normal static3 2.9 -> 1.6, held-out static 23 4.1 -> 2.0,
    #                                 static 1.9 -> 1.2 deg (independent: 7 of 8 sessions better or equal, mean 3.0
    #                                 -> 2.3), rotation static3 3.0 -> 1.6, held-out demo 31 4.8 -> 4.5; pose rates
    #                                 equal; but static3's filtered jitter 0.13 -> 0.83 mm (its raw poses flip
    #                                 between two sample sets, and the correction evened the split), held-out static
    #                                 41 normal 0.8 -> 1.5 deg, sample centre 4.4 -> 4.8 mm
    rim_max_turn_deg: float = 10.0  # the corrected plane may turn at most this far from the uncorrected one (the
    #                                 model's own turn is below ~atan(2 rho / palm width) = 12 deg at grazing views)
    outline_erode_px: int = 0       # matching mask: the outline minus this many working pixels (mixed pixels)
    outline_band: int = 2           # outline samples within this many working pixels of the contour


@dataclasses.dataclass
class StereoHand:
    """A hand seen in both views, with 3D features in the rectified left frame."""
    left: object                     # perception Hand (left image coordinates)
    right: object                    # perception Hand (right image coordinates)
    palm_left_rect: np.ndarray       # (2,) palm centre in the rectified left image
    palm_right_rect: np.ndarray
    disparity: float                 # palm disparity (from the plane when there is one)
    palm_center: np.ndarray          # (3,) on the palm plane
    plane_normal: np.ndarray | None  # (3,) unit, sign not yet oriented; None when no plane could be fitted
    plane_inliers: int
    fingertips: list                 # per LEFT fingertip: (3,) or None when it has no match
    valleys: list                    # per LEFT valley: (3,) or None
    fingertips_left_rect: np.ndarray  # (n, 2)
    valleys_left_rect: np.ndarray    # (m, 2)
    dense_points: np.ndarray | None = None  # (k, 3) u, v, d samples used (full-res rectified px), for debugging
    axis: np.ndarray | None = None   # (3,) unit +Y on the palm plane (towards the fingers)
    axis_webs: np.ndarray | None = None  # (3,) unit +Y through the middle finger's base (_axis_through_middle),
    #                                      when its webs were seen (then ``axis`` is it)
    palm_center_dt: np.ndarray | None = None  # the detector's palm centre on the plane (before the tip rule)
    radius_m: float | None = None    # this view's palm radius (distance transform) in metres on the plane
    far_along_m: float | None = None  # the open hand's far end (middle fingertip), metres from the centre along +Y
    span_m: float | None = None      # open 5-finger hand: far end -> wrist-most outline point (metres, on the plane)
    web_far_m: float | None = None   # this frame's far end -> palm centre distance from the finger webs (metres
    #                                  along +Y; _center_from_webs), None when the webs were not seen


class StereoRig:
    """The rectified geometry of a calibrated pair, and point rectification without image remapping."""

    def __init__(self, calib, rectified_input: bool = False):
        self.calib = calib
        self.image_size = tuple(int(v) for v in calib.image_size)
        self.rectified_input = bool(rectified_input) or calib.is_rectified(tol=1e-9)
        if self.rectified_input and calib.is_rectified(tol=1e-6):
            # an identity-kind calibration of already rectified frames
            K = np.asarray(calib.K1, np.float64)
            self.f, self.fy, self.cx, self.cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
            self.cx2 = self.cx
            self.B = float(-calib.T[0, 0])
            self.R1 = np.eye(3)
        else:
            # raw frames (points rectified here), or frames rectified with this calibration's R1/P1 (R1 is still
            # needed to report poses in the unrectified left camera)
            P1, P2 = np.asarray(calib.P1, np.float64), np.asarray(calib.P2, np.float64)
            if abs(P2[1, 3]) > 1e-6 * abs(P2[0, 3]) + 1e-9:
                raise HandARError("vertical stereo rigs are not supported (P2 has a y translation)")
            self.f, self.fy, self.cx, self.cy = P1[0, 0], P1[1, 1], P1[0, 2], P1[1, 2]
            self.cx2 = P2[0, 2]
            self.B = float(-P2[0, 3] / P2[0, 0])
            self.R1 = np.asarray(calib.R1, np.float64)
        if not self.B > 0:
            raise HandARError("the calibration's right camera must lie to the right of the left one "
                              "(T = (-baseline, 0, 0) after rectification)")
        self._maps = None

    # --- points ---------------------------------------------------------------------------------------------
    def rectify_points(self, side: str, pts) -> np.ndarray:
        """(n, 2) pixel coordinates in the raw ``side`` image -> rectified pixel coordinates."""
        p = np.asarray(pts, np.float64).reshape(-1, 2)
        if self.rectified_input or len(p) == 0:
            return p.copy()
        c = self.calib
        K, D, R, P = (c.K1, c.D1, c.R1, c.P1) if side == "left" else (c.K2, c.D2, c.R2, c.P2)
        return cv2.undistortPoints(p.reshape(-1, 1, 2), K, D, R=R, P=P).reshape(-1, 2)

    def unrectify_left(self, pts_rect) -> np.ndarray:
        """Rectified left pixels -> raw left pixels (for overlays and palm_center_px)."""
        p = np.asarray(pts_rect, np.float64).reshape(-1, 2)
        if self.rectified_input or len(p) == 0:
            return p.copy()
        rays = np.column_stack([(p[:, 0] - self.cx) / self.f, (p[:, 1] - self.cy) / self.fy, np.ones(len(p))])
        rays = rays @ self.R1  # back to the unrectified left camera
        c = self.calib
        out, _ = cv2.projectPoints(rays.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), c.K1, c.D1)
        return out.reshape(-1, 2)

    def disparity_offset(self) -> float:
        return float(self.cx - self.cx2)

    def depth_to_disparity(self, z: float) -> float:
        return self.f * self.B / z + self.disparity_offset()

    def triangulate(self, uv_left, disparity) -> np.ndarray:
        """Rectified left pixels (n, 2) and disparities (n,) -> (n, 3) points in the rectified left frame."""
        p = np.asarray(uv_left, np.float64).reshape(-1, 2)
        d = np.asarray(disparity, np.float64).reshape(-1) - self.disparity_offset()
        with np.errstate(divide="ignore"):
            z = self.f * self.B / d
        return np.column_stack([(p[:, 0] - self.cx) * z / self.f, (p[:, 1] - self.cy) * z / self.fy, z])

    def ray(self, uv_left) -> np.ndarray:
        u, v = np.asarray(uv_left, np.float64).reshape(2)
        return np.array([(u - self.cx) / self.f, (v - self.cy) / self.fy, 1.0])

    def project(self, X) -> np.ndarray:
        X = np.asarray(X, np.float64).reshape(-1, 3)
        return np.column_stack([self.f * X[:, 0] / X[:, 2] + self.cx, self.fy * X[:, 1] / X[:, 2] + self.cy])

    # --- image regions ---------------------------------------------------------------------------------------
    def maps(self):
        if self._maps is None and not self.rectified_input:
            self._maps = self.calib.rectify_maps(cv2.CV_16SC2)
        return self._maps

    def rectified_roi(self, side: str, image, x0: int, y0: int, x1: int, y1: int):
        """The rectified image over columns x0..x1-1, rows y0..y1-1 (clipped to the image; returns the patch
        and its actual (x0, y0))."""
        w, h = self.image_size
        x0, y0, x1, y1 = max(0, x0), max(0, y0), min(w, x1), min(h, y1)
        if x1 <= x0 or y1 <= y0:
            return None, (x0, y0)
        if self.rectified_input:
            return image[y0:y1, x0:x1], (x0, y0)
        (m1, m2) = self.maps()[0 if side == "left" else 1]
        patch = cv2.remap(image, m1[y0:y1, x0:x1], m2[y0:y1, x0:x1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return patch, (x0, y0)

    def rectify_image(self, side: str, image):
        """Whole rectified image (for overlays and debugging; the tracker itself does not need it)."""
        if self.rectified_input:
            return image
        (m1, m2) = self.maps()[0 if side == "left" else 1]
        return cv2.remap(image, m1, m2, cv2.INTER_LINEAR)


def median(values) -> float:
    """``float(np.median(values))`` of a 1-D sequence (floats or ints; NaN when it holds a NaN or nothing), bit for
    bit (the same order statistics by one partition, the mean of the two middle ones as ``np.mean`` takes it),
    without np.median's general-axis machinery (~5 us instead of ~25-50 us on the tracker's small arrays)."""
    v = np.asarray(values)
    if v.dtype.kind == "f" and v.dtype != np.float64:  # np.median computes in float32/float16 there
        return float(np.median(v))
    v = v.astype(np.float64, copy=False).reshape(-1)
    n = v.size
    if n == 0:
        return float("nan")
    h = n // 2
    p = np.partition(v, [h - 1, h, n - 1] if n % 2 == 0 else [h, n - 1])
    if p[n - 1] != p[n - 1]:  # NaN (sorted last)
        return float("nan")
    return float(p[h]) if n % 2 else float((p[h - 1] + p[h]) / 2.0)


# --- association ---------------------------------------------------------------------------------------------

def _pts(hand, name) -> np.ndarray:
    v = getattr(hand, name, None)
    if v is None:
        return np.zeros((0, 2))
    a = np.asarray(v, np.float64)
    return a.reshape(-1, 2) if a.size else np.zeros((0, 2))


def _row_extents(cnt, y0: float, y1: float, nbins: int):
    """Per row band between y0 and y1: (min x, max x) of the contour points in it (NaN where there are none)."""
    out = np.full((nbins, 2), np.nan)
    if len(cnt):
        b = np.floor((cnt[:, 1] - y0) / max(y1 - y0, 1e-9) * nbins).astype(int)
        ok = (b >= 0) & (b < nbins)
        bo = b[ok]
        if len(bo):
            # per band by sorting the points by band and reducing each run (the same minima and maxima as
            # np.minimum.at / np.maximum.at into +-inf-initialised bins, ~2x cheaper)
            order = np.argsort(bo, kind="stable")
            bs = bo[order]
            xs = cnt[ok, 0][order]
            starts = np.flatnonzero(np.concatenate(([True], bs[1:] != bs[:-1])))
            ids = bs[starts]
            out[ids, 0] = np.minimum.reduceat(xs, starts)
            out[ids, 1] = np.maximum.reduceat(xs, starts)
    out[~np.isfinite(out)] = np.nan
    return out


def outline_prior_plane(cl, cr, nbins: int = 24, threshold_px: float = 2.5):
    """A coarse disparity plane (a, b, c) of a hand from its two rectified outlines (the row extremes' shifts at
    their left-view positions), or None."""
    if len(cl) < 8 or len(cr) < 8:
        return None
    lo, hi = max(cl[:, 1].min(), cr[:, 1].min()), min(cl[:, 1].max(), cr[:, 1].max())
    if hi - lo < 8:
        return None
    el, er = _row_extents(cl, lo, hi, nbins), _row_extents(cr, lo, hi, nbins)
    v = lo + (np.arange(nbins) + 0.5) * (hi - lo) / nbins
    pts = np.column_stack([np.concatenate([el[:, 0], el[:, 1]]), np.concatenate([v, v]),
                           np.concatenate([el[:, 0] - er[:, 0], el[:, 1] - er[:, 1]])])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) < 8:
        return None
    fit = fit_disparity_plane(pts, threshold_px)
    if fit is None or fit[1].sum() < 6:
        return None
    return fit[0]


def outline_disparity(cl, cr, nbins: int = 24, spread: bool = False):
    """Robust disparity of a hand from its two rectified outlines: the median over row bands of the shifts of the
    outline's left and right extremes (palm centres from a distance transform need not be the same physical point,
    the outline's extremes on a row nearly are). Returns (disparity, vertical overlap 0..1) or (None, overlap); with ``spread``
    also the median absolute deviation of the row shifts (px): small for the same hand seen twice, large for two
    different outlines."""
    if len(cl) < 3 or len(cr) < 3:
        return (None, 0.0, np.inf) if spread else (None, 0.0)
    ya0, ya1 = cl[:, 1].min(), cl[:, 1].max()
    yb0, yb1 = cr[:, 1].min(), cr[:, 1].max()
    lo, hi = max(ya0, yb0), min(ya1, yb1)
    # the share of the LEFT outline's rows that the right one covers (the right one may run further, e.g. a
    # forearm the left view's features cut off); only the common rows are compared
    overlap = max(0.0, hi - lo) / max(ya1 - ya0, 1e-9)
    if hi - lo < 4:
        return (None, overlap, np.inf) if spread else (None, overlap)
    el = _row_extents(cl, lo, hi, nbins)
    er = _row_extents(cr, lo, hi, nbins)
    d = (el - er).ravel()
    d = d[np.isfinite(d)]
    if len(d) < 3:
        return (None, overlap, np.inf) if spread else (None, overlap)
    if spread:
        med = median(d)
        return med, overlap, median(np.abs(d - med))
    return median(d), overlap


def associate(rig: StereoRig, left_hands, right_hands, settings: StereoSettings, expected=None):
    """Pairs (i, j, palm_left_rect, palm_right_rect, disparity) of the same hand in both views: the same rows
    (vertical overlap of the rectified outlines, or the palm centres' rows without outlines), similar size and
    posture, a disparity within the depth gate (hands within arm's reach; a skin-coloured wall or face further
    away is not paired). ``expected``: per left hand, the disparity its track had in the previous frame (or None):
    a pair whose disparity is more than 25 % (and 10 px) away from it is not that hand (a hand does not change its
    depth by a fifth in one frame; the right view's only blob may be the other hand). Best total cost over all
    assignments (a few hands per view)."""
    if not left_hands or not right_hands:
        return []
    Lc = rig.rectify_points("left", [h.palm_center for h in left_hands])
    Rc = rig.rectify_points("right", [h.palm_center for h in right_hands])
    Lo = [rig.rectify_points("left", _pts(h, "contour")) for h in left_hands]
    Ro = [rig.rectify_points("right", _pts(h, "contour")) for h in right_hands]
    d_lo = rig.depth_to_disparity(settings.z_max_m)
    d_hi = rig.depth_to_disparity(settings.z_min_m)
    cost = np.full((len(left_hands), len(right_hands)), np.inf)
    disp = np.full(cost.shape, np.nan)
    for i, hl in enumerate(left_hands):
        for j, hr in enumerate(right_hands):
            rl, rr = float(hl.palm_radius), float(hr.palm_radius)
            size = abs(math.log(max(rl, 1e-3) / max(rr, 1e-3)))
            if size > 0.5:
                continue
            d, overlap, mad = outline_disparity(Lo[i], Ro[j], spread=True)
            if d is not None and overlap >= settings.min_row_overlap:
                # the same hand's outlines shift alike on every row; another hand's do not (this also
                # separates the two hands when the right view's blobs carry no posture)
                c = (1.0 - overlap) * 2.0 + min(2.0, mad / max(0.25 * rr, 2.0))
            else:  # no outlines, or outlines cut differently in the two views (e.g. at the wrist): palm centres
                dv = abs(Lc[i, 1] - Rc[j, 1])
                tol = settings.max_row_error_px + 0.25 * max(rl, rr)
                if dv > tol:
                    continue
                d = float(Lc[i, 0] - Rc[j, 0])
                c = dv / tol + (1.0 if overlap else 0.0)
            if not (d_lo * 0.9 <= d <= d_hi * 1.1):
                continue
            e = None if expected is None else expected[i]
            if e is not None and abs(d - e) > max(10.0, 0.25 * e):
                continue
            c += 2.0 * size
            if getattr(hr, "posture", None) is not None and getattr(hl, "posture", None) != hr.posture:
                c += 0.5
            if getattr(hr, "extended_fingers", None) is not None and \
                    getattr(hl, "extended_fingers", None) != hr.extended_fingers:
                c += 0.25
            cost[i, j] = c
            disp[i, j] = d
    best, best_cost = [], np.inf
    # exhaustive search over partial matchings (n, m <= ~4): maximise the number of pairs, then minimise cost
    import itertools

    n, m = cost.shape
    for k in range(min(n, m), 0, -1):
        for rows in itertools.combinations(range(n), k):
            for cols in itertools.permutations(range(m), k):
                c = sum(cost[r, q] for r, q in zip(rows, cols))
                if c < best_cost:
                    best_cost, best = c, list(zip(rows, cols))
        if best:
            break
    return [(i, j, Lc[i], Rc[j], float(disp[i, j])) for i, j in best]


def match_points(rig: StereoRig, left_pts_rect, right_pts_rect, d_ref: float, settings: StereoSettings,
                 row_tol: float | None = None):
    """Match rectified points along epipolar rows near a reference disparity: returns, per left point, the
    disparity of its match or NaN. Greedy by cost, one-to-one."""
    L = np.asarray(left_pts_rect, np.float64).reshape(-1, 2)
    R = np.asarray(right_pts_rect, np.float64).reshape(-1, 2)
    out = np.full(len(L), np.nan)
    if len(L) == 0 or len(R) == 0:
        return out
    row_tol = settings.tip_row_error_px if row_tol is None else row_tol
    z_ref = rig.f * rig.B / max(d_ref - rig.disparity_offset(), 1e-6)
    z_near, z_far = max(z_ref - settings.tip_depth_window_m, 0.05), z_ref + settings.tip_depth_window_m
    d_hi, d_lo = rig.depth_to_disparity(z_near), rig.depth_to_disparity(z_far)
    dv = np.abs(L[:, None, 1] - R[None, :, 1])
    d = L[:, None, 0] - R[None, :, 0]
    ok = (dv <= row_tol) & (d >= d_lo) & (d <= d_hi)
    c = np.where(ok, dv / row_tol + np.abs(d - d_ref) / max(d_hi - d_lo, 1e-6), np.inf)
    used_l, used_r = set(), set()
    for flat in np.argsort(c, axis=None):
        i, j = divmod(int(flat), c.shape[1])
        if not np.isfinite(c[i, j]):
            break
        if i in used_l or j in used_r:
            continue
        used_l.add(i)
        used_r.add(j)
        out[i] = d[i, j]
    return out


# --- dense palm disparity ------------------------------------------------------------------------------------

def _gray(img):
    if img.ndim == 3:
        return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    return img


def zncc_sweep(rig: StereoRig, left_img, right_img, box, d_lo: float, d_hi: float, s: float, win: int,
               left_polygon=None, erode_px: int = 1, prior=None, only=None, band: int = 0,
               compact: bool = False, phases: int = 1, phase_px: int = 0):
    """ZNCC plane sweep between the rectified left region ``box`` = (x0, y0, x1, y1) (full-res rectified pixels)
    and the right view, for disparities d_lo..d_hi, at scale ``s`` (both views resized alike) with a ``win``
    square window. Only these regions are resampled. Returns a dict of grids over the valid window centres:
    ``x, y`` (full-res rectified left pixel), ``d`` (sub-pixel disparity), ``peak`` (ZNCC at the best
    disparity), ``inner`` (best not at the ends of the search), ``texture`` (grey-level std in the window) and
    ``s``; or None when the region is too small. With ``left_polygon`` (the hand's rectified left contour, full-res
    pixels) the correlation is computed over the polygon's pixels only (segmentation-aware matching: a window on
    the hand's edge ignores the background behind it, which has another disparity); ``inside`` is then returned
    too. With ``prior`` = (a, b, c), a disparity plane d = a u + b v + c, the right region is first warped by it
    (an affine map, since a plane's disparity is affine in a rectified pair) and d_lo..d_hi is the search around
    it: a tilted hand then needs a few disparities, not its whole depth range. With ``left_polygon`` and
    ``only=True``, ``band`` > 0: the correlation is evaluated on the polygon's outline band (``band`` pixels wide
    at the working scale) only; elsewhere ``peak`` is -1 and ``inner`` False. With ``compact`` as well: only the
    band's centres are returned, as flat arrays in raster order (``x, y, d, peak, inner, texture, support``, their
    grid indices ``iy, ix`` and the grid ``shape``; ``compact`` True): the full grids' entries there, bit for bit.
    ``phase_px``: the right region's origin (so its k x k blocks and the candidate disparities) moved this many
    full-res pixels. ``phases`` > 1: see :func:`_phase_averaged_sweep`."""
    k = max(1, int(round(1.0 / max(s, 1e-3))))
    # every phase of the block grid in one pass (below): the 8-bit compact band sweep without a prior
    allph = phases >= k > 1 and compact and only is True and band > 0 and prior is None and \
        left_polygon is not None and left_img.dtype == np.uint8 and right_img.dtype == np.uint8
    if phases > 1 and not allph:
        return _phase_averaged_sweep(rig, left_img, right_img, box, d_lo, d_hi, s, win, phases,
                                     left_polygon=left_polygon, erode_px=erode_px, prior=prior, only=only,
                                     band=band, compact=compact)
    win = int(win) | 1
    half = win // 2
    x0, y0, x1, y1 = box
    k = max(1, int(round(1.0 / max(s, 1e-3))))  # integer reduction: INTER_AREA's fast path, exact pixel grids
    s = 1.0 / k
    pad = (half + 1) * k + 1
    L, (lx0, ly0) = rig.rectified_roi("left", left_img, x0 - pad, y0 - pad, x1 + pad, y1 + pad)
    if L is None:
        return None
    L = L[: (L.shape[0] // k) * k, : (L.shape[1] // k) * k]
    if min(L.shape[:2]) // k < win + 2:
        return None
    ly1 = ly0 + L.shape[0]

    def reduce(img):
        g = _gray(img)
        if k == 1:
            return g
        g = g[: (g.shape[0] // k) * k, : (g.shape[1] // k) * k]
        return cv2.resize(g, (g.shape[1] // k, g.shape[0] // k), interpolation=cv2.INTER_AREA)

    Lg = reduce(L)
    if prior is None:
        rx0 = int(math.floor(lx0 - d_hi)) - pad + int(phase_px)
        rx1 = int(math.ceil(lx0 + L.shape[1] - d_lo)) + pad
        R, (rxa, _) = rig.rectified_roi("right", right_img, rx0, ly0, rx1, ly1)
        if R is None or R.shape[0] != L.shape[0] or R.shape[1] < k * (win + 2):
            return None
        Rg = reduce(R)
    else:
        # virtual right image W(x, y) = Right(x - prior(x, y), y) over x in [wx0, wx1), built at the reduced
        # resolution from the reduced right region by one affine warp
        pa, pb, pc = (float(v) for v in prior)
        ext = int(math.ceil(max(abs(d_lo), abs(d_hi)))) + pad
        wx0, wx1 = lx0 - ext, lx0 + L.shape[1] + ext
        corners = [(x, y) for x in (wx0, wx1) for y in (ly0, ly1)]
        dp = [pa * x + pb * y + pc for x, y in corners]
        rx0 = int(math.floor(wx0 - max(dp))) - 2 * k + int(phase_px)
        rx1 = int(math.ceil(wx1 - min(dp))) + 2 * k
        Rr, (rxr, _) = rig.rectified_roi("right", right_img, rx0, ly0, rx1, ly1)
        if Rr is None or Rr.shape[0] != L.shape[0] or Rr.shape[1] < k * 2:
            return None
        Rs = reduce(Rr)
        # reduced column j <-> full x = origin + (j + 0.5) k - 0.5 (both W and Rs); rows alike from ly0
        const = ((1.0 - pa) * (wx0 + 0.5 * k - 0.5) - pb * (ly0 + 0.5 * k - 0.5) - pc - rxr + 0.5) / k - 0.5
        M = np.array([[1.0 - pa, -pb, const], [0.0, 1.0, 0.0]], np.float64)
        Rg = cv2.warpAffine(Rs, M, (int(math.ceil((wx1 - wx0) / k)), Lg.shape[0]),
                            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE)
        rxa = wx0
    sx_l = sx_r = s
    # 8-bit views (the usual case): the window sums of the products are exact integers, so the per-disparity
    # volumes are built and box-summed as uint8/uint16 with int32 sums (exact, then float32: < 2^24), bit for bit
    # the float32 volumes' sums at a fraction of the memory traffic
    u8 = Lg.dtype == np.uint8 and Rg.dtype == np.uint8
    Lg8, Rg8 = Lg, Rg
    int_path = u8 and left_polygon is not None  # (all window sums from the 8-bit views: no float copies needed)
    if not int_path:
        Lg = Lg.astype(np.float32)
        Rg = Rg.astype(np.float32)
    hL, wL = Lg.shape
    wR = Rg.shape[1]
    # dense column c of a view covers full-res x = x0 + (c + 0.5)/sx - 0.5; shifts m = 0..nk-1 pair left column
    # c with right column c + smin + m

    def col_r(c_left, d):
        return (lx0 + (c_left + 0.5) / sx_l - 0.5 - d - rxa + 0.5) * sx_r - 0.5

    cmid = wL / 2.0
    smin = int(math.floor(col_r(cmid, d_hi) - cmid))
    smax = int(math.ceil(col_r(cmid, d_lo) - cmid))
    nk = smax - smin + 1
    c0 = max(0, -smin)
    c1 = min(wL, wR - nk + 1 - smin)
    if c1 - c0 < win + 1 or nk < 3 or nk > 500:
        return None
    N = float(win * win)
    ksz = (win, win)

    def box_sum(a):  # window sums at the 'valid' centres
        return cv2.boxFilter(a, -1, ksz, normalize=False, borderType=cv2.BORDER_CONSTANT)[half:-half, half:-half]

    win_view = np.lib.stride_tricks.sliding_window_view
    if not int_path:
        Lc = np.ascontiguousarray(Lg[:, c0:c1])
        # V[y, c, m] = Rg[y, c0 + smin + c + m]: the right pixel for left column c at shift m (a strided view)
        Rv = Rg[:, c0 + smin:]
        V = np.lib.stride_tricks.as_strided(Rv, shape=(hL, c1 - c0, nk), strides=(Rv.strides[0], Rv.strides[1],
                                            Rv.strides[1]), writeable=False)
    inside = None
    if left_polygon is None:
        N = float(win * win)
        SL = box_sum(Lc)
        SLL = box_sum(Lc * Lc)
        SRfull = cv2.boxFilter(Rg, -1, ksz, normalize=False, borderType=cv2.BORDER_CONSTANT)
        SRRfull = cv2.boxFilter(Rg * Rg, -1, ksz, normalize=False, borderType=cv2.BORDER_CONSTANT)
        SR = win_view(SRfull, nk, axis=1)[half:-half, c0 + smin + half:c1 + smin - half, :]
        SRR = win_view(SRRfull, nk, axis=1)[half:-half, c0 + smin + half:c1 + smin - half, :]
        SLR = box_sum(np.ascontiguousarray(Lc[..., None] * V))
        if SLR.ndim == 2:
            SLR = SLR[..., None]
        Nw = N
    else:
        poly = np.asarray(left_polygon, np.float64).reshape(-1, 2)
        cols = (poly[:, 0] - lx0 + 0.5) * sx_l - 0.5 - c0
        rws = (poly[:, 1] - ly0 + 0.5) * s - 0.5
        m = np.zeros((hL, c1 - c0), np.uint8)
        cv2.fillPoly(m, [np.round(np.column_stack([cols, rws]) * 16).astype(np.int32)], 1, cv2.LINE_8, 4)
        if erode_px > 0:  # leave out the mixed hand/background pixels on the outline itself
            m = cv2.erode(m, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * erode_px + 1, 2 * erode_px + 1)))
        inside = m[half:-half, half:-half] > 0

        def box_full(a, ddepth=-1):  # window sums at every pixel (the 'valid' centres are [half:-half, half:-half])
            return cv2.boxFilter(a, ddepth, ksz, normalize=False, borderType=cv2.BORDER_CONSTANT)

        Wc = c1 - c0
        if int_path:
            # the left window sums (mask, values, squares) as integers: uint16 planes (<= 255^2), float32 sums of
            # integers below 2^24 - the float32 sums of the same integers, bit for bit
            Lw16 = np.multiply(Lg8[:, c0:c1], m, dtype=np.uint16)
            S3f = box_full(np.dstack([m, Lw16, np.multiply(Lw16, Lg8[:, c0:c1])]), cv2.CV_32F)
        else:
            w = m.astype(np.float32)
            Lw = Lc * w
            # the window sums (box filters are per channel: the three 2D ones in one call)
            S3f = box_full(np.dstack([w, Lw, Lw * Lc]))
        if int_path:
            # per-shift planes stacked along the rows, (nk * hL, Wc): plane j holds the right view's pixels for
            # shift j (a strided view: Vt[j, y, c] = Rg[y, c0 + smin + c + j]); a valid centre's window lies inside
            # its own plane, so one 2D box filter gives every plane's window sums, and the products' inner loops
            # run along the rows instead of over the nk shifts (~5x faster than the (hL, Wc, nk) layout)
            if allph:
                # every phase o = 0..k-1 of the right view's block grid at once: the k x k block means at every
                # full-res column (Ra[r, x]: rows r k.., columns x.. of the right region; phase o's reduced view
                # is Ra[:, o::k]); shift t = m k + o pairs left column c with Ra column (c0 + smin + c) k + t,
                # i.e. phase o's shift m: nk k shifts, the volume's layout as below with a column step k
                gR = _gray(R)
                Ra = np.ascontiguousarray(cv2.blur(gR, (k, k), anchor=(0, 0), borderType=cv2.BORDER_REPLICATE)
                                          [0: hL * k: k])
                nT = nk * k
                Rv8 = Ra[:, (c0 + smin) * k:]
                need = (Wc - 1) * k + nT
                if Rv8.shape[1] < need:
                    Rv8 = np.pad(Rv8, ((0, 0), (0, need - Rv8.shape[1])), mode="edge")
                Vt = np.lib.stride_tricks.as_strided(Rv8, shape=(nT, hL, Wc), strides=(
                    Rv8.strides[1], Rv8.strides[0], Rv8.strides[1] * k), writeable=False)
                R2 = np.multiply(Rv8[:, :need], Rv8[:, :need], dtype=np.uint16)
                V2t = np.lib.stride_tricks.as_strided(R2, shape=(nT, hL, Wc), strides=(
                    R2.strides[1], R2.strides[0], R2.strides[1] * k), writeable=False)
            else:
                nT = nk
                Rv8 = Rg8[:, c0 + smin:]
                Vt = np.lib.stride_tricks.as_strided(Rv8, shape=(nk, hL, Wc), strides=(
                    Rv8.strides[1], Rv8.strides[0], Rv8.strides[1]), writeable=False)
                # the right view's squares once per pixel (uint16): m V V = m (V V) for a 0/1 m, the same integers
                R2 = np.multiply(Rv8[:, :Wc + nk - 1], Rv8[:, :Wc + nk - 1], dtype=np.uint16)
                V2t = np.lib.stride_tricks.as_strided(R2, shape=(nk, hL, Wc), strides=(
                    R2.strides[1], R2.strides[0], R2.strides[1]), writeable=False)
            # the three products as the channels of one uint16 image (m V, m V^2, m L V: <= 255^2), one box filter
            # for all (integer window sums, int32 inside OpenCV, as float32), (nk, hL * Wc) per sum
            S = np.empty((nT, hL, Wc, 3), np.uint16)
            np.multiply(m, Vt, out=S[..., 0])      # (m is 0/1: no uint8 overflow)
            np.multiply(m, V2t, out=S[..., 1])
            np.multiply(Lw16, Vt, out=S[..., 2])
            Sf = box_full(S.reshape(nT * hL, Wc, 3), cv2.CV_32F).reshape(nT, hL * Wc, 3)
            SRf, SRRf, SLRf = Sf[..., 0], Sf[..., 1], Sf[..., 2]
        else:  # float views: the (hL, Wc, nk) volumes as they were (float sums depend on the summation order)
            WV = np.multiply(w[..., None], V)
            SRf = box_full(WV)
            SRRf = box_full(np.multiply(WV, V, out=WV))
            SLRf = box_full(np.multiply(Lw[..., None], V, out=WV))
            SRf, SRRf, SLRf = (a.reshape(-1, nk).T for a in (SRf, SRRf, SLRf))  # (nk, hL * Wc) views
        if compact and only is True and band > 0:
            # the outline band's centres only, as flat arrays in raster order (the grids' entries there, the same
            # numbers: every step below is elementwise); the window sums read at those centres from the unsliced
            # box filters; shifts along the first axis
            kk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * band + 1, 2 * band + 1))
            sel = inside & (cv2.erode(inside.astype(np.uint8), kk, borderValue=0) == 0)
            iy, ix = sel.nonzero()
            fl = (iy + half) * Wc + (ix + half)
            S3s = S3f.reshape(-1, 3)[fl]
            Nws = np.maximum(S3s[:, 0], 1.0)      # (n,)
            SLs = S3s[:, 1]
            varLs = np.maximum(S3s[:, 2] - SLs * SLs / Nws, 0.0)
            SRs = SRf[:, fl]                       # (nk, n)
            varRs = np.maximum(SRRf[:, fl] - SRs * SRs / Nws, 0.0)
            zs = (SLRf[:, fl] - SLs * SRs / Nws) / np.sqrt(varLs * varRs + 1e-3)
            if allph:
                # per phase o (shifts t = m k + o): the usual peak + parabola; the phases' sub-pixel disparities
                # (and peaks) averaged, a window inner when inner in every phase and the phases agree within k px
                zpk, inner_o, m_sub = _parabola_peak(zs.reshape(nk, k, zs.shape[1]))   # (k, n) each
                cl = (c0 + half + ix).astype(np.float64)
                rows = (half + iy).astype(np.float64)
                xl = lx0 + (cl + 0.5) / sx_l - 0.5
                xr = rxa + np.arange(k)[:, None] + (cl + smin + m_sub + 0.5) * k - 0.5
                yl = ly0 + (rows + 0.5) / s - 0.5
                d_o = xl - xr
                inner = inner_o.all(axis=0) & (d_o.max(axis=0) - d_o.min(axis=0) <= k)
                return {"compact": True, "x": xl, "y": yl, "d": d_o.mean(axis=0), "peak": zpk.mean(axis=0),
                        "inner": inner, "texture": np.sqrt(varLs / Nws), "s": s, "support": Nws / float(win * win),
                        "iy": iy, "ix": ix, "shape": sel.shape}
            peak, inner, m_sub = _parabola_peak(zs)
            cl = (c0 + half + ix).astype(np.float64)
            rows = (half + iy).astype(np.float64)
            xl = lx0 + (cl + 0.5) / sx_l - 0.5
            xr = rxa + (cl + smin + m_sub + 0.5) / sx_r - 0.5
            yl = ly0 + (rows + 0.5) / s - 0.5
            d_out = xl - xr
            if prior is not None:
                d_out = d_out + prior[0] * xr + prior[1] * yl + prior[2]
            return {"compact": True, "x": xl, "y": yl, "d": d_out, "peak": peak, "inner": inner,
                    "texture": np.sqrt(varLs / Nws), "s": s, "support": Nws / float(win * win), "iy": iy, "ix": ix,
                    "shape": sel.shape}
        SR, SRR, SLR = (a.reshape(nk, hL, Wc)[:, half:-half, half:-half].transpose(1, 2, 0)
                        for a in (SRf, SRRf, SLRf))
        Nw, SL, SLL = S3f[half:-half, half:-half, 0:1], S3f[half:-half, half:-half, 1], S3f[half:-half, half:-half, 2]
        Nw = np.maximum(Nw, 1.0)
        N = Nw[..., 0]
    varL = np.maximum(SLL - SL * SL / N, 0.0)
    hv, wv = SL.shape
    if only is not None and inside is not None:
        # the correlation only where the caller will use it (e.g. the outline band): the per-disparity work
        # below on those centres only
        sel = (inside & only) if only is not True else inside.copy()
        if only is True and band > 0:
            kk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * band + 1, 2 * band + 1))
            sel = inside & (cv2.erode(inside.astype(np.uint8), kk, borderValue=0) == 0)
        iy, ix = np.nonzero(sel)
        Nws = Nw[iy, ix]                      # (n, 1)
        SRs, SLs = SR[iy, ix], SL[iy, ix]     # (n, nk), (n,)
        varRs = np.maximum(SRR[iy, ix] - SRs * SRs / Nws, 0.0)
        zs = (SLR[iy, ix] - SLs[:, None] * SRs / Nws) / np.sqrt(varL[iy, ix][:, None] * varRs + 1e-3)
        bs = np.argmax(zs, axis=1)
        r_ = np.arange(len(bs))
        best = np.zeros((hv, wv), np.intp)
        peak = np.full((hv, wv), -1.0, np.float32)
        zm = np.zeros((hv, wv), np.float32)
        zp = np.zeros((hv, wv), np.float32)
        best[iy, ix] = bs
        peak[iy, ix] = zs[r_, bs]
        zm[iy, ix] = zs[r_, np.clip(bs - 1, 0, nk - 1)]
        zp[iy, ix] = zs[r_, np.clip(bs + 1, 0, nk - 1)]
        inner = (best > 0) & (best < nk - 1) & sel
    else:
        varR = np.maximum(SRR - SR * SR / Nw, 0.0)
        z = (SLR - SL[..., None] * SR / Nw) / np.sqrt(varL[..., None] * varR + 1e-3)
        best = np.argmax(z, axis=2)[..., None]
        peak = np.take_along_axis(z, best, 2)[..., 0]
        zm = np.take_along_axis(z, np.clip(best - 1, 0, nk - 1), 2)[..., 0]
        zp = np.take_along_axis(z, np.clip(best + 1, 0, nk - 1), 2)[..., 0]
        best = best[..., 0]
        inner = (best > 0) & (best < nk - 1)
    den = zm - 2 * peak + zp
    ok = inner & (den < -1e-9)
    delta = np.where(ok, 0.5 * (zm - zp) / np.where(ok, den, -1.0), 0.0)
    m_sub = best + np.clip(delta, -0.5, 0.5)
    cl = (c0 + half + np.arange(wv))[None, :].astype(np.float64)
    rows = (half + np.arange(hv))[:, None].astype(np.float64)
    xl = lx0 + (cl + 0.5) / sx_l - 0.5
    xr = rxa + (cl + smin + m_sub + 0.5) / sx_r - 0.5
    yl = ly0 + (rows + 0.5) / s - 0.5
    d_out = xl - xr
    if prior is not None:  # xr is a virtual right coordinate: the real one is xr - prior(xr, y)
        d_out = d_out + prior[0] * xr + prior[1] * yl + prior[2]
    return {"x": np.broadcast_to(xl, best.shape), "y": np.broadcast_to(yl, best.shape), "d": d_out,
            "peak": peak, "inner": inner, "texture": np.sqrt(varL / N), "s": s, "inside": inside,
            "support": N / float(win * win), "band": sel if (only is True and band > 0 and inside is not None)
            else None}


def _parabola_peak(z):
    """Per column of ``z`` (shifts along axis 0): the ZNCC peak, whether it is inside the search (not at either end)
    and its sub-pixel shift by the parabola through the peak and its two neighbours (clipped to +-0.5; none when
    the curve is not concave there)."""
    nk = z.shape[0]
    rest = z.shape[1:]
    z = z.reshape(nk, -1)
    bs = z.argmax(axis=0)
    # the peak and its two neighbours by flat indexing (the same values as np.take_along_axis, ~2x cheaper)
    cols = np.arange(z.shape[1])
    peak = z[bs, cols]
    zm = z[np.maximum(bs - 1, 0), cols]
    zp = z[np.minimum(bs + 1, nk - 1), cols]
    inner = (bs > 0) & (bs < nk - 1)
    if len(rest) != 1:
        bs, peak, zm, zp, inner = (a.reshape(rest) for a in (bs, peak, zm, zp, inner))
    den = zm - 2 * peak + zp
    ok = inner & (den < -1e-9)
    delta = np.where(ok, 0.5 * (zm - zp) / np.where(ok, den, -1.0), 0.0)
    return peak, inner, bs + np.clip(delta, -0.5, 0.5)


def _phase_averaged_sweep(rig, left_img, right_img, box, d_lo, d_hi, s, win, phases, **kw):
    """:func:`zncc_sweep` at ``phases`` phases of the right view's k x k block grid (its origin moved by
    round(i k / phases) full-res px, i = 0..phases-1), the sub-pixel disparities (and peaks) averaged per left
    window. The parabola through the ZNCC peak locks to the candidate disparities, k px apart: its error is
    periodic in the grid's phase against the true disparity, and the phase is set by where the search window
    starts (the right region's origin), i.e. by d0. Averaging phases half (a third) of a period apart cancels
    the error's first (first and second) harmonic(s). A window counts (``inner``) only when it is inner in every
    phase and the phases agree within k px."""
    k = max(1, int(round(1.0 / max(s, 1e-3))))
    offs = list(range(k)) if phases >= k else sorted({int(round(i * k / phases)) % k for i in range(phases)})
    gs = [zncc_sweep(rig, left_img, right_img, box, d_lo, d_hi, s, win, phase_px=o, **kw) for o in offs]
    g = gs[0]
    if g is None or len(gs) == 1:
        return g
    if any(h is None or h["d"].shape != g["d"].shape or not np.array_equal(h["x"], g["x"])
           or not np.array_equal(h["y"], g["y"]) for h in gs[1:]):
        return g  # (the phases' grids differ: clipped at the image border) the first phase alone
    ds = np.stack([h["d"] for h in gs])
    out = dict(g)
    out["d"] = ds.mean(axis=0)
    out["peak"] = np.mean([h["peak"] for h in gs], axis=0).astype(g["peak"].dtype)
    inner = g["inner"].copy()
    for h in gs[1:]:
        inner &= h["inner"]
    out["inner"] = inner & (ds.max(axis=0) - ds.min(axis=0) <= k)
    return out


def dense_palm_disparity(rig: StereoRig, left_img, right_img, center_rect, radius: float, d0: float,
                         settings: StereoSettings):
    """Dense disparity samples (k, 3) = (u, v, d) in full-res rectified left pixels over the palm disc, around the
    disparity ``d0``; the working scale puts ``dense_palm_px`` dense pixels across the palm radius."""
    r_use = settings.palm_sample_fraction * radius
    s = float(np.clip(settings.dense_palm_px / max(r_use, 1e-3), 0.1, 1.0))
    cx, cy = center_rect
    box = (int(math.floor(cx - r_use)), int(math.floor(cy - r_use)), int(math.ceil(cx + r_use)) + 1,
           int(math.ceil(cy + r_use)) + 1)
    g = zncc_sweep(rig, left_img, right_img, box, d0 - settings.dense_search_px, d0 + settings.dense_search_px,
                   s, settings.dense_window)
    if g is None:
        return np.zeros((0, 3))
    inside = (g["x"] - cx) ** 2 + (g["y"] - cy) ** 2 <= r_use ** 2
    good = inside & g["inner"] & (g["peak"] >= settings.dense_min_zncc) & (g["texture"] >= settings.dense_min_texture)
    return np.column_stack([g["x"][good], g["y"][good], g["d"][good]])


def dense_outline_disparity(rig: StereoRig, left_img, right_img, contour_rect, radius: float, d0: float,
                            settings: StereoSettings, center=None, direction=None, exclude=(), disc=None,
                            prior=None, box=None):
    """Dense disparity samples (k, 3) along the hand's outline (a band around the rectified left contour): the
    silhouette edge against the background is the strongest texture a bare hand has, and for a flat open hand
    the outline (palm sides and fingers) lies in one plane, the hand's mid-plane. With ``disc`` = (u, v, radius),
    returns (outline samples, samples inside that disc) from the same sweep."""
    cnt = np.asarray(contour_rect, np.float64).reshape(-1, 2)
    if len(cnt) < 8:
        return np.zeros((0, 3)) if disc is None else (np.zeros((0, 3)), np.zeros((0, 3)))
    s = float(np.clip(settings.dense_outline_px / max(radius, 1e-3), 0.05, 1.0))
    x0, y0 = np.floor(cnt.min(axis=0)).astype(int)
    x1, y1 = np.ceil(cnt.max(axis=0)).astype(int) + 1
    if box is not None:  # only part of the hand (e.g. around the fingertips)
        x0, y0, x1, y1 = max(x0, box[0]), max(y0, box[1]), min(x1, box[2]), min(y1, box[3])
        if x1 - x0 < 4 or y1 - y0 < 4:
            return np.zeros((0, 3)) if disc is None else (np.zeros((0, 3)), np.zeros((0, 3)))
    if prior is not None:
        lo, hi = -settings.dense_residual_px, settings.dense_residual_px
    else:
        lo, hi = d0 - settings.dense_search_px, d0 + settings.dense_search_px
    band = max(1, int(settings.outline_band))
    g = zncc_sweep(rig, left_img, right_img, (x0, y0, x1, y1), lo, hi, s, settings.dense_window, left_polygon=cnt,
                   erode_px=settings.outline_erode_px, prior=prior, only=True if disc is None else None,
                   band=band, compact=disc is None, phases=int(settings.dense_phases))
    if g is None:
        return np.zeros((0, 3)) if disc is None else (np.zeros((0, 3)), np.zeros((0, 3)))
    gx, gy = g["x"], g["y"]
    if g.get("compact"):  # the band's centres only (raster order: the same samples, in the same order)
        good = g["inner"] & (g["peak"] >= settings.dense_min_zncc) & \
            (g["texture"] >= settings.dense_min_texture) & (g["support"] >= 0.3)
    else:
        inside = g["inside"].astype(np.uint8)
        if g.get("band") is not None:  # the sweep's own outline band (the same erosion)
            ring = g["band"]
        else:
            k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * band + 1, 2 * band + 1))
            ring = inside & (1 - cv2.erode(inside, k, borderValue=0))
        good = (ring > 0) & g["inner"] & (g["peak"] >= settings.dense_min_zncc) & \
            (g["texture"] >= settings.dense_min_texture) & (g["support"] >= 0.3)
    if center is not None and settings.outline_max_r:
        good &= (gx - center[0]) ** 2 + (gy - center[1]) ** 2 <= (settings.outline_max_r * radius) ** 2
    if center is not None and direction is not None and settings.outline_min_along is not None:
        # only the fingers' part of the outline (beyond the knuckles along the wrist->fingers direction)
        along = (gx - center[0]) * direction[0] + (gy - center[1]) * direction[1]
        good &= along >= settings.outline_min_along * radius
    for (ex, ey, er) in exclude:  # e.g. the thumb: out of the palm plane
        good &= (gx - ex) ** 2 + (gy - ey) ** 2 > er ** 2
    out = np.column_stack([gx[good], gy[good], g["d"][good]])
    if disc is None:
        return out
    u, v, rd = disc
    ind = (inside > 0) & ((gx - u) ** 2 + (gy - v) ** 2 <= rd * rd) & g["inner"] & \
        (g["peak"] >= settings.dense_min_zncc) & (g["texture"] >= settings.dense_min_texture) & (g["support"] > 0.99)
    return out, np.column_stack([gx[ind], gy[ind], g["d"][ind]])


_TLS = threading.local()


def _rng():
    """A per-thread generator reset to seed 1's state (~10x cheaper than ``np.random.default_rng(1)``)."""
    g = getattr(_TLS, "rng", None)
    if g is None:
        g = _TLS.rng = np.random.default_rng(1)
        _TLS.state = g.bit_generator.state
    g.bit_generator.state = _TLS.state
    return g


try:  # numpy's own LAPACK gufuncs behind np.linalg.solve / det, called without their argument checks (float64
    # arrays only; the same routines, bit for bit; ~5-8 us less a call)
    from numpy.linalg import _umath_linalg as _ul
    from numpy.linalg.linalg import _raise_linalgerror_singular, get_linalg_error_extobj

    _LINALG_EXT = get_linalg_error_extobj(_raise_linalgerror_singular)

    def _solve(a, b):  # np.linalg.solve(a, b) for stacked (k, 3, 3) a and (k, 3, 1) b
        return _ul.solve(a, b, signature="dd->d", extobj=_LINALG_EXT)

    def _solve1(a, b):  # np.linalg.solve(a, b) for a (3, 3) a and a (3,) b
        return _ul.solve1(a, b, signature="dd->d", extobj=_LINALG_EXT)

    def _det(a):
        return _ul.det(a, signature="d->d")
except Exception:  # pragma: no cover - another numpy
    _solve = _solve1 = np.linalg.solve
    _det = np.linalg.det


def _lsq3(A, b, w=None):
    """(Weighted) least squares for 3 unknowns by the normal equations (A is centred: well conditioned); ~3x
    cheaper than np.linalg.lstsq on a few hundred rows."""
    Aw = A if w is None else A * w[:, None]
    M = Aw.T @ A
    try:
        return _solve1(M, Aw.T @ b)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(A if w is None else A * np.sqrt(w)[:, None],
                               b if w is None else b * np.sqrt(w), rcond=None)[0]


def fit_disparity_plane(samples, threshold_px: float, iterations: int = 64, rng=None, irls: float = 0.0):
    """RANSAC fit of d = a*u + b*v + c (a plane in space is exactly an affine disparity in a rectified pair).
    ``irls`` > 0: a final Tukey-weighted refinement over all samples with the scale ``irls * threshold_px``.
    Returns ((a, b, c), inlier mask) or None. (All hypotheses are solved and scored at once; residuals in place,
    counts as int32 sums: the same numbers as the plain version, see tests/test_tracking_speed_exact.py.)"""
    p = np.asarray(samples, np.float64).reshape(-1, 3)
    n = len(p)
    if n < 3:
        return None
    if rng is None:  # the same draws on every call (reproducible), without building a generator each time
        rng = _rng()
    u0, v0 = p[:, 0].mean(), p[:, 1].mean()  # centred for conditioning
    A = np.column_stack([p[:, 0] - u0, p[:, 1] - v0, np.ones(n)])
    z = p[:, 2]
    idx = np.argsort(rng.random((iterations, n)), axis=1)[:, :3] if n < 64 else rng.integers(0, n, (iterations, 3))
    M = A[idx]  # (it, 3, 3)
    ok = np.abs(_det(M)) > 1e-9
    if not ok.any():
        return None
    if ok.all():
        coefs = _solve(M, z[idx][..., None])[..., 0]  # (k, 3)
    else:
        coefs = _solve(M[ok], z[idx[ok]][..., None])[..., 0]
    if n <= 400:  # hypotheses scored on all samples, or on a subset of 400
        res = A @ coefs.T  # (m, k)
        res -= z[:, None]
    else:
        score = rng.choice(n, 400, replace=False)
        res = A[score] @ coefs.T
        res -= z[score, None]
    counts = np.add.reduce((np.abs(res, out=res) < threshold_px).view(np.uint8), axis=0, dtype=np.int32)
    r = A @ coefs[int(counts.argmax())]
    r -= z
    inl = np.abs(r, out=r) < threshold_px
    if np.count_nonzero(inl) < 3:
        return None
    for _ in range(2):
        coef = _lsq3(A[inl], z[inl])
        r = A @ coef
        r -= z
        new = np.abs(r, out=r) < threshold_px
        if np.count_nonzero(new) < 3:
            break
        inl = new
    if irls > 0:
        # smooth (Tukey biweight) refinement over all samples: the consensus set of a hand that is not quite flat
        # flips between near-equal alternatives from one frame to the next (pose jitter); weights that fall off
        # smoothly with the residual make the plane a continuous function of the samples
        coef, inl = _tukey(A, z, coef, inl, irls * threshold_px, threshold_px)
    a, b, c = coef
    return np.array([a, b, c - a * u0 - b * v0]), inl


def _tukey(A, z, coef, inl, cw: float, threshold_px: float, rounds: int = 3):
    """Tukey-biweight refinement (scale ``cw``) of the plane ``coef`` over all rows of ``A`` (centred u, v, 1) and
    ``z`` (disparities), and the inliers within ``threshold_px`` of the result (``inl`` when fewer than 3)."""
    for _ in range(rounds):
        r = np.abs(A @ coef - z) / cw
        w = np.where(r < 1.0, (1.0 - r * r) ** 2, 0.0)
        if np.count_nonzero(w) < 3:
            break
        coef = _lsq3(A, z, w)
    r = A @ coef
    r -= z
    new = np.abs(r, out=r) < threshold_px
    if np.count_nonzero(new) >= 3:
        inl = new
    return coef, inl


def outline_normals(contour_rect, pts, scale: float = 0.5, blur_px: float = 2.0) -> np.ndarray:
    """Outward unit normals (k, 2) of a closed outline at points ``pts`` (k, 2) on or near it (rectified left
    pixels): minus the gradient of the filled outline, drawn at ``scale`` and blurred, read at the points (zero where
    the outline is too far away to have one)."""
    import cv2

    cnt = np.asarray(contour_rect, np.float64).reshape(-1, 2)
    pts = np.asarray(pts, np.float64).reshape(-1, 2)
    out = np.zeros((len(pts), 2))
    if len(cnt) < 3 or not len(pts):
        return out
    pad = int(math.ceil(3 * blur_px)) + 2
    x0, y0 = np.floor(np.minimum(cnt.min(axis=0), pts.min(axis=0)) * scale).astype(int) - pad
    x1, y1 = np.ceil(np.maximum(cnt.max(axis=0), pts.max(axis=0)) * scale).astype(int) + pad + 1
    fill = np.zeros((y1 - y0, x1 - x0), np.float32)
    poly = np.round((cnt * scale - (x0, y0)) * 4).astype(np.int32).reshape(-1, 1, 2)  # (2 bits of sub-pixel)
    cv2.fillPoly(fill, [poly], 1.0, cv2.LINE_AA, shift=2)
    fill = cv2.GaussianBlur(fill, (0, 0), blur_px)
    gx = cv2.Sobel(fill, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(fill, cv2.CV_32F, 0, 1, ksize=3)
    q = (pts * scale - (x0, y0)).astype(np.float32).reshape(-1, 1, 2)
    g = np.column_stack([cv2.remap(gx, q[..., 0], q[..., 1], cv2.INTER_LINEAR).ravel(),
                         cv2.remap(gy, q[..., 0], q[..., 1], cv2.INTER_LINEAR).ravel()]).astype(np.float64)
    n = np.hypot(g[:, 0], g[:, 1])
    ok = n > 1e-4
    out[ok] = -g[ok] / n[ok, None]
    return out


def rim_corrected(rig: StereoRig, samples, normals_2d, plane, radius_m: float) -> np.ndarray:
    """Outline samples (k, 3: u, v, d) moved from the hand's occluding contour onto its mid-plane.

    The edge of a palm or finger is rounded, radius ``radius_m`` about an edge line in the mid-plane; its outline
    in a view is where the view ray w grazes that rounding, at e + rho (cos phi m + sin phi n) with m the outward
    in-plane direction across the edge (``normals_2d`` lifted onto ``plane``), n the plane normal and (cos phi,
    sin phi) ~ (n.w, -m.w), cos phi >= 0. A hand facing the camera has n.w ~ +-1 and no offset; tilted, one side's
    outline lies in front of the mid-plane and the other's behind it, and a plane through the outline turns towards
    the camera by up to ~atan(2 rho sin(tilt) / palm width) (7 deg for a palm tilted 27 deg). Returns the samples
    of e (the same order), for fitting the plane again."""
    S = np.asarray(samples, np.float64).reshape(-1, 3)
    point, nrm = plane
    k = float(nrm @ point)
    uv = S[:, :2]

    def lift(q):  # rectified left pixels -> points on the plane
        ray = np.column_stack([(q[:, 0] - rig.cx) / rig.f, (q[:, 1] - rig.cy) / rig.fy, np.ones(len(q))])
        den = ray @ nrm
        den = np.where(np.abs(den) < 1e-9, 1e-9, den)
        return ray * (k / den)[:, None]

    X0 = lift(uv)
    m = lift(uv + normals_2d) - X0
    m /= np.maximum(np.linalg.norm(m, axis=1), 1e-12)[:, None]
    w = X0 / np.maximum(np.linalg.norm(X0, axis=1), 1e-12)[:, None]
    c, s = w @ nrm, -np.einsum("ij,ij->i", m, w)
    sg = np.where(c < 0, -1.0, 1.0)
    h = np.maximum(np.hypot(c, s), 1e-12)
    c, s = c * sg / h, s * sg / h
    has = np.abs(normals_2d).sum(axis=1) > 0
    E = rig.triangulate(uv, S[:, 2]) - radius_m * (c[:, None] * m + s[:, None] * nrm[None, :]) * has[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.column_stack([rig.project(E), rig.f * rig.B / E[:, 2] + rig.disparity_offset()])
    bad = ~np.isfinite(out).all(axis=1) | ~has
    out[bad] = S[bad]
    return out


def rim_refit(rig: StereoRig, samples, n_outline: int, cnt, fit, settings: StereoSettings, irls: float = 0.0,
              rounds: int = 2):
    """The plane ``fit`` (coefficients, inlier mask) of ``samples`` refined with the first ``n_outline`` (the
    outline's) moved onto the hand's mid-plane by :func:`rim_corrected` (which needs the plane's tilt: the last
    estimate's, ``rounds`` times). The refinement starts from ``fit`` and is a Tukey-weighted least squares over all
    samples (scale ``irls`` x the RANSAC threshold, or 5 x), not a new RANSAC: a continuous function of the samples,
    which keeps the same consensus (a fresh draw picked other ones on sparse outlines, and flickered between frames).
    Returns ``fit`` itself when the correction is off or fails, or turns the plane more than
    ``rim_max_turn_deg``."""
    rho = float(settings.rim_radius_m)
    if fit is None or rho <= 0 or n_outline < settings.min_plane_points or cnt is None or len(cnt) < 8:
        return fit
    first = plane_from_disparity(rig, fit[0])
    if first is None:
        return fit
    S0 = np.asarray(samples, np.float64).reshape(-1, 3)
    normals = outline_normals(cnt, S0[:n_outline, :2])
    u0, v0 = S0[:, 0].mean(), S0[:, 1].mean()
    A = np.column_stack([S0[:, 0] - u0, S0[:, 1] - v0, np.ones(len(S0))])
    th = settings.plane_ransac_px
    a, b, c = fit[0]
    coef, inl, plane = np.array([a, b, c + a * u0 + b * v0]), fit[1], first
    for _ in range(rounds):
        S = S0.copy()
        S[:n_outline] = rim_corrected(rig, S0[:n_outline], normals, plane, rho)
        A[:, 0], A[:, 1] = S[:, 0] - u0, S[:, 1] - v0
        coef, inl = _tukey(A, S[:, 2], coef, inl, (irls or 5.0) * th, th)
        a, b, c = coef
        plane = plane_from_disparity(rig, (a, b, c - a * u0 - b * v0))
        if plane is None:
            return fit
    if math.degrees(math.acos(min(1.0, abs(float(plane[1] @ first[1]))))) > settings.rim_max_turn_deg \
            or np.count_nonzero(inl) < settings.min_plane_points:
        return fit
    a, b, c = coef
    return np.array([a, b, c - a * u0 - b * v0]), inl


def plane_from_disparity(rig: StereoRig, coef):
    """(point, unit normal) in the rectified left frame of the plane whose disparity is d = a u + b v + c."""
    a, b, c = coef
    # d - off = fB/Z * (n.ray)/(n.ray)...: 1/Z = (d - off)/(fB) = (A (u-cx) + B' (v-cy) + C) / (fB)
    off = rig.disparity_offset()
    A, Bv = a, b
    C = a * rig.cx + b * rig.cy + c - off
    # plane n.X = k with X = Z ((u-cx)/f, (v-cy)/fy, 1): 1/Z = (n_x (u-cx)/f + n_y (v-cy)/fy + n_z) / k
    # => (A, B', C) = fB/k (n_x/f, n_y/fy, n_z)
    n = np.array([A * rig.f, Bv * rig.fy, C], np.float64)
    norm = vnorm(n)
    if norm < 1e-12 or C <= 0:
        return None
    n /= norm
    k = rig.f * rig.B * n[2] / C
    return n * k, n  # the point n*k lies on the plane (n.X = k)


def _hand_axis(rig: StereoRig, hand, pl, radius, settings=None):
    """(unit wrist->fingers direction in the rectified left image, discs to leave out: the thumb)."""
    d = np.asarray(getattr(hand, "direction", (0.0, -1.0)), np.float64).reshape(2)
    tip = np.asarray(hand.palm_center, np.float64) + 10.0 * d
    pts = rig.rectify_points("left", np.array([hand.palm_center, tip]))
    v = pts[1] - pts[0]
    n = vnorm(v)
    direction = v / n if n > 1e-9 else np.array([0.0, -1.0])
    exclude = []
    ti = getattr(hand, "thumb_index", None)
    tips = _pts(hand, "fingertips")
    if ti is not None and 0 <= ti < len(tips):
        t = rig.rectify_points("left", tips[ti:ti + 1])[0]
        pc = np.asarray(pl, np.float64)
        lat = abs(float((t - pc) @ np.array([-direction[1], direction[0]])))
        alg = float((t - pc) @ direction)
        st = settings if settings is not None else StereoSettings()
        L = float(vnorm(t - pc))
        if st.thumb_to_r and lat >= st.thumb_min_lateral_r * radius and alg < st.thumb_max_along_r * radius \
                and L > st.thumb_to_r * radius:
            # a thumb sticking out sideways near the palm (a full thumb, e.g. with the depth band on the left of
            # the view): out of the palm plane from its tip to ``thumb_to_r`` radii from the palm centre
            rr = st.thumb_exclude_r * radius
            n_d = max(2, int(np.ceil((L - st.thumb_to_r * radius) / (0.5 * rr))) + 1)
            for f in np.linspace(0.0, 1.0 - st.thumb_to_r * radius / L, n_d):
                c = t + f * (pc - t)
                exclude.append((c[0], c[1], rr))
        else:
            # the thumb from its tip half way to the palm centre
            for f in (0.0, 0.25, 0.5):
                c = t + f * (pc - t)
                exclude.append((c[0], c[1], 0.6 * radius))
    return direction, exclude


CENTER_ACROSS_MAX_W = 2.4  # a slice across the palm wider than this many palm radii is not the palm (_center_across)


def _on_plane(rig: StereoRig, uv, point, normal):
    """Rectified left pixels (n, 2) -> their rays' points (n, 3) on the plane through ``point`` with ``normal``,
    or None when a ray runs (nearly) parallel to it."""
    rays = np.column_stack([(uv[:, 0] - rig.cx) / rig.f, (uv[:, 1] - rig.cy) / rig.fy, np.ones(len(uv))])
    den = rays @ normal
    if np.any(np.abs(den) < 1e-9):
        return None
    return rays * (float(normal @ point) / den)[:, None]


def _across(axis, normal) -> np.ndarray:
    """The unit direction across the hand on the palm plane: +Y (``axis``) x the plane's ``normal``."""
    a = cross3(axis, normal)
    return a / max(vnorm(a), 1e-12)


def _slice_sides(s, t, lines, t0: float = 0.0):
    """For each line s = ``lines[i]`` across the closed outline (s, t) (coordinates along and across the hand): the
    nearest crossing above ``t0`` and the nearest below it (inf / -inf where there is none)."""
    s2, t2 = np.concatenate([s[1:], s[:1]]), np.concatenate([t[1:], t[:1]])  # np.roll(-1)
    sc = np.asarray(lines, np.float64)[:, None]                      # (k, 1) lines
    cross = (s - sc) * (s2 - sc) < 0                                 # (k, n) outline edges crossing them
    ds = np.where(cross, s2 - s, 1.0)
    tc = np.where(cross, t + (sc - s) / ds * (t2 - t), np.nan)
    a = np.where(tc > t0, tc, np.inf).min(axis=1)                   # the nearest crossing on either side
    b = np.where(tc < t0, tc, -np.inf).max(axis=1)                  # (no NaN left: min/max = nanmin/nanmax)
    return a, b


def _center_across(rig: StereoRig, cnt, center, normal, axis, r3, max_width: float = CENTER_ACROSS_MAX_W):
    """The palm centre moved across the hand (on the plane, perpendicular to +Y) to the middle of the palm's width:
    the midpoint between the nearest outline crossings on either side, on a few lines across the palm around the
    centre (median). The detector's 2D centre (a distance-transform maximum) jumps between near-equal maxima
    across the palm as the silhouette changes by a few pixels; the palm's sides do not. A slice counts only when
    its width is 1.6-2.4 palm radii (the synthetic hands' palms: 1.83-1.96 r; wider = the thumb or a background
    leak merged into it); unchanged when fewer than 3 of the 5 slices count."""
    P = _on_plane(rig, cnt, center, normal)  # the outline on the palm plane
    if P is None:
        return center
    across = _across(axis, normal)
    s = (P - center) @ axis
    t = (P - center) @ across
    a, b = _slice_sides(s, t, np.array([-0.4, -0.2, 0.0, 0.2, 0.4]) * r3)   # 5 lines across the palm
    width = a - b
    ok = np.isfinite(width) & (width >= 1.6 * r3) & (width <= max_width * r3)
    mids = 0.5 * (a[ok] + b[ok])
    if len(mids) < 3:
        return center
    m = median(mids)
    if abs(m) > 0.6 * r3:
        return center
    return center + m * across


WEB_MIN_FINGER_W = 0.8  # the far end (middle fingertip) at least this many palm widths beyond the deepest web
#                         (an adult's middle finger, web to tip, is ~0.85-1.05 palm widths; the synthetic hands'
#                         1.0-1.35): a shorter 'finger' is a web filled in by a skin-coloured background (static53:
#                         0.65-0.74) or a curled finger (whose far end says nothing of the centre)
WEB_MIN_NEIGHBOUR_R = 0.6  # a web's two neighbouring fingertips lie at least this many palm radii beyond it along
#                            +Y (an adult's little finger ~1.4 radii, less when flexed or foreshortened; 'webs'
#                            between a fingertip and a background leak next to it are not: on the fresh synthetic
#                            static seed 71 their margins are -0.6..0.5 radii, on demo seed 76 the true webs'
#                            0.74-3.5; 1.0 gives the same 19-session tables)
WEB_MIN_FRAMES = 3  # a track's far end -> centre distance from its webs counts once measured in this many frames
#                     (stereo_hand's far_webs; one odd frame - two hands merged, a finger taken for the far end -
#                     would otherwise set it for every frame after)
WEB_SLICES = (0.2, 0.4, 0.6, 0.8)  # palm-width slices this many palm radii below the deepest finger web


def _front_from_mid(point, normal, front_shift) -> np.ndarray:
    """``point`` on the palm's front plane (normal ``normal``), which lies ``front_shift`` (3,) from the mid-plane:
    the mid-plane point on the same view ray (from the camera at the origin), moved by ``front_shift``. Unchanged
    when the ray runs along the plane."""
    point = np.asarray(point, np.float64)
    den = float(normal @ point)
    if abs(den) < 1e-9:
        return point
    return point * (1.0 - float(normal @ front_shift) / den) + front_shift


def _mid_mean(values) -> float:
    """The mean of the middle half of ``values`` (an interquartile mean): robust like a median, but it moves by
    small steps as values come and go (a median of values from two states jumps between them)."""
    v = np.sort(np.asarray(values, np.float64))
    q = len(v) // 4
    return float(v[q:len(v) - q].mean())


def _center_from_webs(rig: StereoRig, cnt, valleys, tips, thumb, center, normal, axis, r3, k: float, far=None):
    """The palm centre ``k`` palm widths below the deepest finger web along +Y (on the plane), or None.

    Finger webs: the valleys lying (across the hand) between two neighbouring fingertips other than the thumb's,
    both at least WEB_MIN_NEIGHBOUR_R radii beyond the valley along +Y, within 0.5 palm radii (along +Y) of the highest one (the thumb-index valley lies about a radius lower); at
    least two are needed. The palm's width: the median over slices 0.2-0.8 radii below the deepest web (the
    nearest outline crossings on either side of the webs' mean across-position; a slice counts at 1.5-2.4 radii,
    at least two must). ``far``: the far end (3D, on the plane): None unless it lies WEB_MIN_FINGER_W palm widths
    or more beyond the deepest web. Lengths are metric on the palm plane, so a tilted hand gives the same answer."""
    tips = np.asarray(tips, np.float64).reshape(-1, 2)
    valleys = np.asarray(valleys, np.float64).reshape(-1, 2)
    keep = [i for i in range(len(tips)) if i != thumb]
    if len(keep) < 3 or len(valleys) < 2 or len(cnt) < 8:
        return None
    across = _across(axis, normal)
    P = _on_plane(rig, np.vstack([cnt, valleys, tips[keep]]), center, normal)
    if P is None:
        return None
    s, t = (P - center) @ axis, (P - center) @ across
    n, m = len(cnt), len(valleys)
    o = np.argsort(t[n + m:])
    tt, st = t[n + m:][o], s[n + m:][o]          # the fingertips in order across the hand
    sv, tv = s[n:n + m], t[n:n + m]
    k_ = np.searchsorted(tt, tv)
    web = (k_ > 0) & (k_ < len(tt))              # between two neighbouring fingertips (across the hand) ...
    k1 = np.clip(k_, 1, len(tt) - 1)
    web &= np.minimum(st[k1 - 1], st[k1]) - sv >= WEB_MIN_NEIGHBOUR_R * r3  # ... which both lie beyond it
    if web.sum() < 2:
        return None
    sv, tv = sv[web], tv[web]
    near = sv >= sv.max() - 0.5 * r3
    if near.sum() < 2:
        return None
    deepest = float(sv[near].min())
    t0 = float(tv[near].mean())
    a, b = _slice_sides(s[:n], t[:n], deepest - np.array(WEB_SLICES) * r3, t0)
    w = a - b
    widths = [float(v) for v in w[np.isfinite(w) & (w >= 1.5 * r3) & (w <= 2.4 * r3)]]
    if len(widths) < 2:
        return None
    width = median(widths)
    if far is not None and float((np.asarray(far, np.float64) - center) @ axis) - deepest < WEB_MIN_FINGER_W * width:
        return None
    return center + (deepest - k * width) * axis


def _border_exit(p, d, size):
    """Where the ray from ``p`` along ``d`` (image pixels) leaves the image of ``size`` (w, h); None if it never does."""
    ts = [(lim - p[k]) / d[k] for k, lim in ((0, 0.0), (0, size[0] - 1.0), (1, 0.0), (1, size[1] - 1.0))
          if abs(d[k]) > 1e-9 and (lim - p[k]) / d[k] > 0]
    return p + min(ts) * d if ts else None


def _axis_through_middle(rig: StereoRig, hand, center, normal, axis, r3, max_deg: float):
    """(+Y, the new direction or None, the middle finger's base or None): the detector's wrist->fingers line moved to run through the middle finger's
    base. The detector's direction runs from its palm centre (a distance-transform maximum: pulled across the hand
    towards the thumb and the wrist) away from where the arm enters the picture; the palm's +Y runs from the palm
    centre to the middle finger's base. On the plane: from the arm's end of the detector's line (where it leaves the
    left image: the arm's entry when the arm enters through a border) to the middle finger's base between its webs
    (_middle_base): a long baseline, so an error of the centre across the hand barely turns it. Kept only when
    within ``max_deg`` of the detector's direction; else (or no webs) the detector's direction."""
    from .pose import ray_plane

    if getattr(hand, "thumb_index", None) is None or len(getattr(hand, "fingertips", ())) != 5:
        return axis, None, None                       # (_middle_base's first test, before any rectification)
    base = _middle_base(rig, rig.rectify_points("left", _pts(hand, "valleys")),
                        rig.rectify_points("left", _pts(hand, "fingertips")), getattr(hand, "thumb_index", None),
                        center, normal, axis, r3)
    if base is None:
        return axis, None, None
    c2 = np.asarray(hand.palm_center, np.float64).reshape(2)
    d2 = -np.asarray(getattr(hand, "direction", (0.0, -1.0)), np.float64).reshape(2)
    end = _border_exit(c2, d2, rig.image_size)
    if end is None:
        return axis, None, None
    E = ray_plane(rig.ray(rig.rectify_points("left", end[None])[0]), center, normal)
    if E is None:
        return axis, None, None
    v = base - E
    v = v - float(v @ normal) * normal
    if vnorm(v) < 1.5 * r3:
        return axis, None, None
    u = v / vnorm(v)
    if float(u @ axis) < math.cos(math.radians(max_deg)):
        return axis, None, None
    return u, u, base


def _middle_base(rig: StereoRig, valleys, tips, thumb, center, normal, axis, r3):
    """The middle finger's base (3D, on the plane through ``center`` with ``normal``): the midpoint of its two webs,
    or None. Needs the thumb and four other fingertips, none within 0.35 palm radii of another. The fingers radiate
    from the palm: ordered by their angle about the palm centre (on the plane) from the thumb's side they are index,
    middle, ring, little; the middle finger's webs are the valleys at an angle between it and each neighbour, both
    neighbours at least WEB_MIN_NEIGHBOUR_R radii farther out than the valley (the one nearest the bisector of the
    two fingertips' angles when several are). Left or right hand, palm or back towards the camera alike: only the
    side of the thumb is used."""
    tips = np.asarray(tips, np.float64).reshape(-1, 2)
    valleys = np.asarray(valleys, np.float64).reshape(-1, 2)
    if thumb is None or not 0 <= thumb < len(tips) or len(tips) != 5 or len(valleys) < 2:
        return None
    keep = [k for k in range(5) if k != thumb]
    across = _across(axis, normal)
    P = _on_plane(rig, np.vstack([tips[keep], tips[thumb:thumb + 1], valleys]), center, normal)
    if P is None:
        return None
    s, t = (P - center) @ axis, (P - center) @ across
    ang, rad = np.arctan2(t, s), np.hypot(s, t)
    o = np.argsort(ang[:4])
    if abs(ang[4] - ang[o[0]]) > abs(ang[4] - ang[o[-1]]):
        o = o[::-1]                                   # index, middle, ring, little
    if min(float(vnorm(P[a] - P[b])) for a, b in zip(o[:-1], o[1:])) < 0.35 * r3:
        return None
    av, rv = ang[5:], rad[5:]
    webs = []
    for a, b in ((o[0], o[1]), (o[1], o[2])):
        lo, hi = sorted((ang[a], ang[b]))
        sel = (av > lo) & (av < hi) & (min(rad[a], rad[b]) - rv >= WEB_MIN_NEIGHBOUR_R * r3)
        if not sel.any():
            return None
        k = np.flatnonzero(sel)[int(np.argmin(np.abs(av[sel] - 0.5 * (lo + hi))))]
        webs.append(P[5 + k])
    return 0.5 * (webs[0] + webs[1])


def _span(rig, samples, cnt, direction, plane):
    """(far end -> wrist-most outline point, metres along the hand on ``plane``; per sample: its distance from
    the far end likewise), or (None, None)."""
    from .pose import ray_plane

    if plane is None:  # (a degenerate disparity plane: plane_from_disparity gave none)
        return None, None
    point, normal = plane
    top2 = cnt[int(np.argmax(cnt @ direction))]
    T = ray_plane(rig.ray(top2), point, normal)
    T2 = ray_plane(rig.ray(top2 - 10.0 * direction), point, normal)
    B = ray_plane(rig.ray(cnt[int(np.argmin(cnt @ direction))]), point, normal)
    if T is None or T2 is None or B is None or vnorm(T - T2) < 1e-9:
        return None, None
    axis = (T - T2) / vnorm(T - T2)
    P = _on_plane(rig, samples, point, normal)
    if P is None:
        return None, None
    return float((T - B) @ axis), (T - P) @ axis


def _tip_depths(samples, tips, radius: float, out) -> None:
    """``out[k]`` = the median disparity of the dense samples (k, 3) within ``radius`` of fingertip ``tips[k]``, for
    the fingertips with at least 3 such samples (the others left as they are). All at once: each fingertip's samples
    sorted (the others +inf, after them), the middle one or the mean of the middle two - :func:`median`'s
    arithmetic, the same numbers as one median per fingertip (which a NaN sample falls back to)."""
    sel = np.hypot(samples[None, :, 0] - tips[:, 0:1], samples[None, :, 1] - tips[:, 1:2]) <= radius
    n_sel = np.count_nonzero(sel, axis=1)
    rows = np.flatnonzero(n_sel >= 3)
    ds = samples[:, 2]
    if not len(rows):
        return
    if np.isnan(ds).any():
        for k in rows:
            out[k] = median(ds[sel[k]])
        return
    V = np.where(sel[rows], ds[None, :], np.inf)
    V.sort(axis=1)
    c = n_sel[rows]
    h, r_ = c // 2, np.arange(len(rows))
    out[rows] = np.where(c % 2 == 1, V[r_, h], (V[r_, h - 1] + V[r_, h]) / 2.0)


# --- the whole per-hand step ---------------------------------------------------------------------------------

def stereo_hand(rig: StereoRig, hl, hr, pl, pr, left_img, right_img, settings: StereoSettings,
                dense: bool = True, d0: float | None = None, radius_m: float | None = None,
                prior_center=None, anchor: bool = False, span_limit_m: float | None = None,
                far_webs=None) -> StereoHand | None:
    """Triangulate one associated hand (``d0``: its disparity from :func:`associate`, else the palm centres').
    ``radius_m``: the hand's metric palm radius known from earlier frames (a tracked hand's size does not change;
    this frame's distance-transform radius shrinks when the other hand covers part of the palm): it then scales
    the open hand's centre rule instead of this frame's radius. ``prior_center``: the hand's palm centre in the
    previous frame (rectified left frame): the far end of the silhouette counts as the middle fingertip also when
    it lies where that centre predicts (the distance-transform centre jumps when the other hand cuts the palm).
    ``span_limit_m``: the shortest far end -> wrist-most outline span of this (still) hand in recent frames: the
    open hand's outline samples further than that from the far end are left out of the plane (the features' forearm
    cut moves with the distance-transform centre on a still hand; the wrist outline it uncovers tilts the plane).
    ``anchor``: the hand carries content: its palm plane and centre rule are wanted even when its posture reads
    other than open in this frame (fingers hidden behind the other hand). ``far_webs``: the track's recent
    far end -> palm centre distances measured from the finger webs (StereoHand.web_far_m; a list, maybe empty):
    the open hand's centre is then put the middle-half mean (_mid_mean) of those and this frame's distance from
    the far end, once there are WEB_MIN_FRAMES of them (else this frame's own) (a hand's
    anatomy does not change; one frame's webs flicker with the silhouette). Returns None when it fails the depth
    gate."""
    from .pose import ray_plane

    if d0 is None or not np.isfinite(d0):
        d0 = float(pl[0] - pr[0])
    z0 = rig.f * rig.B / max(d0 - rig.disparity_offset(), 1e-6)
    if not settings.z_min_m <= z0 <= settings.z_max_m:
        return None
    radius = float(hl.palm_radius)
    scale_r = radius
    if not rig.rectified_input:  # the palm radius in rectified pixels ~ raw (rectification barely scales)
        scale_r = radius * rig.f / float(rig.calib.K1[0, 0])
    samples = np.zeros((0, 3))
    span_m = None
    front_shift = None  # the plane's move from the outline's mid-plane to the palm's front (3,), when made
    plane = None
    inliers = 0
    cnt = None  # the rectified left contour, once
    axis_2d = None  # the detector's wrist->fingers direction, rectified (_hand_axis), once
    if dense and left_img is not None and right_img is not None:
        n_outline = 0
        cnt = rig.rectify_points("left", _pts(hl, "contour"))
        open_hand = (anchor or getattr(hl, "posture", "open") == "open" or int(getattr(hl, "extended_fingers", 5)) >= 3
                     or not settings.plane_for_open_only)
        tips_rect = rig.rectify_points("left", _pts(hl, "fingertips"))
        if not open_hand and len(cnt) >= 8 and len(tips_rect):
            # not the anchor: no palm pose needed; dense outline only around the fingertips (their depth)
            m = settings.tip_dense_radius * scale_r + 4
            box = (int(tips_rect[:, 0].min() - m), int(tips_rect[:, 1].min() - m),
                   int(tips_rect[:, 0].max() + m) + 1, int(tips_rect[:, 1].max() + m) + 1)
            samples = dense_outline_disparity(rig, left_img, right_img, cnt, scale_r, d0, settings, box=box)
        elif settings.plane_source in ("outline", "both") and len(cnt) >= 8:
            direction, exclude = _hand_axis(rig, hl, pl, scale_r, settings)
            axis_2d = direction
            disc = (pl[0], pl[1], settings.palm_sample_fraction * scale_r) if settings.plane_source == "both" \
                else None
            prior = None
            if settings.dense_residual_px:
                prior = outline_prior_plane(cnt, rig.rectify_points("right", _pts(hr, "contour")))
                if prior is not None:  # sanity: the prior must agree with the hand's disparity at the palm
                    if abs(prior[0] * pl[0] + prior[1] * pl[1] + prior[2] - d0) > settings.dense_search_px:
                        prior = None
            out = dense_outline_disparity(rig, left_img, right_img, cnt, scale_r, d0, settings, center=pl,
                                          direction=direction, exclude=exclude, disc=disc, prior=prior)
            samples, palm = out if disc is not None else (out, np.zeros((0, 3)))
            n_outline = len(samples)
            samples = np.vstack([samples, palm])
        elif settings.plane_source in ("palm", "both"):
            samples = dense_palm_disparity(rig, left_img, right_img, pl, scale_r, d0, settings)
        outline_share = 0.0
        if len(samples) >= settings.min_plane_points and open_hand:
            irls = settings.plane_irls if n_outline else 0.0
            all_samples = samples
            fit = fit_disparity_plane(samples, settings.plane_ransac_px, irls=irls)
            if fit is not None and fit[1].sum() >= settings.min_plane_points:
                fit = rim_refit(rig, samples, n_outline, cnt, fit, settings, irls)
                plane = plane_from_disparity(rig, fit[0])
                inliers = int(fit[1].sum())
                outline_share = float(fit[1][:n_outline].sum()) / max(inliers, 1)
                samples = samples[fit[1]]
                if n_outline and getattr(hl, "posture", None) == "open" and int(getattr(hl, "extended_fingers", 0)) >= 5:
                    # n_outline > 0: the outline branch ran and set ``direction``
                    span, keep = _span(rig, all_samples, cnt, direction, plane_from_disparity(rig, fit[0]))
                    span_m = span
                    r3 = float(radius_m) if radius_m else scale_r * z0 / rig.f
                    if span_limit_m is not None and keep is not None:
                        sel = keep <= min(span, span_limit_m) - settings.span_margin_r * r3
                        if not sel.all() and sel.sum() >= settings.min_plane_points:
                            fit2 = fit_disparity_plane(all_samples[sel], settings.plane_ransac_px, irls=irls)
                            if fit2 is not None and fit2[1].sum() >= settings.min_plane_points:
                                fit2 = rim_refit(rig, all_samples[sel], int(sel[:n_outline].sum()), cnt, fit2,
                                                 settings, irls)
                                plane = plane_from_disparity(rig, fit2[0])
                                inliers = int(fit2[1].sum())
                                samples = all_samples[sel][fit2[1]]
                                outline_share = float(fit2[1][:int(sel[:n_outline].sum())].sum()) / max(inliers, 1)
        if plane is not None and settings.outline_depth_m and outline_share > 0:
            # the outline runs along the hand's mid-plane; the palm centre lies on its front surface, nearer
            # the camera by about half the hand's thickness (when the palm faces the camera); palm-disc samples
            # are on the front already: move by the outline's share of the inliers
            point, nrm = plane
            towards = nrm if np.dot(nrm, point) < 0 else -nrm
            sign = 1.0 if settings.palm_faces_camera else -1.0
            front_shift = sign * outline_share * settings.outline_depth_m * towards
            plane = (point + front_shift, nrm)
    ray = rig.ray(pl)
    center = None
    normal = None
    if plane is not None:
        point, normal = plane
        center = ray_plane(ray, point, normal)
        if center is not None and not settings.z_min_m <= center[2] <= settings.z_max_m:
            center, normal = None, None
    axis = None
    center_dt = center
    r_meas = far_along = web_far = axis_webs = None
    if center is not None:
        r_meas = scale_r * center[2] / rig.f
        # +Y on the plane: the detector's wrist->fingers direction lifted onto the palm plane
        direction = axis_2d if axis_2d is not None else _hand_axis(rig, hl, pl, scale_r)[0]  # (settings: exclude only)
        far = ray_plane(rig.ray(np.asarray(pl) + direction * scale_r), center, normal)
        if far is not None and vnorm(far - center) > 1e-6:
            axis = (far - center) / vnorm(far - center)
        is_open = getattr(hl, "posture", None) == "open"
        if axis is not None and settings.center_from_tip_r and (is_open or (anchor and prior_center is not None)):
            # the distance-transform centre of a silhouette slides along the hand with the wrist and the finger
            # webs; an open hand's far end (the middle fingertip) is a fixed anatomical distance from the palm
            # centre, in palm radii: put the centre there along the axis (metric, on the plane), keep it across
            if cnt is None:
                cnt = rig.rectify_points("left", _pts(hl, "contour"))
            if len(cnt) >= 8:
                top2 = cnt[int(np.argmax((cnt - np.asarray(pl)) @ direction))]
                top = ray_plane(rig.ray(top2), center, normal)
                r3 = float(radius_m) if radius_m else r_meas
                webbed = None
                if settings.center_from_webs and is_open:
                    # the finger webs and the palm's width, where the hand shows them (fingers apart)
                    webbed = _center_from_webs(rig, cnt, rig.rectify_points("left", _pts(hl, "valleys")),
                                               rig.rectify_points("left", _pts(hl, "fingertips")),
                                               getattr(hl, "thumb_index", None), center, normal, axis, r3,
                                               settings.center_from_webs, far=top)
                    if webbed is not None and top is not None:
                        web_far = float((top - webbed) @ axis)
                k_r = settings.center_from_tip_r * r3
                seen = list(far_webs or []) + ([web_far] if web_far is not None else [])
                if len(seen) >= WEB_MIN_FRAMES:
                    k_r = _mid_mean(seen)
                elif web_far is not None:
                    k_r = web_far
                ok = False
                if top is not None:
                    along = float((top - center) @ axis)
                    ok = is_open and 2.5 * r3 < along < k_r + r3  # a plausible far end only
                    if not ok and prior_center is not None:  # ... or where the last centre puts the fingertip
                        ok = abs(float((top - np.asarray(prior_center, np.float64)) @ axis) - k_r) < 0.75 * r3
                    if ok:
                        center = center + (along - k_r) * axis
                        far_along = k_r
                if not ok and webbed is not None:  # no far end to go by: the webs alone
                    center = webbed
                if settings.center_across:
                    wmax = settings.center_across_still_width if span_limit_m is not None else CENTER_ACROSS_MAX_W
                    center = _center_across(rig, cnt, center, normal, axis, r3, wmax)
                if settings.axis_from_webs and is_open:
                    axis, axis_webs, base = _axis_through_middle(rig, hl, center, normal, axis, r3,
                                                                 settings.axis_from_webs)
                    if axis_webs is not None and settings.center_on_middle:
                        # the palm frame's +Y points from the centre to the middle finger's base: the centre lies on
                        # the line through that base along +Y (across the hand: where the base is)
                        across = _across(axis, normal)
                        center = center + float((base - center) @ across) * across
    if center is not None and front_shift is not None and settings.center_mid_plane:
        # the silhouette (its distance-transform centre, outline, webs, far end) is the hand's mid-plane seen from
        # the camera: its point on the mid-plane, moved out along the normal to the palm's front, not along the
        # view ray (which on a tilted hand lands half a thickness x tan(tilt) to the side)
        center = _front_from_mid(center, normal, front_shift)
    tips_l = rig.rectify_points("left", _pts(hl, "fingertips"))
    tips_r = rig.rectify_points("right", _pts(hr, "fingertips"))
    vall_l = rig.rectify_points("left", _pts(hl, "valleys"))
    vall_r = rig.rectify_points("right", _pts(hr, "valleys"))
    d_ref = d0
    if center is not None:
        d_ref = rig.depth_to_disparity(center[2])
    else:
        # no palm plane: an open hand's palm centres' own disparity (the outline's d0 is the hand's sides); a
        # closed hand's centres are not one point in both views, its outline's disparity is the better guess
        is_open = getattr(hl, "posture", "open") == "open"
        center = rig.triangulate(pl, float(pl[0] - pr[0]) if is_open else d0)[0]
    dt = match_points(rig, tips_l, tips_r, d_ref, settings)
    dvv = match_points(rig, vall_l, vall_r, d_ref, settings)
    if len(samples) and len(tips_l):
        # a fingertip's depth from the dense outline samples around it (the matched detections are coarse)
        _tip_depths(samples, tips_l, settings.tip_dense_radius * scale_r, dt)

    def lift(pts, ds):  # triangulate all at once (elementwise: the same numbers as one by one)
        if not len(pts):
            return []
        X = rig.triangulate(pts, ds)
        return [X[k] if np.isfinite(d) else None for k, d in enumerate(ds)]

    tips3 = lift(tips_l, dt)
    vall3 = lift(vall_l, dvv)
    if normal is None:
        # fallback: a plane through the sparse points (palm centre, matched valleys and fingertips)
        from .pose import fit_plane

        pts = [center] + [p for p in vall3 + tips3 if p is not None]
        if len(pts) >= 4:
            _, normal = fit_plane(np.array(pts))
    return StereoHand(left=hl, right=hr, palm_left_rect=np.asarray(pl, np.float64),
                      palm_right_rect=np.asarray(pr, np.float64), disparity=rig.depth_to_disparity(center[2]),
                      palm_center=np.asarray(center, np.float64), plane_normal=normal, plane_inliers=inliers,
                      fingertips=tips3, valleys=vall3, fingertips_left_rect=tips_l, valleys_left_rect=vall_l,
                      dense_points=samples, axis=axis, palm_center_dt=center_dt, radius_m=r_meas,
                      far_along_m=far_along, span_m=span_m, web_far_m=web_far, axis_webs=axis_webs)
