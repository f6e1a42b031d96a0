"""Hand masks inside the depth gate on real skin (bpy-free).

The depth-gated segmenter (:class:`~blender_handar.depthseg.DepthSegmenter`) learns per frame which chroma is
near (the hands) and which is far (the room) from a few hundred pixels of a 1/4-resolution disparity map, and keeps
the gated pixels whose colour is more often near than far. On renders that works; on real skin it leaves the hand
full of holes: real skin spreads over more chroma than those pixels cover, and a skin-coloured room (a beige wall,
the face or the forearm behind the hand) puts the hand's own colours into the "far" histogram.

Inside the gate colour has only two jobs left: telling the hand from the background that block matching smeared
into the gate around it, and from near things that are not skin (a sleeve). :class:`HandMasker`, per view, on the
gate's box at the detector's work resolution:

1. ``base`` = the segmenter's own mask (colours more often near than far), kept as it is;
2. it GROWS geodesically (``grow`` steps of a 3x3 dilation; >= 50: without bound) into gated pixels whose colour (a) the detector's
   learnt skin model (:class:`~blender_handar.perception.skin.SkinModel`, its generic part, read in this frame's
   grey-world-shifted chroma as the detector does; posterior above ``skin_ref``) calls skin AND (b) is not more
   typical of the local background (the ring just outside the near region, plus ``far_share`` of the whole far
   region) than of the near core (histograms smoothed by ``smooth`` bins: a few hundred near pixels do not cover
   every skin chroma, so neighbouring bins count);
3. if colour finds (almost) nothing where depth sees a large near thing (``base``'s pixels plus the grown mask's
   pixels inside the gate's core number less than ``core_share`` of the core = the gate eroded by ``core`` px, beyond the matcher's fattening) - a hand in
   front of a wall or face of its own colour - the core is the hand (colours the skin model clearly rejects,
   log odds below ``-core_veto``, excepted);
4. only if 2-3 added at least ``trigger`` (20 %) to ``base`` - the ratio's mask was full of holes - is the result
   used (closed 3x3, enclosed holes up to ``hole_frac`` of its area filled: a palm's highlight or shadow is not a
   hole in the hand); otherwise ``base`` closed 3x3, bit for bit the masks before this module. Renders, whose hands
   the ratio already finds whole, keep their thin gaps between fingers and between touching hands.

A skin-coloured wall or face far away stays out (not in the gate); one right behind the hand stays out too (it is
the ring's colour, and the core leaves the fattened rim out); a dark or non-skin background in the gate is not
skin. The colour decisions are one 64x64 lookup table over (Cr, Cb), rebuilt when the segmenter's histograms change
(~0.2 ms), and one back-projection per view. Measured (tools/bench_real_stereo.py, real photos as pseudo-stereo
pairs): finger count 50.0 -> 70.8 %, hands found 20 -> 24/24 (with DepthSegmenter.pad_left 83.3 %, the single-image
detector's rate); the synthetic sessions of tools/bench_tracking.py are unchanged (step 4 never fires there).
Options measured and left off: ``adaptive`` (the detector's image-adaptive non-skin), ``dark`` (no growth into
pixels darker than ``dark`` x the hand's median luma), ``shift=False``.
"""

from __future__ import annotations

import numpy as np

from .perception.skin import SkinModel, grey_shift

LOG_CLIP = 4.0   # log-odds terms are clipped to +-this
TB = 64          # table bins per chroma axis (4 levels each; the segmenter's histograms have 32)


def _logit(p, eps: float = 1e-4):
    p = np.clip(p, eps, 1.0 - eps)
    return np.log(p / (1.0 - p))


