"""Depth-gated hand segmentation for the stereo tracker (bpy-free): hands are the nearest things in view.

:class:`DepthSegmenter` turns a stereo pair into hand masks for both views; :func:`outline_hands` reduces a mask to
the outlines and palm discs that stereo association needs (the right view needs no full feature pass).
"""

from __future__ import annotations

import math

import numpy as np

from .perception.features import cc_stats  # (uint16-label connected components, exact)
from .stereo import StereoRig


def _scaled(img, gain):
    """``img`` (uint8, BGR) with its channels multiplied by ``gain`` (saturating), or ``img`` itself for None."""
    import cv2

    return img if gain is None else cv2.convertScaleAbs(img.astype(np.float32) * gain)


class OutlineHand:
    """A right-view hand reduced to what stereo needs (outline, palm disc, bbox, area): no fingertips, posture or
    count, which association then does not compare. Built from a depth-gated mask blob in ~0.1 ms, against a few
    ms for the detector's full features."""

    __slots__ = ("contour", "bbox", "area", "palm_center", "palm_radius", "fingertips", "valleys",
                 "thumb_index", "posture", "extended_fingers", "confidence", "handedness", "direction")

    def __init__(self, contour, bbox, area, palm_center, palm_radius):
        self.contour, self.bbox, self.area = contour, bbox, area
        self.palm_center, self.palm_radius = palm_center, palm_radius
        self.fingertips, self.valleys = [], []
        self.thumb_index = self.posture = self.extended_fingers = None
        self.confidence, self.handedness, self.direction = 0.0, "unknown", (0.0, -1.0)

    def scaled(self, s: float) -> "OutlineHand":
        x, y, w, h = self.bbox
        return OutlineHand(np.round(self.contour.astype(np.float64) * s).astype(np.int32),
                           (int(round(x * s)), int(round(y * s)), int(round(w * s)), int(round(h * s))),
                           self.area * s * s, (self.palm_center[0] * s, self.palm_center[1] * s),
                           self.palm_radius * s)


