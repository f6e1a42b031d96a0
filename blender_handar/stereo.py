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

import cv2
import numpy as np

from .errors import HandARError


@dataclasses.dataclass
class StereoSettings:
    z_min_m: float = 0.2            # depth gate: hands are within arm's reach ...
    z_max_m: float = 0.85           # ... and skin-coloured walls, doors and faces further away are rejected
    max_row_error_px: float = 12.0  # association: |v_left - v_right| of the palm centres (rectified rows)
    tip_row_error_px: float = 6.0   # fingertip / valley matching along epipolar rows
    tip_depth_window_m: float = 0.12  # a fingertip's depth must be this close to the palm's
    dense_palm_px: float = 14.0     # dense palm disparity: working resolution, in pixels across the palm radius
    dense_window: int = 5           # ZNCC window (pixels at dense_scale), odd
    dense_search_px: float = 14.0   # +- disparity search around the palm centres' disparity (full-res px)
    dense_min_zncc: float = 0.85
    dense_min_texture: float = 2.0  # grey-level standard deviation in a window below which a pixel is not used
    plane_ransac_px: float = 0.6    # inlier threshold of the RANSAC plane, in full-res disparity pixels
    palm_sample_fraction: float = 0.8  # dense samples inside this fraction of the palm radius
    min_plane_points: int = 12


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


# --- association ---------------------------------------------------------------------------------------------

def _pts(hand, name) -> np.ndarray:
    v = getattr(hand, name, None)
    if v is None:
        return np.zeros((0, 2))
    a = np.asarray(v, np.float64)
    return a.reshape(-1, 2) if a.size else np.zeros((0, 2))


def associate(rig: StereoRig, left_hands, right_hands, settings: StereoSettings):
    """Pairs (i, j, palm_left_rect, palm_right_rect) of the same hand in both views: same epipolar row, similar
    size and posture, a disparity within the depth gate. Best total cost over all assignments (at most a few
    hands per view)."""
    if not left_hands or not right_hands:
        return []
    Lc = rig.rectify_points("left", [h.palm_center for h in left_hands])
    Rc = rig.rectify_points("right", [h.palm_center for h in right_hands])
    d_lo = rig.depth_to_disparity(settings.z_max_m)
    d_hi = rig.depth_to_disparity(settings.z_min_m)
    cost = np.full((len(left_hands), len(right_hands)), np.inf)
    for i, hl in enumerate(left_hands):
        for j, hr in enumerate(right_hands):
            dv = abs(Lc[i, 1] - Rc[j, 1])
            d = Lc[i, 0] - Rc[j, 0]
            rl, rr = float(hl.palm_radius), float(hr.palm_radius)
            tol = settings.max_row_error_px + 0.25 * max(rl, rr)
            if dv > tol or not (d_lo * 0.9 <= d <= d_hi * 1.1):
                continue
            size = abs(math.log(max(rl, 1e-3) / max(rr, 1e-3)))
            if size > 0.5:
                continue
            c = dv / tol + 2.0 * size
            if getattr(hl, "posture", None) != getattr(hr, "posture", None):
                c += 0.5
            if getattr(hl, "extended_fingers", None) != getattr(hr, "extended_fingers", None):
                c += 0.25
            cost[i, j] = c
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
    return [(i, j, Lc[i], Rc[j]) for i, j in best]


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


def _box_valid(a, win: int):
    """Sum over win x win windows ('valid' positions) of an array (h, w, ...), via an integral image."""
    c = np.zeros((a.shape[0] + 1, a.shape[1] + 1) + a.shape[2:], np.float64)
    np.cumsum(a, axis=0, dtype=np.float64, out=c[1:, 1:])
    np.cumsum(c[1:, 1:], axis=1, out=c[1:, 1:])
    return c[win:, win:] - c[:-win, win:] - c[win:, :-win] + c[:-win, :-win]