class HandMasker:
    """Hand mask inside a depth gate (see the module docstring for the steps and the parameters). Log odds are
    natural logs.

    ``skin_ref``: the skin posterior (generic model) counted as neutral;
    ``smooth``: Gaussian sigma, in the segmenter's 32-bin histogram bins, of the near/background histograms;
    ``far_share``: share of the whole far region in the background likelihood (the rest: the ring around the
    near region); ``bias``: added to the near-vs-background log odds of a colour before it may be added;
    ``far_weight``: the ring's weight in the segmenter's own near/far ratio (DepthSegmenter.far_weight);
    ``hole_frac``: enclosed holes up to this share of the mask's area are filled (0: none)."""

    def __init__(self, skin_model: SkinModel | None = None, skin_ref: float = 0.05, smooth: float = 1.5,
                 far_share: float = 0.25, bias: float = 0.0, far_weight: float = 3.0, hole_frac: float = 0.2,
                 grow: int = 100, adaptive: bool = False, dark: float = 0.0,
                 core: int = 7, core_veto: float = 2.0, shift: bool = True,
                 trigger: float = 0.2, core_share: float = 0.3, hysteresis: float = 0.05):
        import cv2

        self.adaptive = bool(adaptive)
        self.skin_ref = float(skin_ref)
        sm = skin_model or SkinModel(image_weight=0.6 if adaptive else 0.0)
        self.skin_model = sm
        s, n = sm.generic_skin, sm.generic_non
        k = s.shape[0] // TB
        s = s.reshape(TB, k, TB, k).sum(axis=(1, 3))
        n = n.reshape(TB, k, TB, k).sum(axis=(1, 3))
        post = sm.prior * s / (sm.prior * s + (1 - sm.prior) * n + 1e-12)
        lo = np.clip(_logit(post) - _logit(skin_ref), -LOG_CLIP, LOG_CLIP).astype(np.float32)
        self.P = 8  # up to 8 table bins (32 chroma levels) of grey-world shift; the detector caps it at 10
        self._skin_pad = cv2.copyMakeBorder(lo, self.P, self.P, self.P, self.P, cv2.BORDER_REPLICATE)
        self.smooth = float(smooth)
        self.far_share = float(far_share)
        self.bias = float(bias)
        self.far_weight = float(far_weight)
        self.hole_frac = float(hole_frac)
        self.grow = int(grow)
        self.dark = float(dark)
        self.core = int(core)
        self.shift = bool(shift)
        self.trigger = float(trigger)
        self.core_share = float(core_share)
        self.core_veto = float(core_veto)
        self.hysteresis = float(hysteresis)
        self._key = None
        self._lut = None
        self._add = None   # the last table's "may grow" decisions (see table: hysteresis)
        self.last_shift = (0.0, 0.0)

    def reset(self) -> None:
        """Forget the last table (its hysteresis state): the next one is decided from its own histograms only."""
        self._key = self._lut = self._add = None

    # -- the colour table ----------------------------------------------------------------------------------------
    def _shifted(self, pad: np.ndarray, dcr: float, dcb: float) -> np.ndarray:
        """The TB x TB window of a table padded by ``P`` bins that raw chroma reads for a grey-world shift
        (dcr, dcb): raw chroma c reads the table at c - shift."""
        P = self.P
        sr = int(np.clip(round(dcr * TB / 256.0), -P, P))
        sb = int(np.clip(round(dcb * TB / 256.0), -P, P))
        return pad[P - sr:P - sr + TB, P - sb:P - sb + TB]

    def skin_table(self, dcr: float = 0.0, dcb: float = 0.0) -> np.ndarray:
        """The skin model's log odds (TB x TB, raw Cr rows x Cb columns) for a frame whose grey-world shift is
        (dcr, dcb): raw chroma c reads the model at c - shift."""
        return self._shifted(self._skin_pad, dcr, dcb)

    def image_skin_table(self, image, dcr: float, dcb: float) -> np.ndarray:
        """The skin log odds as the detector computes them for this frame (its non-skin likelihood mixed with the
        frame's own chroma histogram: a colour that fills the picture is less likely skin), from a 1/8 grid."""
        import cv2

        sub = np.ascontiguousarray(image[::8, ::8])
        ycc = cv2.cvtColor(sub, cv2.COLOR_BGR2YCrCb)
        if dcr or dcb:
            ycc = cv2.subtract(ycc, (0.0, dcr, dcb, 0.0))
        t = self.skin_model.posterior_table(ycc.repeat(2, 0).repeat(2, 1)) / 255.0   # over shifted chroma
        k = t.shape[0] // TB
        t = t.reshape(TB, k, TB, k).mean(axis=(1, 3))
        lo = np.clip(_logit(t) - _logit(self.skin_ref), -LOG_CLIP, LOG_CLIP).astype(np.float32)
        P = self.P
        return self._shifted(cv2.copyMakeBorder(lo, P, P, P, P, cv2.BORDER_REPLICATE), dcr, dcb)

    def table(self, hist, image=None) -> np.ndarray:
        """The 0/255 lookup table (TB x TB float32, raw Cr rows x Cb columns) for the segmenter's histograms
        ``hist`` = [near core, far, ring] (32x32, normalised) and the frame ``image`` (BGR: its grey-world shift).
        Cached while ``hist`` is the same list of the same arrays."""
        import cv2

        if self._key is not None and self._key[0] is hist and all(a is b for a, b in zip(self._key[1], hist)):
            return self._lut
        dcr = dcb = 0.0
        if self.shift and image is not None and image.ndim == 3 and image.shape[2] == 3 and image.size:
            dcr, dcb = frame_shift(image)
        self.last_shift = (dcr, dcb)
        h0, h1, h2 = (np.asarray(h, np.float32) for h in hist)
        # the segmenter's own decision: P(near | colour) >= 1/2 against the far region and (weighted) the ring
        base = h0 >= h0 + h1 + self.far_weight * h2 + 1e-6 - h0  # h0 >= h1 + w h2  <=>  ratio >= 0.5
        # near core against the local background, smoothed (neighbouring chroma bins count)
        if self.smooth > 0:
            h0, h1, h2 = (cv2.GaussianBlur(h, (0, 0), self.smooth, borderType=cv2.BORDER_CONSTANT)
                          for h in (h0, h1, h2))
        eps = 1e-3 / h0.size
        bg = (1 - self.far_share) * h2 / max(float(h2.sum()), 1e-12) + self.far_share * h1 / max(float(h1.sum()), 1e-12)
        lo = np.log((h0 / max(float(h0.sum()), 1e-12) + eps) / (bg + eps)) + self.bias
        up = lambda a: cv2.resize(a.astype(np.float32), (TB, TB), interpolation=cv2.INTER_NEAREST)  # noqa: E731
        if self.adaptive and image is not None:
            skin = self.image_skin_table(image, dcr, dcb)
        else:
            skin = self.skin_table(dcr, dcb)
        lo = up(lo)
        if self.hysteresis > 0 and self._add is not None:
            # hysteresis: a chroma bin changes its growth decision only when its near-vs-background log odds cross
            # 0 by more than ``hysteresis``. A hand before a wall or door of its own colour has bins whose odds are
            # ~0 (the colour tells nothing); without it frame-to-frame noise flipped them (static55, a hand before a
            # pink door: log odds +0.0004 -> -0.008 on 1000 of its 3000 pixels; the mask lost a third, 7 of 30 frames
            # without a pose)
            lo = np.where(self._add, lo + self.hysteresis, lo - self.hysteresis)
        add = lo > 0
        self._add = add
        add = add & (skin > 0)
        # 255: the segmenter's own near colour; 128: a skin colour that may only grow from it
        # 64: not skin by the model, but not clearly anything else either: kept only in the depth core (below)
        self._lut = np.where(up(base.astype(np.float32)) > 0, 255.0,
                             np.where(add, 128.0, np.where(skin > -self.core_veto, 64.0, 0.0))).astype(np.float32)
        self._key = (hist, tuple(hist))
        return self._lut

    # -- the mask ------------------------------------------------------------------------------------------------
    def mask(self, small: np.ndarray, gate: np.ndarray, hist, image=None) -> np.ndarray:
        """0/255 hand mask of ``small`` (BGR at work resolution, e.g. the gate's box) inside ``gate`` (non-zero =
        within reach); ``hist``/``image`` as for :meth:`table`."""
        import cv2

        lut = self.table(hist, image)
        ycc = cv2.cvtColor(small, cv2.COLOR_BGR2YCrCb)
        bp = cv2.calcBackProject([ycc], [1, 2], lut, [0, 256, 0, 256], 1)
        g = gate if gate.dtype == np.uint8 else gate.astype(np.uint8)
        inside = cv2.compare(g, 0, cv2.CMP_GT)
        m = cv2.bitwise_and(cv2.compare(bp, 200, cv2.CMP_GT), inside)
        k3 = np.ones((3, 3), np.uint8)
        base = m
        n_base = np.count_nonzero(base)
        may = cv2.bitwise_and(cv2.compare(bp, 100, cv2.CMP_GT), inside)
        n_may = np.count_nonzero(may)
        if self.trigger > 0 and n_may < (1.0 + self.trigger) * n_base and \
                n_base >= self.core_share * np.count_nonzero(inside):
            # the ratio's mask is whole: no growth can reach the trigger, nor can colour have lost the core (a part
            # of the gate). Exactly what the steps below would decide, at a fraction of the cost
            return cv2.morphologyEx(base, cv2.MORPH_CLOSE, k3)
        core = None
        if self.core > 0:  # deep inside the depth gate (beyond block matching's fattening): depth is reliable
            r = int(self.core)
            disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
            core = cv2.erode(inside, disc)
            core = cv2.bitwise_and(core,
                                   cv2.compare(bp, 32, cv2.CMP_GT))  # ... unless the colour is clearly not skin
        n_core = 0 if core is None else np.count_nonzero(core)
        if self.trigger > 0 and n_may < (1.0 + self.trigger) * n_base and n_base >= self.core_share * n_core:
            return cv2.morphologyEx(base, cv2.MORPH_CLOSE, k3)
        if self.grow > 0:  # skin colours join the mask where they touch it (geodesically, up to `grow` px)
            if self.dark > 0 and m.any():  # not much darker than the hand itself (the background between fingers)
                y = ycc[..., 0]
                ymed = _median_u8(y[m > 0])
                may = cv2.bitwise_or(cv2.bitwise_and(may, cv2.compare(y, self.dark * ymed, cv2.CMP_GE)), m)
            if self.grow >= 50:  # unbounded: the 8-connected pieces of the allowed colours that hold base pixels
                n, lab = cv2.connectedComponents(may, connectivity=8)
                if n > 1:
                    keep = np.zeros(n, np.uint8)
                    keep[np.unique(lab[base > 0])] = 255
                    keep[0] = 0
                    m = keep[lab]
            else:
                for _ in range(self.grow):
                    m2 = cv2.bitwise_and(cv2.dilate(m, k3), may)
                    if np.array_equal(m2, m):
                        break
                    m = m2
        colour_lost = n_core > 0 and n_base + np.count_nonzero(cv2.bitwise_and(m, core)) < self.core_share * n_core
        if self.trigger > 0 and np.count_nonzero(m) < (1.0 + self.trigger) * n_base and not colour_lost:
            # the colours added nothing much: the segmenter's own mask was whole (renders, a hand unlike its
            # background); keep it exactly, so that thin gaps (between fingers, between touching hands) stay open
            return cv2.morphologyEx(base, cv2.MORPH_CLOSE, k3)
        if colour_lost:
            # colour finds (almost) nothing where depth sees a large near thing: a hand in front of a wall of its
            # own colour. The depth core is the hand (its fattened rim, where background may be, is left out)
            m = cv2.bitwise_or(m, core)
        m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
        return fill_holes(m, self.hole_frac) if self.hole_frac > 0 else m