def outline_hands(mask, max_hands: int = 3, min_area_frac: float = 0.004, min_relative: float = 0.15) -> list:
    """The largest blobs of a 0/255 (or 0/1) mask as :class:`OutlineHand` (mask coordinates), largest first."""
    import cv2

    m01 = np.asarray(mask)
    if m01.dtype != np.uint8 or m01.ndim != 2:  # (OpenCV's labelling and box take any non-zero uint8 as the mask)
        m01 = (m01 > 0).astype(np.uint8)
    H, W = m01.shape
    # the components of the mask's bounding box only (the same components, labels in the same raster order)
    bx, by, bw, bh = cv2.boundingRect(m01)
    if bw == 0 or bh == 0:
        return []
    n, lab, st, _ = cc_stats(m01[by:by + bh, bx:bx + bw])
    if n <= 1:
        return []
    lab_full = np.zeros((H, W), lab.dtype)
    lab_full[by:by + bh, bx:bx + bw] = lab
    lab = lab_full
    st = st.copy()
    st[:, 0] += bx
    st[:, 1] += by
    order = np.argsort(-st[1:, cv2.CC_STAT_AREA]) + 1
    biggest = st[order[0], cv2.CC_STAT_AREA]
    out = []
    for j in order[:max_hands]:
        x, y, w, h, a = (int(v) for v in st[j])
        if a < max(12, min_area_frac * H * W) or a < min_relative * biggest:
            break
        x0, y0, x1, y1 = max(0, x - 1), max(0, y - 1), min(W, x + w + 1), min(H, y + h + 1)
        crop = (lab[y0:y1, x0:x1] == j).astype(np.uint8)
        cs, _ = cv2.findContours(crop, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        if not cs:
            continue
        c = max(cs, key=len).reshape(-1, 2) + np.array([x0, y0], np.int32)
        dt = cv2.distanceTransform(crop, cv2.DIST_L2, 5)
        _, r, _, (px, py) = cv2.minMaxLoc(dt)
        out.append(OutlineHand(c.astype(np.int32), (x, y, w, h), float(a), (float(px + x0), float(py + y0)),
                               float(r)))
    return out


class DepthSegmenter:
    """Hands are the nearest things: a coarse disparity map (cv2.StereoSGBM at 1/``factor`` resolution of the
    rectified pair) marks what lies within arm's reach; a colour model is learnt per frame from it (chroma histogram
    of the near region against the far one, exponentially remembered), back-projected onto each view and gated by
    the near region mapped back into that view. Skin-coloured walls, doors and faces further away drop out; so does
    a skin model that does not fit this person or this light. Returns 0/255 masks at the detector's work
    resolution in the INPUT images' coordinates (raw or rectified), for ``HandDetector.hands_from_mask`` (scale
    its hands by :attr:`work_scale`)."""

    def __init__(self, rig: StereoRig, factor: int = 4, z_min: float = 0.2, z_max: float = 0.85,
                 work_width: int = 256, memory: float = 0.5):
        import cv2

        self.rig = rig
        self.k = int(factor)
        w, h = rig.image_size
        self.size = (w, h)
        self.low = (w // self.k, h // self.k)
        kw = max(1, int(math.ceil(w / float(work_width))))  # integer reduction, like the detector's
        self.work = (w // kw, h // kw)
        self.kw = kw
        k = self.k
        S = np.array([[1.0 / k, 0, 0.5 / k - 0.5], [0, 1.0 / k, 0.5 / k - 0.5], [0, 0, 1]])
        cal = rig.calib
        if rig.rectified_input:
            self.maps = None
        else:
            self.maps, self.inverse = [], []
            ww, wh = self.work
            gx, gy = np.meshgrid((np.arange(ww) + 0.5) * kw - 0.5, (np.arange(wh) + 0.5) * kw - 0.5)
            grid = np.column_stack([gx.ravel(), gy.ravel()]).astype(np.float64).reshape(-1, 1, 2)
            for K, D, R, P in ((cal.K1, cal.D1, cal.R1, cal.P1), (cal.K2, cal.D2, cal.R2, cal.P2)):
                Pl = (S @ np.asarray(P))[:3, :3]
                mx, my = cv2.initUndistortRectifyMap(K, D, R, Pl, self.low, cv2.CV_16SC2)
                self.maps.append((mx, my))
                # where each work-resolution input pixel falls in the low-res rectified grid (computed once)
                inv = cv2.undistortPoints(grid, K, D, R=R, P=Pl).reshape(wh, ww, 2).astype(np.float32)
                self.inverse.append((np.ascontiguousarray(inv[..., 0]), np.ascontiguousarray(inv[..., 1])))
        f_low = rig.f / k
        self.d_min = f_low * rig.B / z_max
        self.d_max = f_low * rig.B / z_min
        self.num_disp = int(16 * math.ceil((self.d_max + 2) / 16.0))
        # StereoSGBM leaves its first minDisparity + numDisparities columns without a disparity (the left ~30 % of
        # the picture at 160 px: a hand there is not near). ``pad_left`` (on): that band gets its own SGBM on the
        # left strip padded by a mirror of the image, so that every column a hand can be matched in (x >= d_min:
        # the right camera sees it) gets one; matches into the padding are dropped, the rest of the map is the
        # unpadded SGBM's (bit for bit), the band's disparities stay out of the touching-hands split and out of
        # the colour model's learning (~+50 % SGBM time on refresh pairs). bench_real_stereo count 70.8 ->
        # 83.3 %; synthetic bench_tracking: pose rates equal, the band's new mask pixels ~97 % hand (GT); the
        # now complete thumb pulled the palm plane and changed the still hand's pose modes (answered in
        # stereo.py: the sideways-thumb exclusion and the still anchor's span limit).
        self.pad_left = True
        self.pad = max(0, self.num_disp - int(math.floor(self.d_min)))
        self.sgbm = cv2.StereoSGBM_create(minDisparity=0, numDisparities=self.num_disp, blockSize=5, P1=8 * 25,
                                          P2=32 * 25, uniquenessRatio=10, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
        self.memory = float(memory)
        self.far_weight = 3.0
        self.face_margin = 0.15  # a face within reach: its near pixels up to this fraction nearer than it are face
        self.split_depth_px = 2.0  # split a blob whose two depth groups are this many low-res px apart (0: off)
        self.hist = None
        self.interval = 1      # full depth pass every this many frames while tracking (Tracker: depth_interval)
        self.drift_px = 1      # gate widening per frame of reuse, work pixels (~3 px at 640x480)
        self._cache = None
        self._age = 0
        self.last_cached = False  # the last masks() reused the depth of an earlier pair
        self._disp_left = None    # the last full pass's near disparities (low-res px) at work resolution, left view
        self._near_d = None       # ... made from its (near region, disparity map) when blob_disparity first asks
        self._lazy = None         # what right_mask() needs when masks(right_view=False) left the right view out
        # colour: the right view's channels scaled onto the left view's before the colour model is back-projected
        # on it (see _right_gain); gains within match_tol of 1 are left alone (a matched pair; the renders measure 0-2.4 %: unchanged)
        self.match_colour = True
        self.match_tol = 0.05
        self.right_gain = None
        self.gain_every = 3       # tracking: the gains re-measured on every this many full passes (see masks)
        self._gain_age = 0
        self.last_tips = 0        # low-res pixels the last full pass added by _extend_thin
        self.roi = True           # colour and gate on the gate's bounding box only (False: the whole frame, same masks)
        # real-skin hand masks inside the gate (handmask.HandMasker: the near/far ratio's mask, grown by the learnt
        # skin model where it is full of holes; None: the near/far ratio alone)
        from .handmask import HandMasker

        self.handmask = HandMasker()
        # thin skin parts leaving the near region (fingertips SGBM gave the background's disparity), verified by
        # stereo: see _extend_thin; steps from the near region, 0: off. OFF by default. Measured (bench_tracking,
        # tracking mode, tips 8 / tip_rows 3 against off): held-out static seed 23 centre 13.8 -> 11.1 mm
        # (independent 17.8 -> 15.8, p95 27.1 -> 21.7), demo 8.2 -> 7.3 mm (p95 20.0 -> 12.2), fingertips p95
        # 23.1 -> 15.7 mm, pose rates equal on the 9 bench sessions; but palm normals a little worse (demo 2.3 ->
        # 2.5, seed 23 4.1 -> 4.6 deg, real photos' open hands 2.0 -> 2.2 deg: the plane fit takes the fingers'
        # outline, and a complete finger is not in the palm plane - ground-truth masks give demo 2.8 deg too), and
        # a new held-out static (seed 63, a rod across the fingers) lost its 4 of 20 frames read open (independent;
        # 0 % in tracking mode either way): +7 px on a fingertip flipped the features' reading
        self.tips = 0
        self.tip_width = 0.8   # widest row run of such a part, in palm radii (the near region's largest inscribed)
        self.tip_tol = 1.5     # its two edges in the right view at the hand's disparity, within this (low-res px)
        self.tip_rows = 3      # pieces of fewer rows are left out (a 1-2 row cap moves the far end by less than
        # the mask's own noise, and flipped the features' reading: without it demo pose rate 93.9 -> 89.8 %)

    def _half(self, img):
        """The image at half resolution by INTER_AREA's 2x fast path (~0.2 ms for 640x480, against ~1.2-1.7 ms
        for a direct 1/3 or 1/4 INTER_AREA reduction), or None for odd sizes. Shared by both reductions below."""
        import cv2

        h, w = img.shape[:2]
        if w % 2 or h % 2:
            return None
        return cv2.resize(img, (w // 2, h // 2), interpolation=cv2.INTER_AREA)

    def _low(self, side, img, half=None):
        import cv2

        if self.maps is None:
            if half is not None and self.k % 2 == 0:
                return cv2.resize(half, self.low, interpolation=cv2.INTER_AREA)  # 2x again (k = 4)
            return cv2.resize(img, self.low, interpolation=cv2.INTER_AREA)
        mx, my = self.maps[0 if side == "left" else 1]
        return cv2.remap(img, mx, my, cv2.INTER_LINEAR)

    def _small(self, img, half=None, rows=None, cols=None):
        """The image at the detector's work resolution (1/kw); ``rows`` = (y0, y1): only those work-resolution
        rows (y0 even for kw = 3), the same pixels as the whole reduction's rows. ``half``: the whole image at half
        resolution when already computed (else only the rows needed are reduced). ``cols`` = (x0, x1): only those
        work-resolution columns are wanted (the others may be anything; kw = 3 without ``half``: only the half
        image's columns that they read are reduced, the rest left 0 - the wanted pixels are the same)."""
        import cv2

        kw = self.kw
        ww, wh = self.work
        y0, y1 = (0, wh) if rows is None else rows
        if kw == 1:
            return img[y0:y1]
        H, W = img.shape[:2]
        even = W % 2 == 0 and H % 2 == 0
        if kw == 2 and even:
            return half[y0:y1] if half is not None else cv2.resize(
                img[2 * y0:2 * y1], (W // 2, y1 - y0), interpolation=cv2.INTER_AREA)
        if kw == 3 and even and y0 % 2 == 0 and (y1 % 2 == 0 or y1 == wh):
            # 2x area + 1.5x bilinear: nearly the 3x box filter, at a quarter of its cost. Rows: the vertical
            # step is exactly 1.5 (h = 3 wh), so rows 1.5 y0.. of the half image give work rows y0.. exactly
            hy0, hy1 = 3 * y0 // 2, min(H // 2, (3 * y1 + 1) // 2)
            if half is None and cols is not None:
                # the 1.5x bilinear step reads half-image columns floor((x + 0.5) W/2/ww - 0.5) and the next one
                # for work column x: reduce those (2x area is per 2x2 block: the same pixels), with a margin
                fx = (W // 2) / float(ww)
                hx0 = max(0, int(math.floor((cols[0] + 0.5) * fx - 0.5)) - 2)
                hx1 = min(W // 2, int(math.ceil((cols[1] - 0.5) * fx - 0.5)) + 3)
                hh = np.zeros((hy1 - hy0, W // 2) + img.shape[2:], img.dtype)
                if hx1 > hx0:
                    hh[:, hx0:hx1] = cv2.resize(img[2 * hy0:2 * hy1, 2 * hx0:2 * hx1], (hx1 - hx0, hy1 - hy0),
                                                interpolation=cv2.INTER_AREA)
            elif half is None:
                hh = cv2.resize(img[2 * hy0:2 * hy1], (W // 2, hy1 - hy0), interpolation=cv2.INTER_AREA)
            else:
                hh = half[hy0:hy1]
            if rows is None or (y0 == 0 and y1 == wh):
                return cv2.resize(hh, self.work, interpolation=cv2.INTER_LINEAR)
            return cv2.resize(hh, (ww, y1 - y0), interpolation=cv2.INTER_LINEAR)
        return cv2.resize(img[kw * y0:kw * y1, : ww * kw], (ww, y1 - y0), interpolation=cv2.INTER_AREA)

    def _to_input(self, side, mask_rect):
        """A low-res rectified mask -> a work-resolution mask in the input image's coordinates."""
        import cv2

        ww, wh = self.work
        if self.maps is None:
            return cv2.resize(mask_rect, (ww, wh), interpolation=cv2.INTER_NEAREST)
        ix, iy = self.inverse[0 if side == "left" else 1]
        return cv2.remap(mask_rect, ix, iy, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)

    def masks(self, left, right, refresh: bool = True, exclude=(), right_view: bool = True):
        """(left mask, right mask) at work resolution, or None when nothing lies within reach.

        ``refresh=False`` (tracking, hands found last frame): the disparity map, near region and colour model of
        the last full pass are reused for up to ``interval - 1`` frames (the gate is widened by ``drift_px`` work
        pixels per reused frame for the hands' motion, on every pair alike); only the colour back-projection and the gate run on
        these pairs (~1/3 of the cost). ``right_view=False``: the right mask is None, made only when asked for
        (:meth:`right_mask`, the same mask); the left hands' disparities come from :meth:`blob_disparity`."""
        import cv2

        if not (left.dtype == np.uint8 and left.ndim == 3 and left.shape[2] == 3):
            from .perception.skin import to_bgr8

            left, right = to_bgr8(left), to_bgr8(right)
        self._left_image = left  # (the colour model's table reads it: see handmask.HandMasker.table)
        if (not refresh and self.interval > 1 and self._cache is not None and self.hist is not None
                and self._age < self.interval - 1):
            self._age += 1
            self.last_cached = True
            return self._views(left, right, None, None, *self._cache, extra=self._extra(), right_view=right_view)
        self._cache = None
        self._disp_left = None
        self._near_d = None
        self._lazy = None
        self._age = 0
        self.last_cached = False
        hl_, hr_ = self._half(left), self._half(right)
        ll, rl0 = self._low("left", left, hl_), self._low("right", right, hr_)
        # the right camera's colours onto the left one's (two webcams differ in exposure gain and white balance):
        # the last pass's gains first (a rig's cameras do not change from pair to pair), SGBM once more only
        # when the residual is beyond match_tol (the first pair, or the exposure changed)
        gain = self.right_gain
        # ... measured on every pass without tracked hands (``refresh``) and on every ``gain_every``-th tracking
        # pass (~0.35 ms a measurement; an exposure change is then followed within ~gain_every x interval pairs)
        measure = refresh or self.hist is None or self.gain_every <= 1 or self._gain_age + 1 >= self.gain_every
        self._gain_age = 0 if measure else self._gain_age + 1
        for attempt in range(2):
            rl = _scaled(rl0, gain)
            d, band = self._disparity(ll, rl)
            g = self._right_gain(ll, rl, d) if measure else None
            if g is not None:
                gain = g if gain is None else (gain * g).astype(np.float32)
            if g is None or attempt == 1:
                break
        self.right_gain = None if gain is None or np.abs(gain - 1.0).max() <= self.match_tol else gain
        B = self.num_disp
        d -= self.rig.disparity_offset() / self.k
        near = ((d >= self.d_min) & (d <= self.d_max)).astype(np.uint8)
        if cv2.countNonZero(near) < 0.002 * near.size:  # near, learn, core: 0/1 (counts = sums)
            return None
        k3 = np.ones((3, 3), np.uint8)
        learn = None
        if band:
            # the colour model learns from the near region right of the band (as without pad_left) unless the
            # hands are mostly in the band: the band's near region also holds what touches the hand there (a rod,
            # the chin behind the thumb), and learnt as hand colour it moved the boundary everywhere (sample demo
            # frames 24/83: centre 3 -> 9-15 mm)
            nb = near.copy()
            nb[:, :B] = 0
            learn = cv2.morphologyEx(nb, cv2.MORPH_OPEN, k3)
        near = cv2.morphologyEx(near, cv2.MORPH_OPEN, k3)
        if exclude:
            # faces within reach (boxes in the raw left image): out of the near region before anything learns from
            # it, so that they neither gate nor colour the hands, in either view (the right one's near region is
            # this one shifted by its disparity)
            cut = self._face_pixels(near, d, exclude)
            if cut is not None:
                near = near & (1 - cut)
                if learn is not None:
                    learn = learn & (1 - cut)
        if learn is None or cv2.countNonZero(learn) < 0.5 * cv2.countNonZero(near):
            learn = near
        far = (cv2.dilate(learn, np.ones((9, 9), np.uint8)) == 0).astype(np.uint8)
        ycc = cv2.cvtColor(ll, cv2.COLOR_BGR2YCrCb)
        # learn from the confident inside of the near region (block matching fattens objects onto their
        # background by about half a window)
        core = cv2.erode(learn, np.ones((5, 5), np.uint8))
        if cv2.countNonZero(core) < 0.3 * cv2.countNonZero(learn):
            core = learn
        hn = cv2.calcHist([ycc], [1, 2], core, [32, 32], [0, 256, 0, 256])
        hf = cv2.calcHist([ycc], [1, 2], far, [32, 32], [0, 256, 0, 256])
        # the background right around the near region: what the matcher may have smeared the hand's disparity
        # over (weighted up below); a skin-coloured wall elsewhere in the picture is left to the depth gate
        ring = (cv2.dilate(learn, np.ones((15, 15), np.uint8)) - cv2.dilate(learn, np.ones((5, 5), np.uint8))) > 0
        hr = cv2.calcHist([ycc], [1, 2], ring.astype(np.uint8), [32, 32], [0, 256, 0, 256])
        hn = cv2.GaussianBlur(hn, (3, 3), 0) / max(float(hn.sum()), 1.0)
        hf = cv2.GaussianBlur(hf, (3, 3), 0) / max(float(hf.sum()), 1.0)
        hr = cv2.GaussianBlur(hr, (3, 3), 0) / max(float(hr.sum()), 1.0)
        if self.hist is None:
            self.hist = [hn, hf, hr]
            if self.handmask is not None:
                self.handmask.reset()   # (no colour memory: nor the table's hysteresis)
        else:
            a = self.memory
            self.hist = [a * h0 + (1 - a) * h1 for h0, h1 in zip(self.hist, (hn, hf, hr))]
        # P(near | colour) against the far region and, weighted up, the ring of background around the near one
        ratio = (255.0 * self.hist[0] / (self.hist[0] + self.hist[1] + self.far_weight * self.hist[2] + 1e-6)
                 ).astype(np.float32)
        self.last_tips = 0
        if self.tips:
            near0 = near
            near, d = self._extend_thin(ll, rl, ycc, d, near, ratio, left)
        # the near region in the right view: shift the left one's pixels by their disparity
        ys, xs = near.view(bool).nonzero()  # (near is 0/1: the same indices as np.nonzero, ~2x faster)
        near_r = np.zeros_like(near)
        xr = np.round(xs - d[ys, xs]).astype(int)
        ok = (xr >= 0) & (xr < near.shape[1])
        near_r[ys[ok], xr[ok]] = 1
        # disparities of the near pixels in both views (for splitting touching hands at different depths)
        # quarter-pixel steps: 4 d rounded half to even and saturated (d > 0 on near pixels), 0 elsewhere - by
        # OpenCV (np.where(near > 0, np.clip(np.round(d * 4), 0, 255), 0) as uint8, the same values, ~15x faster)
        dq = cv2.multiply(cv2.convertScaleAbs(d, alpha=4.0), near)
        # the near pixels' disparities (the band's too): the hands' depth when the right view is left out
        # (blob_disparity maps them to work resolution when first asked, not on every pass)
        self._near_d = (near, d)
        if band:
            # the band's disparities gate and colour the hands but do not split them: its matching is less sure
            # (a strip of its own, fewer candidates: d <= x), and with them in the split's depth groups the seam
            # between the pointer and the anchor touching it vanished (demo frames 33-37: merged blob, identity
            # swap; pose rate 93.9 -> 75.5 %)
            dq[:, :B] = 0
        if self.last_tips:
            # the thin parts' disparities are the hand's assumed, not measured: they gate, but do not split (with
            # the nearest disparity around them - the pointer's, next to the anchor's fingers - they did)
            dq[(near > 0) & (near0 == 0)] = 0
        dq_r = np.zeros_like(dq)
        dq_r[ys[ok], xr[ok]] = dq[ys[ok], xs[ok]]
        # what the other views need, at input work resolution (also reused by the frames in between)
        cache = []
        for side, nm, dd in (("left", near, dq), ("right", near_r, dq_r)):
            cache.append((self._to_input(side, cv2.dilate(nm * 255, k3)),
                          cv2.dilate(self._to_input(side, dd), k3) if self.split_depth_px else None))
        self._cache = (ratio, cache)
        return self._views(left, right, hl_, hr_, ratio, cache, extra=self._extra(), right_view=right_view)

    def right_mask(self):
        """The right mask the last ``masks(right_view=False)`` left out (the same as ``masks()`` gives), or None."""
        if self._lazy is None:
            return None
        args = self._lazy
        self._lazy = None
        return self._view(*args)

    def blob_disparity(self, contour, center=None, radius: float = 0.0, min_pixels: int = 20):
        """The full-resolution rectified disparity (with the rig's offset) of a left-mask blob, from the last full
        pass's disparity map: the median over the near pixels inside ``contour`` ((n, 2) work-resolution pixels of
        the left mask) - within ``radius`` of ``center`` (the palm disc: a blob with the other hand merged in
        holds both hands' depths) when that disc holds ``min_pixels`` of them -, or None (no map, or fewer than
        ``min_pixels`` such pixels)."""
        import cv2

        if self._disp_left is None and self._near_d is not None:
            near, d = self._near_d
            self._disp_left = self._to_input("left", np.where(near > 0, d, np.float32(0)).astype(np.float32))
        D = self._disp_left
        c = np.asarray(contour, np.int32).reshape(-1, 2)
        if D is None or len(c) < 3:
            return None
        x, y, w, h = cv2.boundingRect(c)
        H, W = D.shape
        x0, y0, x1, y1 = max(0, x), max(0, y), min(W, x + w), min(H, y + h)
        if x1 <= x0 or y1 <= y0:
            return None
        m = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillPoly(m, [c - np.array([x0, y0], np.int32)], 1)
        sel = (m > 0) & (D[y0:y1, x0:x1] > 0)
        if center is not None and radius > 0:
            yy, xx = np.ogrid[y0:y1, x0:x1]
            disc = sel & ((xx - float(center[0])) ** 2 + (yy - float(center[1])) ** 2 <= float(radius) ** 2)
            if np.count_nonzero(disc) >= min_pixels:
                sel = disc
        v = D[y0:y1, x0:x1][sel]
        if v.size < min_pixels:
            return None
        return float(np.median(v)) * self.k + self.rig.disparity_offset()

    def _face_pixels(self, near, d, boxes):
        """0/1 low-res mask of the near pixels that belong to a face within reach, or None: for each face box (raw
        left image) whose central half is mostly near (a face beyond the gate is not in the near region anyway, and
        its ellipse must not clip a hand beside it), the near pixels inside its ellipse
        (``perception.faces.face_ellipse``) that are not clearly nearer than the face (disparity at most
        ``face_margin`` x the face's median above it: a hand held in front of the face stays)."""
        import cv2

        from .perception.faces import face_ellipse

        out = None
        H, W = near.shape
        k = float(self.k)
        for b in boxes:
            (cx, cy), (ax, ay) = face_ellipse(b)
            u, v = self.rig.rectify_points("left", [(cx, cy)])[0] / k
            w, h = b[2], b[3]
            x0, x1 = max(0, int(u - 0.25 * w / k)), min(W, int(round(u + 0.25 * w / k)) + 1)
            y0, y1 = max(0, int(v - 0.25 * h / k)), min(H, int(round(v + 0.25 * h / k)) + 1)
            core = near[y0:y1, x0:x1]
            if core.size == 0 or cv2.countNonZero(core) < 0.5 * core.size:
                continue
            d_face = float(np.median(d[y0:y1, x0:x1][core > 0]))
            ell = np.zeros_like(near)
            cv2.ellipse(ell, (int(round(u)), int(round(v))), (int(round(ax / k)), int(round(ay / k))), 0, 0, 360, 1,
                        -1)
            face = ell & near & (d <= d_face * (1.0 + self.face_margin)).view(np.uint8)
            out = face if out is None else out | face
        return out

    def _extend_thin(self, ll, rl, ycc_l, d, near, ratio, image=None):
        """Grow the low-res near region (0/1) into thin skin-coloured parts that leave it - fingertips, which SGBM
        at 1/4 resolution gives the background's disparity - and give them the hand's disparity (the largest near
        disparity within ``tips`` px, a box). A row run of skin (the hand mask's table, else the near/far ratio)
        in the left view joins when it holds a pixel within that reach, is thin (2 px to ``tip_width`` palm radii,
        the near region's largest inscribed circle: a finger, not a face or a wall), the right view has a skin run
        with both its edges at that disparity (within ``tip_tol`` px) but not also at the disparity SGBM gave it
        (a skin-coloured textured wall matches at its own depth), and it connects to the near region. A
        skin-coloured face just beyond the gate is wide (its runs merge with a finger in front of it) and its edges
        in the right view are not the finger's: it does not join; nor do horizontal fingers (a rectified pair sees
        no disparity along a row run). Works on the crop around the near region only (~10 % of a full pass)."""
        import cv2

        T = int(self.tips)
        H, W0 = near.shape
        bx, by, bw, bh = cv2.boundingRect(near)
        if bw == 0:
            return near, d
        # the crop: rows within reach of the near region; columns as well, plus what the right view needs (a run
        # the crop cuts is then always too wide to join, or its right edge too far away to match)
        y0, y1 = max(0, by - T), min(H, by + bh + T)
        r = float(cv2.distanceTransform(near[by:by + bh, bx:bx + bw], cv2.DIST_L2, 3).max())
        wmax = max(3.0, self.tip_width * r)
        wpad = int(math.ceil(wmax)) + 2
        d_hi = float(cv2.minMaxLoc(d, near)[1])
        x0 = max(0, bx - T - int(math.ceil(d_hi)) - wpad)
        x1 = min(W0, bx + bw + T + wpad)
        W = x1 - x0
        nr = near[y0:y1, x0:x1]
        if self.handmask is not None:
            lut = self.handmask.table(self.hist, image)  # (the same table _views reads: built once per pass)
            thr = 100
        else:
            lut, thr = ratio, 128
        sl = cv2.calcBackProject([np.ascontiguousarray(ycc_l[y0:y1, x0:x1])], [1, 2], lut, [0, 256, 0, 256], 1) > thr
        # the nearest (largest) near disparity within reach, in quarter pixels (uint8: OpenCV's fast dilation)
        dq = cv2.multiply(cv2.convertScaleAbs(d[y0:y1, x0:x1], alpha=4.0), nr)  # (near: d > 0, rounded, saturated)
        dc = cv2.dilate(dq, np.ones((2 * T + 1, 2 * T + 1), np.uint8))
        q_min = int(math.ceil(4.0 * self.d_min))
        reach = sl & (dc >= q_min) & (nr == 0)  # skin within reach of the near region, not near yet
        if not reach.any():
            return near, d
        ycc_r = cv2.cvtColor(np.ascontiguousarray(rl[y0:y1, x0:x1]), cv2.COLOR_BGR2YCrCb)
        sr = cv2.calcBackProject([ycc_r], [1, 2], lut, [0, 256, 0, 256], 1) > thr
        h, P = y1 - y0, W + 1  # rows are flattened with a False column after each: no run crosses rows

        def runs(m):  # the row runs of True: flat first index, flat last index + 1 (raster order)
            e = np.zeros((h, W + 2), np.int8)
            e[:, 1:-1] = m
            df = (e[:, 1:] - e[:, :-1]).ravel()
            return np.flatnonzero(df == 1), np.flatnonzero(df == -1)

        # the left view's thin skin runs that hold such pixels
        ls, le = runs(sl)
        ry, rs = np.divmod(ls, P)
        re_ = le - ry * P
        I = cv2.integral(reach.view(np.uint8))
        n_reach = I[ry + 1, re_] - I[ry + 1, rs] - I[ry, re_] + I[ry, rs]
        mid = (rs + re_ - 1) // 2
        dv = dc[ry, mid] * 0.25
        ok = ((re_ - rs) <= wmax) & ((re_ - rs) >= 2) & (n_reach > 0) & (dv >= self.d_min)
        if not ok.any():
            return near, d
        ls, le, ry, rs, re_, dv, mid = ls[ok], le[ok], ry[ok], rs[ok], re_[ok], dv[ok], mid[ok]
        # the right view's skin run at that disparity: both edges where the left run's are, shifted by it
        qs, qe = runs(sr)
        if len(qs) == 0:
            return near, d
        def matched(disp):  # the right view's run at disparity ``disp`` has both edges of the left run, shifted
            x = np.round(mid - disp).astype(np.int64)
            pos = ry * P + np.clip(x, 0, W - 1)
            kk = np.clip(np.searchsorted(qs, pos, side="right") - 1, 0, len(qs) - 1)
            m = (x >= 0) & (x < W) & (pos < qe[kk]) & (qs[kk] <= pos)
            m &= np.abs(qs[kk] - (ls - disp)) <= self.tip_tol
            return m & (np.abs(qe[kk] - (le - disp)) <= self.tip_tol)

        ok = matched(dv)
        # ... and not equally well at the disparity SGBM gave it (a textured wall of skin colour, matched at its own
        # depth, has runs whose edges fit any disparity near it by chance less often than its true one)
        da = d[y0 + ry, x0 + mid]
        alt = (da >= 0) & (np.abs(da - dv) > 2 * self.tip_tol)
        ok &= ~(alt & matched(da))
        if not ok.any():
            return near, d
        # the accepted runs' pixels outside the near region, as a mask (starts +1, ends -1, summed along)
        acc = np.zeros(h * P + 1, np.int8)
        acc[ls[ok]] = 1
        acc[le[ok]] = -1
        add = np.cumsum(acc[:-1], dtype=np.int8).reshape(h, P)[:, :W].view(np.uint8) & (1 - nr)
        # ... those connected to it
        n, lab, st, _ = cv2.connectedComponentsWithStats(add, connectivity=8, ltype=cv2.CV_16U)
        if n <= 1:
            return near, d
        keep = np.zeros(n, bool)
        keep[lab[(cv2.dilate(nr, np.ones((3, 3), np.uint8)) > 0) & (add > 0)]] = True
        keep[0] = False
        keep &= st[:, cv2.CC_STAT_HEIGHT] >= self.tip_rows  # (a shorter piece: below the mask's own noise)
        ext = keep.view(np.uint8)[lab]
        self.last_tips = int(cv2.countNonZero(ext))
        if not self.last_tips:
            return near, d
        near = near.copy()
        d = d.copy()
        near[y0:y1, x0:x1] |= ext
        np.copyto(d[y0:y1, x0:x1], dc.astype(np.float32) * 0.25, where=ext > 0)
        return near, d

    def _disparity(self, ll, rl):
        """SGBM's disparity map of the low-res pair (low-res pixels, no rig offset) and the width of the left band
        filled by its own SGBM (0: none)."""
        import cv2

        gl, gr = cv2.cvtColor(ll, cv2.COLOR_BGR2GRAY), cv2.cvtColor(rl, cv2.COLOR_BGR2GRAY)
        d = self.sgbm.compute(gl, gr).astype(np.float32) / 16.0
        B = self.num_disp
        band = B if self.pad_left and self.pad and gl.shape[1] > B else 0  # columns filled by the band's own SGBM
        if band:
            # the band x < B from its own SGBM on the left strip, padded on the left by a mirror of the image
            # (replicated columns are horizontal streaks that match anything); the rest stays the unpadded SGBM's:
            # SGBM's left-to-right paths would otherwise run in from the band, and pull thin fingers next to it
            # onto the background (demo: fingertips cut)
            P = self.pad
            W2 = min(gl.shape[1], B + 16)
            ds = self.sgbm.compute(cv2.copyMakeBorder(gl[:, :W2], 0, 0, P, 0, cv2.BORDER_REFLECT_101),
                                   cv2.copyMakeBorder(gr[:, :W2], 0, 0, P, 0, cv2.BORDER_REFLECT_101))[:, P:P + B]
            ds = ds.astype(np.float32) / 16.0
            ds[ds > np.arange(B, dtype=np.float32)[None, :]] = -1.0  # matched into the padding: no match
            d[:, :B] = ds
        return d, band

    def _right_gain(self, ll, rl, d):
        """Per-channel (B, G, R) gains that bring the right camera's colours onto the left one's, or None when
        the two agree within ``match_tol``: per channel, the median of the left/right ratios over the pixels SGBM
        matched (left (x, y) against right (x - d, y); under- and over-exposed ones left out). Two real webcams
        differ in exposure gain and white balance; the colour model is learnt on the left view only, so without this the
        right view's hand falls out of it (bench_real_stereo --right-wb 1.15,0.9: hands found 24 -> 17/24).
        The gains scale the right view for SGBM (its costs and thresholds are absolute grey levels) and for the
        colour back-projection; ZNCC (the palm plane) is gain-invariant already and reads the unscaled images."""
        import cv2

        if not self.match_colour:
            return None
        ys, xs = np.nonzero(d[::4, ::4] >= 1.0)  # every 4th row and column: ~1000 pixels, plenty for 3 gains
        ys, xs = 4 * ys, 4 * xs
        if ys.size < 0.003 * d.size:
            return None
        xr = np.round(xs - d[ys, xs]).astype(np.intp)
        ok = xr >= 0
        # channels first (3, n), 8-bit: the exposure tests on the 8-bit values (the same comparisons as on their
        # float copies), the channel max/min as two elementwise steps (numpy's reductions over 3 are slow)
        a = ll[ys[ok], xs[ok]].T
        b = rl[ys[ok], xr[ok]].T
        good = cv2.max(cv2.max(a[0], a[1]), a[2]) < 250
        good &= cv2.max(cv2.max(b[0], b[1]), b[2]) < 250
        good &= cv2.min(cv2.min(a[0], a[1]), a[2]) > 8
        good &= cv2.min(cv2.min(b[0], b[1]), b[2]) > 8
        good = good.ravel()
        if np.count_nonzero(good) < 0.002 * d.size:
            return None
        # the median of the per-pixel ratios: pixels matched across an occlusion boundary are outliers (per
        # channel along contiguous rows: the same order statistics as np.median(..., axis=0) of the (n, 3) ratios)
        g = np.clip(np.median(a[:, good].astype(np.float32) / b[:, good].astype(np.float32), axis=1), 0.5, 2.0)
        return None if np.abs(g - 1.0).max() <= self.match_tol else g.astype(np.float32)

    def _extra(self) -> int:
        """Gate widening (work pixels) for the hands' motion over the reused pairs: the same on every pair, fresh
        or reused, so that a still hand's mask does not change with the depth refresh cycle (pose jitter)."""
        return (self.interval - 1) * self.drift_px if self.interval > 1 else 0

    def _views(self, left, right, hl_, hr_, ratio, cache, extra: int = 0, right_view: bool = True):
        """Both views' masks: skin colour by the near/far model, gated by the near region. All but the reduction
        to work resolution runs on the gate's bounding box only (with ``roi``; the masks are zero outside it
        either way, and the same bit for bit), so that work scales with the hands' size, not the image's.
        ``right_view=False``: the right one is None (kept for :meth:`right_mask`)."""
        ml = self._view(False, left, hl_, ratio, cache[0], extra)
        self._lazy = None
        if not right_view:
            self._lazy = (True, right, hr_, ratio, cache[1], extra)
            return ml, None
        return ml, self._view(True, right, hr_, ratio, cache[1], extra)

    def _view(self, is_right, img, half, ratio, gate_dd, extra):
        """One view's mask (see :meth:`_views`)."""
        import cv2

        gate0, dd = gate_dd
        g = 5 + 2 * int(extra)
        grow = np.ones((g, g), np.uint8)
        ww, wh = self.work
        m = np.zeros((wh, ww), np.uint8)
        if self.roi:
            bx, by, bw, bh = cv2.boundingRect(gate0)
            if bw == 0 or bh == 0:
                return m
            # the gate's dilation, the closing (which must see the zeros around the mask) and a pixel spare
            mg = g // 2 + 3
            x0, y0 = max(0, bx - mg), max(0, by - mg) // 2 * 2      # even rows: see _small
            x1, y1 = min(ww, bx + bw + mg), min(wh, (by + bh + mg + 1) // 2 * 2)
        else:
            x0, y0, x1, y1 = 0, 0, ww, wh
        gate = cv2.dilate(gate0[y0:y1, x0:x1], grow)
        small = self._small(img, half, (y0, y1), (x0, x1))[:, x0:x1]
        if is_right:  # the right camera's colours onto the left one's
            small = _scaled(small, self.right_gain)
        if self.handmask is not None:  # real-skin colour model + hole filling inside the gate (handmask.py)
            mc = self.handmask.mask(small, gate, self.hist, self._left_image)
        else:
            bp = cv2.calcBackProject([cv2.cvtColor(small, cv2.COLOR_BGR2YCrCb)], [1, 2], ratio, [0, 256, 0, 256], 1)
            mc = ((bp >= 128) & (gate > 0)).astype(np.uint8) * 255
            mc = cv2.morphologyEx(mc, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
        if dd is not None:
            mc = self._split_by_depth(mc, dd[y0:y1, x0:x1], m.size)
        m[y0:y1, x0:x1] = mc
        return m

    def _split_by_depth(self, m, dq, full_size=None):
        """Cut a blob in two where its pixels' disparities form two groups further apart than
        ``split_depth_px`` (low-res px): the pointer touching the anchor's palm is nearer than it. ``m`` may be a
        crop of the whole mask (``full_size``: the whole mask's pixel count, for the blob size threshold)."""
        import cv2

        # the mask's pixels with a disparity (dq is uint8: 0 = none): their count and range, by OpenCV on the crop
        has = cv2.bitwise_and(cv2.compare(m, 0, cv2.CMP_GT), cv2.compare(dq, 0, cv2.CMP_GT))
        if cv2.countNonZero(has) < 50:
            return m
        v_min, v_max = cv2.minMaxLoc(dq, has)[:2]
        if (int(v_max) - int(v_min)) / 4.0 < self.split_depth_px:  # no blob can hold two groups that far apart: nothing to cut
            return m
        # the blobs: with few labels, their areas and boxes from the labels alone (OpenCV's statistics pass is
        # most of connectedComponentsWithStats' time) - the same labels, areas and boxes; else with the statistics
        # (each blob is cut on its own: nothing below depends on the order of the labels either)
        thr = 0.02 * (full_size or m.size)
        n, lab = cv2.connectedComponents(m, connectivity=8, ltype=cv2.CV_16U if m.size < 65536 else cv2.CV_32S)
        if n <= 9:
            blobs = []
            for j in range(1, n):
                bj = lab == j
                if np.count_nonzero(bj) >= thr:
                    blobs.append((j, bj, cv2.boundingRect(bj.view(np.uint8))))
        else:
            n, lab, st, _ = cc_stats(m)
            blobs = [(int(j), None, tuple(int(q) for q in st[j, :4]))
                     for j in np.flatnonzero(st[1:, cv2.CC_STAT_AREA] >= thr) + 1]
        k = np.ones((3, 3), np.uint8)
        for j, bj, (bx, by, bw, bh) in blobs:  # the blob's box: all per-pixel work below on it only
            if bj is None:
                bj = lab == j
            blob = bj[by:by + bh, bx:bx + bw]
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
            blob = bj[y0:y1, x0:x1]
            dqb = dq[y0:y1, x0:x1]
            b8 = blob.view(np.uint8)                               # 0/1, for OpenCV's bitwise operations
            near_side = (blob & (dqb > t)).view(np.uint8)
            far_side = (blob & (dqb > 0) & (dqb <= t)).view(np.uint8)
            for _ in range(3):  # (0/1 images: a & (1 - b) is OpenCV's saturating a - b)
                grow_n = cv2.subtract(cv2.bitwise_and(cv2.dilate(near_side, k), b8), far_side)
                grow_f = cv2.subtract(cv2.bitwise_and(cv2.dilate(far_side, k), b8), near_side)
                near_side, far_side = cv2.bitwise_or(near_side, grow_n), cv2.bitwise_or(far_side, grow_f)
            seam = cv2.bitwise_and(cv2.dilate(near_side, k), cv2.dilate(far_side, k))  # a seam between them
            m[y0:y1, x0:x1][cv2.bitwise_and(b8, seam) > 0] = 0
        return m

    @property
    def work_scale(self) -> float:
        """Input pixels per work-resolution mask pixel."""
        return float(self.kw)
