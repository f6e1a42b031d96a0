"""Hand masks inside the depth gate on real skin (bpy-free).

The depth-gated segmenter (:class:`~blender_handar.depthseg.DepthSegmenter`) learns per frame which chroma is
near (the hands) and which is far (the room) from a few hundred pixels of a 1/4-resolution disparity map. Real skin
spreads over more chroma than those pixels cover, and a skin-coloured room (a beige wall, the face behind the
hand) puts the hand's own colours into the "far" histogram: the back-projected near/far ratio then leaves the hand
full of holes. Inside the gate, though, colour has only one job left: telling the hand from the background the
matcher smeared into the gate around it (and from near things that are not skin, a sleeve). :class:`HandMasker`
does that job by fusing, in log-odds per chroma bin (one lookup table, one back-projection):

* hand vs local background: the near core's chroma histogram (smoothed, mixed with the generic skin model so that
  colours the few near pixels missed are covered) against the ring of background right around the near region,
  with the whole far region at a small weight (a far colour is not near, but depth already excludes the far room);
* skin vs not skin: the detector's learnt skin model (:class:`~blender_handar.perception.skin.SkinModel`, generic
  part, in the frame's grey-world-shifted chroma) — sleeves, shirts and a dark background drop out even when near;

then cleans the mask at the detector's work resolution on the gate's box only: a closing, enclosed holes filled
(a palm's specular highlight or shadow is not a hole in the hand), specks removed.
"""

from __future__ import annotations

import numpy as np

from .perception.skin import BINS, SkinModel, grey_shift

LOG_CLIP = 4.0        # each evidence term is clipped to +-this (natural log odds)


def _logit(p, eps: float = 1e-4):
    p = np.clip(p, eps, 1.0 - eps)
    return np.log(p / (1.0 - p))