def dense_palm_disparity(rig: StereoRig, left_img, right_img, center_rect, radius: float, d0: float,
                         settings: StereoSettings):
    """ZNCC plane sweep over the palm disc at reduced resolution, around the disparity ``d0``.

    The working scale puts about ``dense_palm_px`` dense pixels across the palm radius (never above full
    resolution), so the cost does not grow with the hand's size in the image. Returns (k, 3) samples (u, v, d)
    in full-resolution rectified left pixels with sub-pixel d, or an empty array. Only the palm's region of each
    view is resampled."""
    win = settings.dense_window | 1
    half = win // 2
    r_use = settings.palm_sample_fraction * radius
    s = float(np.clip(settings.dense_palm_px / max(r_use, 1e-3), 0.1, 1.0))
    rs = settings.dense_search_px
    pad = int(math.ceil((half + 1) / s)) + 1
    x0 = int(math.floor(center_rect[0] - r_use)) - pad
    x1 = int(math.ceil(center_rect[0] + r_use)) + pad + 1
    y0 = int(math.floor(center_rect[1] - r_use)) - pad
    y1 = int(math.ceil(center_rect[1] + r_use)) + pad + 1
    d_lo, d_hi = d0 - rs, d0 + rs
    L, (lx0, ly0) = rig.rectified_roi("left", left_img, x0, y0, x1, y1)
    if L is None or min(L.shape[:2]) * s < win + 2:
        return np.zeros((0, 3))
    ly1 = ly0 + L.shape[0]
    rx0 = int(math.floor(lx0 - d_hi)) - pad
    rx1 = int(math.ceil(lx0 + L.shape[1] - d_lo)) + pad
    R, (rxa, _) = rig.rectified_roi("right", right_img, rx0, ly0, rx1, ly1)
    if R is None or R.shape[0] != L.shape[0]:
        return np.zeros((0, 3))
    Lg = _gray(L)
    Rg = _gray(R)
    if s < 1.0:
        hh = max(win + 2, int(round(L.shape[0] * s)))
        sy = hh / L.shape[0]
        s = sy  # one scale for both axes and both views (columns resized with the same factor)
        Lg = cv2.resize(Lg, (max(1, int(round(L.shape[1] * s))), hh), interpolation=cv2.INTER_AREA)
        Rg = cv2.resize(Rg, (max(1, int(round(R.shape[1] * s))), hh), interpolation=cv2.INTER_AREA)
    sx_l = Lg.shape[1] / L.shape[1]
    sx_r = Rg.shape[1] / R.shape[1]
    Lg = Lg.astype(np.float32)
    Rg = Rg.astype(np.float32)
    hL, wL = Lg.shape
    wR = Rg.shape[1]
    # dense column c of a view covers full-res x = x0 + (c + 0.5)/sx - 0.5
    # for a left column c and a disparity d the right column is c_r = ((xl - d - rxa) + 0.5) * sx_r - 0.5
    # shifts m = 0..nk-1 are right columns j = c + smin + m (integer shifts of the dense grid)
    # d(c, j) = xl(c) - xr(j)
    cs = np.arange(wL)
    xl = lx0 + (cs + 0.5) / sx_l - 0.5

    def col_r(c_left, d):
        return (lx0 + (c_left + 0.5) / sx_l - 0.5 - d - rxa + 0.5) * sx_r - 0.5

    # integer column offset j - c for the disparity range (at the ROI centre column; sx_l ~ sx_r)
    cmid = wL / 2.0
    smin = int(math.floor(col_r(cmid, d_hi) - cmid))
    smax = int(math.ceil(col_r(cmid, d_lo) - cmid))
    nk = smax - smin + 1
    c0 = max(0, -smin)
    c1 = min(wL, wR - nk + 1 - smin)
    if c1 - c0 < win + 1 or nk < 3 or nk > 500:
        return np.zeros((0, 3))
    N = float(win * win)
    ksz = (win, win)

    def box(a):  # window sums at the 'valid' centres
        return cv2.boxFilter(a, -1, ksz, normalize=False, borderType=cv2.BORDER_CONSTANT)[half:-half, half:-half]

    Lc = np.ascontiguousarray(Lg[:, c0:c1])
    SL = box(Lc)
    SLL = box(Lc * Lc)
    SRfull = cv2.boxFilter(Rg, -1, ksz, normalize=False, borderType=cv2.BORDER_CONSTANT)
    SRRfull = cv2.boxFilter(Rg * Rg, -1, ksz, normalize=False, borderType=cv2.BORDER_CONSTANT)
    win_view = np.lib.stride_tricks.sliding_window_view
    SR = win_view(SRfull, nk, axis=1)[half:-half, c0 + smin + half:c1 + smin - half, :]
    SRR = win_view(SRRfull, nk, axis=1)[half:-half, c0 + smin + half:c1 + smin - half, :]
    V = win_view(Rg, nk, axis=1)[:, c0 + smin:c1 + smin, :]
    SLR = box(np.ascontiguousarray(Lc[..., None] * V))
    if SLR.ndim == 2:
        SLR = SLR[..., None]
    varL = np.maximum(SLL - SL * SL / N, 0.0)
    varR = np.maximum(SRR - SR * SR / N, 0.0)
    z = (SLR - SL[..., None] * SR / N) / np.sqrt(varL[..., None] * varR + 1e-3)
    best = np.argmax(z, axis=2)
    hv, wv = best.shape
    ii, jj = np.mgrid[0:hv, 0:wv]
    peak = z[ii, jj, best]
    inner = (best > 0) & (best < nk - 1)
    bm = np.clip(best - 1, 0, nk - 1)
    bp = np.clip(best + 1, 0, nk - 1)
    zm, zp = z[ii, jj, bm], z[ii, jj, bp]
    den = zm - 2 * peak + zp
    delta = np.where(inner & (den < -1e-9), 0.5 * (zm - zp) / np.where(den < -1e-9, den, -1.0), 0.0)
    m_sub = best + np.clip(delta, -0.5, 0.5)
    # window centres: dense row ii + half, column c0 + jj + half (left); right column = that + smin + m_sub
    cl = c0 + jj + half
    cr = cl + smin + m_sub
    xl = lx0 + (cl + 0.5) / sx_l - 0.5
    xr = rxa + (cr + 0.5) / sx_r - 0.5
    yl = ly0 + (ii + half + 0.5) / s - 0.5
    d_full = xl - xr
    inside = (xl - center_rect[0]) ** 2 + (yl - center_rect[1]) ** 2 <= r_use ** 2
    texture = np.sqrt(varL / N)
    good = inside & inner & (peak >= settings.dense_min_zncc) & (texture >= settings.dense_min_texture)
    if not np.any(good):
        return np.zeros((0, 3))
    return np.column_stack([xl[good], yl[good], d_full[good]])