def _median_u8(v: np.ndarray) -> float:
    """np.median of a uint8 vector from its 256-bin histogram (the mean of the two middle values when even)."""
    cum = np.cumsum(np.bincount(v, minlength=256))
    n = int(cum[-1])
    lo = int(np.searchsorted(cum, (n - 1) // 2, side="right"))
    hi = int(np.searchsorted(cum, n // 2, side="right"))
    return 0.5 * (lo + hi)


def frame_shift(image: np.ndarray) -> tuple[float, float]:
    """The grey-world chroma shift (dCr, dCb) of a BGR frame by :func:`perception.skin.grey_shift` itself, on a
    1/16 grid (grey_shift samples every 4th pixel of the 1/4 grid given it; ~1200 pixels at 640x480). Only those
    pixels are converted (colour conversion is per pixel: the same values as converting the whole 1/4 grid; the
    1/4 grid's other pixels, which grey_shift does not read, stay 0): ~0.1 ms instead of ~0.3."""
    import cv2

    h, w = image.shape[:2]
    sub = cv2.cvtColor(np.ascontiguousarray(image[::16, ::16]), cv2.COLOR_BGR2YCrCb)
    grid = np.zeros(((h + 3) // 4, (w + 3) // 4, 3), sub.dtype)
    grid[::4, ::4] = sub
    return grey_shift(grid)


def _holes(m: np.ndarray) -> np.ndarray:
    """bool: the background pixels of ``m`` that the mask encloses (not 4-connected to the border)."""
    import cv2

    H, W = m.shape
    ff = np.zeros((H + 2, W + 2), np.uint8)  # padded: the border row/column is outside, connected all round
    ff[1:-1, 1:-1] = m > 0
    cv2.floodFill(ff, np.zeros((H + 4, W + 4), np.uint8), (0, 0), 2, flags=4)
    return ff[1:-1, 1:-1] == 0


def hole_area(m: np.ndarray) -> int:
    """Pixels of the holes that the mask ``m`` encloses."""
    return int(np.count_nonzero(_holes(m))) if m.shape[0] >= 3 and m.shape[1] >= 3 else 0


def fill_holes(m: np.ndarray, max_frac: float = 0.3) -> np.ndarray:
    """Fill the background regions of a 0/255 mask that the mask encloses (not reachable from the border, 4-connected)
    and that are at most ``max_frac`` of the mask's area each."""
    import cv2

    H, W = m.shape
    if H < 3 or W < 3:
        return m
    holes = _holes(m)
    n_h = int(np.count_nonzero(holes))
    if n_h == 0:
        return m
    limit = max_frac * float(np.count_nonzero(m))
    out = m.copy()
    if n_h <= limit:  # all holes together are small enough: each one is
        out[holes] = 255
        return out
    n, lab, st, _ = cv2.connectedComponentsWithStats(holes.astype(np.uint8), connectivity=4)
    small = st[:, cv2.CC_STAT_AREA] <= limit
    small[0] = False
    if small.any():
        out[small[lab]] = 255
    return out