class HandMasker:
    """Hand mask inside a depth gate from a fused colour table (see the module docstring).

    ``skin_weight``: weight of the generic skin model's log odds; ``skin_ref``: the skin posterior counted as
    neutral (the detector's seed threshold 60/255 ~ 0.24); ``generic_mix``: share of the generic skin likelihood
    mixed into the per-frame near histogram; ``far_share``: share of the far region in the background likelihood
    (the rest is the ring around the near region); ``bias``: log odds added (> 0 favours the hand inside the gate);
    ``hole_frac``: enclosed holes up to this share of their blob's area are filled."""

    def __init__(self, skin_model: SkinModel | None = None, skin_weight: float = 1.0, skin_ref: float = 0.24,
                 generic_mix: float = 0.0, far_share: float = 0.25, bias: float = 0.0, smooth: float = 1.5,
                 hole_frac: float = 0.3, min_speck: int = 6, skin_cap: float = LOG_CLIP, fill: bool = True):
        import cv2

        sm = skin_model or SkinModel(image_weight=0.0)
        s, n = sm.generic_skin, sm.generic_non
        post = sm.prior * s / (sm.prior * s + (1 - sm.prior) * n + 1e-12)
        self._skin_lo = np.clip(skin_weight * (_logit(post) - _logit(skin_ref)), -LOG_CLIP, skin_cap
                                ).astype(np.float32)   # shifted chroma, BINS x BINS
        s = cv2.GaussianBlur(s.astype(np.float32), (0, 0), 1.0)
        self._skin_like = (s / max(float(s.sum()), 1e-12)).astype(np.float32)
        self.generic_mix = float(generic_mix)
        self.far_share = float(far_share)
        self.bias = float(bias)
        self.smooth = float(smooth)
        self.hole_frac = float(hole_frac)
        self.min_speck = int(min_speck)
        self.fill = bool(fill)
        self.far_weight = 3.0   # the segmenter's ring weight in its own near/far ratio (DepthSegmenter.far_weight)
        self._key = None
        self._table = None
        self.last_shift = (0.0, 0.0)

    # -- the colour table ----------------------------------------------------------------------------------------
    @staticmethod
    def _shifted(table: np.ndarray, dcr: float, dcb: float) -> np.ndarray:
        """A table over SHIFTED chroma (cr - dcr, cb - dcb) read at raw chroma: translate by the shift in bins."""
        import cv2

        if not dcr and not dcb:
            return table
        per_bin = 256.0 / table.shape[0]
        M = np.float32([[1, 0, dcb / per_bin], [0, 1, dcr / per_bin]])  # rows = Cr, columns = Cb
        return cv2.warpAffine(table, M, (table.shape[1], table.shape[0]), flags=cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_REPLICATE)

    def _fine(self, h: np.ndarray) -> np.ndarray:
        """A coarse (e.g. 32x32) normalised chroma histogram -> a smoothed BINS x BINS density."""
        import cv2

        f = cv2.resize(h.astype(np.float32), (BINS, BINS), interpolation=cv2.INTER_LINEAR)
        if self.smooth > 0:
            sig = self.smooth * BINS / h.shape[0]
            f = cv2.GaussianBlur(f, (0, 0), sig)
        return f / max(float(f.sum()), 1e-12)

    def table(self, hist, image=None) -> np.ndarray:
        """The fused log-odds table (BINS x BINS, raw Cr rows x Cb columns) for the segmenter's histograms
        ``hist`` = [near core, far, ring] (coarse, normalised; the same list object between full passes) and the
        frame (``image``: BGR, for the grey-world shift of the generic skin model). Cached per ``hist``."""
        import cv2

        if self._key is not None and self._key[0] is hist and all(a is b for a, b in zip(self._key[1], hist)):
            return self._table
        dcr = dcb = 0.0
        if image is not None:
            sub = np.ascontiguousarray(image[::4, ::4])
            dcr, dcb = grey_shift(cv2.cvtColor(sub, cv2.COLOR_BGR2YCrCb)[::1, ::1]) if sub.size else (0.0, 0.0)
        self.last_shift = (dcr, dcb)
        skin_lo = self._shifted(self._skin_lo, dcr, dcb)
        skin_like = self._shifted(self._skin_like, dcr, dcb)
        near, far, ring = (self._fine(h) for h in hist)
        hand = (1 - self.generic_mix) * near + self.generic_mix * skin_like
        bg = (1 - self.far_share) * ring + self.far_share * far
        flat = 1.0 / (BINS * BINS)
        lo = np.clip(np.log((hand + 1e-3 * flat) / (bg + 1e-3 * flat)), -LOG_CLIP, LOG_CLIP)
        # added colours: skin by the learnt model AND not clearly the local background
        add = np.minimum(skin_lo, lo + self.bias)
        # the segmenter's own near/far ratio (what it used before this module: P(near) >= 0.5), kept as it is
        h0, h1, h2 = hist
        ratio = h0 / (h0 + h1 + self.far_weight * h2 + 1e-6)
        base = cv2.resize(np.clip(_logit(ratio), -LOG_CLIP, LOG_CLIP).astype(np.float32), (BINS, BINS),
                          interpolation=cv2.INTER_NEAREST)
        self._table = np.maximum(base, add).astype(np.float32)
        self._key = (hist, tuple(hist))
        return self._table

    # -- the mask ------------------------------------------------------------------------------------------------
    def mask(self, small: np.ndarray, gate: np.ndarray, hist, image=None) -> np.ndarray:
        """0/255 hand mask of ``small`` (BGR at work resolution, e.g. the gate's box) inside ``gate`` (non-zero =
        within reach)."""
        import cv2

        t = self.table(hist, image)
        lut = np.clip(128.0 + 16.0 * t, 0, 255).astype(np.float32)
        ycc = cv2.cvtColor(small, cv2.COLOR_BGR2YCrCb)
        bp = cv2.calcBackProject([ycc], [1, 2], lut, [0, 256, 0, 256], 1)
        m = ((bp > 128) & (gate > 0)).astype(np.uint8)
        y = ycc[..., 0]
        m[(y < 20)] = 0
        m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
        return clean(m, self.hole_frac if self.fill else 0.0, self.min_speck) * 255


def clean(m01: np.ndarray, hole_frac: float = 0.3, min_speck: int = 6) -> np.ndarray:
    """Fill enclosed holes up to ``hole_frac`` of the area of the blob around them; drop blobs under
    ``min_speck`` pixels. 0/1 in, 0/1 out."""
    import cv2

    if not m01.any():
        return m01
    inv = (m01 == 0).astype(np.uint8)
    n, lab, st, _ = cv2.connectedComponentsWithStats(inv, connectivity=4)
    if n > 2:
        H, W = m01.shape
        x, y, w, h, a = (st[:, i] for i in range(5))
        border = (x == 0) | (y == 0) | (x + w == W) | (y + h == H)
        # the blob around a hole: approximate by the skin pixels in the hole's box grown by its size
        total = int(m01.sum())
        fill = ~border & (a <= hole_frac * total)
        fill[0] = False
        if fill.any():
            m01 = m01 | fill[lab].astype(np.uint8)
    if min_speck > 0:
        n, lab, st, _ = cv2.connectedComponentsWithStats(m01, connectivity=8)
        if n > 2:
            keep = st[:, cv2.CC_STAT_AREA] >= min_speck
            keep[0] = False
            m01 = keep[lab].astype(np.uint8)
    return m01