def fit_disparity_plane(samples, threshold_px: float, iterations: int = 64, rng=None):
    """RANSAC fit of d = a*u + b*v + c (a plane in space is exactly an affine disparity in a rectified pair).
    Returns ((a, b, c), inlier mask) or None."""
    p = np.asarray(samples, np.float64).reshape(-1, 3)
    n = len(p)
    if n < 3:
        return None
    rng = np.random.default_rng(1) if rng is None else rng
    u0, v0 = p[:, 0].mean(), p[:, 1].mean()  # centred for conditioning
    A = np.column_stack([p[:, 0] - u0, p[:, 1] - v0, np.ones(n)])
    idx = np.argsort(rng.random((iterations, n)), axis=1)[:, :3] if n < 64 else rng.integers(0, n, (iterations, 3))
    M = A[idx]  # (it, 3, 3)
    ok = np.abs(np.linalg.det(M)) > 1e-9
    if not np.any(ok):
        return None
    coefs = np.linalg.solve(M[ok], p[idx[ok], 2][..., None])[..., 0]  # (k, 3)
    res = np.abs(A @ coefs.T - p[:, 2:3])  # (n, k)
    counts = (res < threshold_px).sum(axis=0)
    inl = res[:, int(np.argmax(counts))] < threshold_px
    if inl.sum() < 3:
        return None
    for _ in range(2):
        coef, *_ = np.linalg.lstsq(A[inl], p[inl, 2], rcond=None)
        new = np.abs(A @ coef - p[:, 2]) < threshold_px
        if new.sum() < 3:
            break
        inl = new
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
    norm = np.linalg.norm(n)
    if norm < 1e-12 or C <= 0:
        return None
    n /= norm
    k = rig.f * rig.B * n[2] / C
    return n * k, n  # the point n*k lies on the plane (n.X = k)


# --- the whole per-hand step ---------------------------------------------------------------------------------

def stereo_hand(rig: StereoRig, hl, hr, pl, pr, left_img, right_img, settings: StereoSettings,
                dense: bool = True) -> StereoHand | None:
    """Triangulate one associated hand. Returns None when it fails the depth gate."""
    from .pose import ray_plane

    d0 = float(pl[0] - pr[0])
    z0 = rig.f * rig.B / max(d0 - rig.disparity_offset(), 1e-6)
    if not settings.z_min_m <= z0 <= settings.z_max_m:
        return None
    radius = float(hl.palm_radius)
    scale_r = radius
    if not rig.rectified_input:  # the palm radius in rectified pixels ~ raw (rectification barely scales)
        scale_r = radius * rig.f / float(rig.calib.K1[0, 0])
    samples = np.zeros((0, 3))
    plane = None
    inliers = 0
    if dense and left_img is not None and right_img is not None:
        samples = dense_palm_disparity(rig, left_img, right_img, pl, scale_r, d0, settings)
        if len(samples) >= settings.min_plane_points:
            fit = fit_disparity_plane(samples, settings.plane_ransac_px)
            if fit is not None and fit[1].sum() >= settings.min_plane_points:
                plane = plane_from_disparity(rig, fit[0])
                inliers = int(fit[1].sum())
                samples = samples[fit[1]]
    ray = rig.ray(pl)
    center = None
    normal = None
    if plane is not None:
        point, normal = plane
        center = ray_plane(ray, point, normal)
        if center is not None and not settings.z_min_m <= center[2] <= settings.z_max_m:
            center, normal = None, None
    tips_l = rig.rectify_points("left", _pts(hl, "fingertips"))
    tips_r = rig.rectify_points("right", _pts(hr, "fingertips"))
    vall_l = rig.rectify_points("left", _pts(hl, "valleys"))
    vall_r = rig.rectify_points("right", _pts(hr, "valleys"))
    d_ref = d0
    if center is not None:
        d_ref = rig.depth_to_disparity(center[2])
    else:
        center = rig.triangulate(pl, d0)[0]
    dt = match_points(rig, tips_l, tips_r, d_ref, settings)
    dvv = match_points(rig, vall_l, vall_r, d_ref, settings)
    tips3 = [None if not np.isfinite(d) else rig.triangulate(p, d)[0] for p, d in zip(tips_l, dt)]
    vall3 = [None if not np.isfinite(d) else rig.triangulate(p, d)[0] for p, d in zip(vall_l, dvv)]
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
                      dense_points=samples)
