"""Skin-colour models and segmentation.

The model is Bayesian in chroma: P(skin | Cr, Cb) from a skin likelihood S and a non-skin likelihood N, both 2-D
histograms over (Cr, Cb) of YCrCb (128x128 bins, i.e. 2 levels per bin).

* Lighting: chroma is taken relative to the image's own grey point (grey-world, the shift capped at
  ``MAX_SHIFT`` so that a close-up full of skin is not "corrected" into grey). The bundled histograms were learnt
  in the same shifted space (``tools/train_skin_model.py``).
* Under-exposure (a bright window or lamp set the camera's exposure, mean luminance below ``EXPOSURE_BELOW``): the
  picture's exposure is normalised first (:func:`exposed_ycc`: tone curve on Y, a dark pixel's chroma scaled up to
  what it would be at luminance ~120, after a light chroma denoise); well-exposed pictures are left as they were.
* S = generic learnt skin histogram (blended with a broad literature prior when it was trained), optionally mixed
  with a *person* histogram learnt from the detected face or from the palm disc of tracked hands (HandyAR-style
  re-learning, exponential forgetting across a sequence).
* N = the bundled non-skin histogram (with a flat share ``NONSKIN_FLOOR``: a colour the training photos rarely
  showed as background - a pink shirt, wood - is not thereby near-certain skin) mixed with *this image's* own
  colour histogram: colours that fill much of the picture (walls, doors) are made less likely to be skin, colours
  that are skin-like and rare (the hand) stand out. With ``image_border`` > 0 (the detector's border look) the
  picture's own colours are read along its border only (:func:`border_band`): the room runs along the border, a hand
  crosses it over a short stretch, so a close hand's own colour is no longer counted as the room's.
"""

from __future__ import annotations

import math
import os
from functools import lru_cache

import cv2
import numpy as np

BINS = 128
MAX_SHIFT = 10.0
MAX_ODDS_DROP = 8.0
NEUTRAL = 0     # > 0: only pixels with |Cr-128|+|Cb-128| below this vote for the grey-world shift
DOMINANT = 0.25  # share of the picture within +-8 chroma levels above which a colour is "the wall"
NONSKIN_FLOOR = 0.2  # share of a flat distribution mixed into the non-skin likelihood: a colour the training photos
# never showed as background (a green sleeve, a blue shirt) is not thereby skin
DATA_DIR = os.path.join(os.path.dirname(__file__), "data")
MODEL_PATH = os.path.join(DATA_DIR, "skin_hist.npz")


def to_bgr8(image: np.ndarray) -> np.ndarray:
    """Any OpenCV image (gray/BGR/BGRA, 8/16-bit/float) -> contiguous uint8 BGR."""
    if image is None:
        raise ValueError("no image")
    img = np.asarray(image)
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    elif img.dtype in (np.float32, np.float64):
        mx = float(img.max()) if img.size else 1.0
        img = np.clip(img * (255.0 if mx <= 1.0 else 1.0), 0, 255).astype(np.uint8)
    elif img.dtype != np.uint8:
        img = np.clip(img, 0, 255).astype(np.uint8)
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    elif img.ndim == 3 and img.shape[2] == 1:
        img = cv2.cvtColor(img[:, :, 0], cv2.COLOR_GRAY2BGR)
    elif img.ndim == 3 and img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
    return np.ascontiguousarray(img)


def literature_prior(bins: int = BINS) -> np.ndarray:
    """Broad Gaussian skin prior (Chai & Ngan's box Cr 133-173, Cb 77-127 lies within ~2 sigma of its centre)."""
    c = (np.arange(bins) + 0.5) * 256 / bins
    cr, cb = np.meshgrid(c, c, indexing="ij")
    g = np.exp(-0.5 * (((cr - 148) / 12.0) ** 2 + ((cb - 112) / 12.0) ** 2))
    return (g / g.sum()).astype(np.float32)


@lru_cache(maxsize=4)
def load_model(path: str = MODEL_PATH) -> tuple:
    """(skin, nonskin) float32 BINSxBINS likelihoods; falls back to the literature prior and a flat non-skin."""
    if os.path.exists(path):
        d = np.load(path)
        s, n = d["skin"].astype(np.float32), d["nonskin"].astype(np.float32)
        if s.shape == (BINS, BINS):
            return s / s.sum(), n / n.sum()
    s = literature_prior()
    n = np.full((BINS, BINS), 1.0 / BINS ** 2, np.float32)
    return s, n


def _median_hist(h: np.ndarray) -> float:
    """``np.median`` of the integer values counted by the histogram ``h`` (bin i = value i): the middle value, or
    the mean of the two middle ones - the same number as np.median of the values themselves."""
    c = np.cumsum(h.astype(np.int64))
    n = int(c[-1])
    return 0.5 * (int(np.searchsorted(c, (n - 1) // 2, side="right")) + int(np.searchsorted(c, n // 2, side="right")))


def grey_shift(ycc: np.ndarray) -> tuple[float, float]:
    """Grey-world chroma shift (dCr, dCb) of an image, capped at MAX_SHIFT."""
    if NEUTRAL <= 0:
        # (the medians from histograms of the pixels that vote: the same values, without sorting)
        sub = np.ascontiguousarray(ycc[::4, ::4])
        keep = cv2.inRange(sub, (41, 0, 0), (244, 255, 255))   # 40 < Y < 245
        hcr = cv2.calcHist([sub], [1], keep, [256], [0, 256]).ravel()
        if float(hcr.sum()) < 16:
            return 0.0, 0.0
        cr = _median_hist(hcr) - 128.0
        cb = _median_hist(cv2.calcHist([sub], [2], keep, [256], [0, 256]).ravel()) - 128.0
        return float(min(max(cr, -MAX_SHIFT), MAX_SHIFT)), float(min(max(cb, -MAX_SHIFT), MAX_SHIFT))
    sub = ycc[::4, ::4].reshape(-1, 3)
    y = sub[:, 0]
    keep = (y > 40) & (y < 245)
    if NEUTRAL > 0:
        # only near-grey pixels vote: a saturated (or skin-coloured) wall says nothing about the light
        sat = np.abs(sub[:, 1].astype(np.int16) - 128) + np.abs(sub[:, 2].astype(np.int16) - 128)
        keep &= sat < NEUTRAL
        if keep.sum() < max(16, 0.05 * len(sub)):
            return 0.0, 0.0
    if keep.sum() < 16:
        return 0.0, 0.0
    cr = float(np.median(sub[keep, 1])) - 128.0
    cb = float(np.median(sub[keep, 2])) - 128.0
    return float(np.clip(cr, -MAX_SHIFT, MAX_SHIFT)), float(np.clip(cb, -MAX_SHIFT, MAX_SHIFT))


def _without_grey_shift(ycc: np.ndarray) -> np.ndarray:
    """``ycc`` with its grey-world chroma shift removed (still uint8, saturating)."""
    dcr, dcb = grey_shift(ycc)
    if dcr or dcb:
        ycc = cv2.subtract(ycc, (0.0, dcr, dcb, 0.0))
    return ycc


def shifted_ycc(bgr: np.ndarray) -> np.ndarray:
    """YCrCb with the grey-world chroma shift removed (still uint8, saturating)."""
    return _without_grey_shift(cv2.cvtColor(bgr, cv2.COLOR_BGR2YCrCb))


# Under-exposure (a window or lamp behind the hand set the camera's exposure): the hand's chroma (Cr-128, Cb-128)
# shrinks with its luminance and falls out of the skin histogram learnt at normal exposure. The exposure is
# normalised before the chroma model: a tone curve Y -> 255 (Y/255)^gamma brings the picture's mean luminance to
# EXPOSURE_TARGET, and each dark pixel's chroma is scaled by EXPOSURE_CHROMA_Y / Y (an exposure change scales all
# three channels alike), so that a dark hand gets back the chroma it would have at normal exposure while well-lit
# parts (the window, the lamp, a hand under a desk lamp) keep their chroma. Pictures whose mean luminance is at least
# EXPOSURE_BELOW are left exactly as they were (one mean over a sparse grid).
EXPOSURE_BELOW = 85.0    # mean Y (every 8th pixel) below which a picture counts as under-exposed (the 24 photos:
# 106-158, the two dark ones 56 and 62)
EXPOSURE_TARGET = 130.0  # mean Y the tone curve aims at (the training photos: mean Y 106-158)
EXPOSURE_MIN_GAMMA = 0.4  # strongest curve (mean Y ~33 and darker)
EXPOSURE_MAX_GAIN = 3.0  # at most this gain per pixel: the darkest pixels are mostly noise, and dark hair or wood
# lifted further takes on skin chroma (measured on the darkened photos: 5.0 found fewer hands and reported faces)
EXPOSURE_CHROMA_Y = 120.0  # a pixel's chroma is scaled by EXPOSURE_CHROMA_Y / Y (1 .. EXPOSURE_MAX_GAIN); measured on
# the darkened photos (2 seeds; found/count right of 44): the curve's own gain Y'/Y 43/36 gain 0.35, 33/20 backlit,
# 43/30 spotlit (base 44/34); 120: 43/39, 41/30, 44/38; 80 / 100 / 140 lower or a false hand on the real photos
EXPOSURE_BLUR = 5  # Gaussian kernel smoothing the chroma of an under-exposed picture before the gain (a few
# JPEG-quantised levels; measured on the darkened photos: 3 and 7 worse, 0 more false hands)


def exposure_gamma(ycc: np.ndarray, below: float = EXPOSURE_BELOW) -> float:
    """Tone-curve exponent for an under-exposed picture (1.0: mean luminance >= ``below``, leave it alone)."""
    sub = ycc[::8, ::8, 0]
    m = int(sub.sum()) / sub.size if sub.size else 255.0   # (the integer sum: np.mean's value, without its wrapper)
    if m >= below:
        return 1.0
    g = math.log(EXPOSURE_TARGET / 255.0) / math.log(max(m, 4.0) / 255.0)
    return float(min(1.0, max(EXPOSURE_MIN_GAMMA, g)))


@lru_cache(maxsize=32)
def _exposure_luts(gamma_q: int) -> tuple:
    gamma = gamma_q / 100.0
    y = np.arange(256, dtype=np.float32)
    yn = 255.0 * (np.maximum(y, 0.5) / 255.0) ** gamma
    gy = np.minimum(yn / np.maximum(y, 0.5), EXPOSURE_MAX_GAIN)
    y_lut = np.clip(y * gy + 0.5, 0, 255).astype(np.uint8)
    # the chroma gain lifts a pixel to EXPOSURE_CHROMA_Y, not along the curve: the skin histogram was learnt on
    # hands at luminance ~60-150 whose chroma does NOT grow with their luminance, so a well-lit hand in a dark room
    # must keep its chroma (gain 1 from EXPOSURE_CHROMA_Y up) while a dark one gets what it would have at ~120
    gain = np.clip(EXPOSURE_CHROMA_Y / np.maximum(y, 0.5), 1.0, EXPOSURE_MAX_GAIN)
    return y_lut, gain.astype(np.float32)


def normalise_exposure(ycc: np.ndarray, gamma: float | None = None) -> np.ndarray:
    """YCrCb (uint8) with the exposure of an under-exposed picture normalised (see EXPOSURE_BELOW); returns the
    input itself when the picture is well exposed."""
    if gamma is None:
        gamma = exposure_gamma(ycc)
    if gamma >= 0.995:
        return ycc
    y_lut, gain = _exposure_luts(int(round(gamma * 100)))
    y = ycc[..., 0]
    g = gain[y]
    out = np.empty_like(ycc)
    out[..., 0] = y_lut[y]
    for c in (1, 2):
        ch = ycc[..., c].astype(np.float32) - 128.0
        if EXPOSURE_BLUR > 1:
            ch = cv2.GaussianBlur(ch, (EXPOSURE_BLUR, EXPOSURE_BLUR), 0)
        out[..., c] = np.clip(ch * g + 128.5, 0, 255).astype(np.uint8)
    return out


def exposed_ycc(bgr: np.ndarray, below: float = EXPOSURE_BELOW) -> tuple:
    """(:func:`shifted_ycc` after :func:`normalise_exposure`, the tone-curve exponent). Identical to
    :func:`shifted_ycc` (exponent 1.0) on well-exposed pictures (mean luminance >= ``below``)."""
    ycc = cv2.cvtColor(bgr, cv2.COLOR_BGR2YCrCb)
    gamma = exposure_gamma(ycc, below)
    return _without_grey_shift(normalise_exposure(ycc, gamma)), gamma


def _exposed(ycc: np.ndarray) -> np.ndarray:
    """0/255 mask of the pixels neither too dark nor clipped (25 < Y < 250): the ones whose chroma counts."""
    return cv2.inRange(np.ascontiguousarray(ycc), (26, 0, 0), (249, 255, 255))


def chroma_hist(ycc: np.ndarray, mask: np.ndarray | None = None, bins: int = BINS) -> np.ndarray:
    if mask is None:
        ycc = np.ascontiguousarray(ycc)
        mask = _exposed(ycc)
    return cv2.calcHist([ycc], [1, 2], mask, [bins, bins], [0, 256, 0, 256])


def border_band(ycc: np.ndarray, share: float) -> np.ndarray:
    """0/255 mask of the pixels of ``ycc`` within ``share`` x its short side of its border, with 25 < Y < 250 (the
    pixels :func:`chroma_hist` counts by default)."""
    h, w = ycc.shape[:2]
    b = max(1, int(share * min(h, w)))
    m = _exposed(ycc)
    if 2 * b < h and 2 * b < w:
        m[b:h - b, b:w - b] = 0
    return m


class SkinModel:
    """Bayesian chroma skin model with person adaptation. ``probability(bgr)`` -> uint8 0..255 map."""

    def __init__(self, model_path: str = MODEL_PATH, prior: float = 0.12, image_weight: float = 0.6,
                 person_weight: float = 0.6, forget: float = 0.3, model: tuple | None = None,
                 image_border: float = 0.0):
        self.generic_skin, self.generic_non = model if model is not None else load_model(model_path)
        if NONSKIN_FLOOR > 0:
            n = self.generic_non
            self.generic_non = ((1 - NONSKIN_FLOOR) * n / n.sum() + NONSKIN_FLOOR / n.size).astype(np.float32)
        self.prior = prior
        self.image_weight = image_weight
        self.person_weight = person_weight
        self.forget = forget
        # > 0: the picture's own colours (the non-skin side) are read in a band of this share of its short side
        # along its border (:func:`border_band`; the detector's border look); 0: over the whole picture
        self.image_border = float(image_border)
        self.person: np.ndarray | None = None
        self._blur = (5, 5)

    def reset(self) -> None:
        self.person = None

    # -- adaptation ---------------------------------------------------------------------------------------------
    def learn_person(self, ycc: np.ndarray, mask: np.ndarray, weight: float | None = None) -> bool:
        """Update the person histogram from skin pixels ``mask`` (non-zero) of a shifted-YCrCb image."""
        mask = np.asarray(mask)
        mk = mask if mask.dtype == np.uint8 else (mask > 0).astype(np.uint8)
        # (on the box of the mask's pixels: nothing outside it is counted - a palm disc is a small part of the frame)
        bx, by, bw, bh = cv2.boundingRect(mk)
        if bw * bh < 30:   # (fewer than 30 pixels in the box: too few below, whatever they are)
            return False
        mk, yb = mk[by:by + bh, bx:bx + bw], ycc[by:by + bh, bx:bx + bw]
        m = cv2.bitwise_and(cv2.threshold(mk, 0, 255, cv2.THRESH_BINARY)[1],   # (255 where mask > 0)
                            cv2.inRange(yb, (31, 0, 0), (244, 255, 255)))
        if cv2.countNonZero(m) < 30:   # (m: 0/255, 255 where mask > 0 and 30 < Y < 245)
            return False
        h = chroma_hist(yb, m)
        h = cv2.GaussianBlur(h, self._blur, 1.2)
        h /= max(float(h.sum()), 1e-9)
        a = self.forget if weight is None else weight
        self.person = h if self.person is None else (1 - a) * self.person + a * h
        return True

    # -- inference ------------------------------------------------------------------------------------------------
    def posterior_table(self, ycc: np.ndarray, image_border: float | None = None) -> np.ndarray:
        """P(skin | Cr, Cb) x 255 (float32 table) for the picture ``ycc``; ``image_border``: as the attribute
        (None: the model's own)."""
        border = self.image_border if image_border is None else float(image_border)
        s = self.generic_skin
        if self.person is not None:
            s = (1 - self.person_weight) * s + self.person_weight * self.person
        n = self.generic_non
        if self.image_weight > 0:
            sub = ycc[::2, ::2]
            hi = chroma_hist(sub, border_band(sub, border)) if border > 0 else chroma_hist(sub)
            hi = cv2.GaussianBlur(hi, self._blur, 1.2)
            hi /= max(float(hi.sum()), 1e-9)
            # a colour common in this picture is less likely skin, but by at most MAX_ODDS_DROP: a hand that
            # fills much of the frame (or a flat synthetic colour) must not be argued away by its own pixels
            n_mix, n_cap = self._non_terms()
            mixed = n_mix + self.image_weight * hi
            capped = np.minimum(mixed, n_cap)
            if DOMINANT < 1.0:
                # ... unless the colour is the picture's dominant one: a wall or floor that fills a large share of
                # the frame within a few chroma levels is background however skin-like it is
                mass = cv2.boxFilter(hi, -1, (9, 9), normalize=False, borderType=cv2.BORDER_CONSTANT)
                n = np.where(mass > DOMINANT, mixed, capped)
            else:
                n = capped
        ps = self.prior * s
        post = ps / (ps + (1 - self.prior) * n + 1e-12)
        return (post * 255.0).astype(np.float32)

    def _non_terms(self) -> tuple:
        """((1 - image_weight) x N, MAX_ODDS_DROP x N) of the learnt non-skin likelihood N: per-picture constants,
        kept while N and the weight stay the same objects / value (the same arrays as computed per call)."""
        key = (self.generic_non, self.image_weight)
        c = getattr(self, "_non_cache", None)
        if c is None or c[0][0] is not key[0] or c[0][1] != key[1]:
            n = self.generic_non
            c = self._non_cache = (key, ((1 - self.image_weight) * n, MAX_ODDS_DROP * n))
        return c[1]

    def generic_probability(self, ycc: np.ndarray) -> np.ndarray:
        """Like :meth:`probability` of ``ycc`` but without this picture's own colours in the non-skin side (the
        learnt skin / person and non-skin histograms only): for pixels another model already took the background
        out of (:func:`uniform_wall`)."""
        s = self.generic_skin
        if self.person is not None:
            s = (1 - self.person_weight) * s + self.person_weight * self.person
        ps = self.prior * s
        return _back_project(ycc, (ps / (ps + (1 - self.prior) * self.generic_non + 1e-12) * 255.0).astype(np.float32))

    def probability(self, bgr: np.ndarray, ycc: np.ndarray | None = None,
                    image_border: float | None = None) -> np.ndarray:
        if ycc is None:
            ycc = shifted_ycc(bgr)
        table = self.posterior_table(ycc, image_border)
        return _back_project(ycc, table)


# A uniform wall, door or floor whose colour is a skin colour (beige, peach, orange, wood): the chroma model above
# cannot tell it from the hand (a few chroma levels apart, below the histograms' resolution, and the grey-world shift
# turns a skin-coloured picture's skin into grey). :func:`uniform_wall` models the picture's dominant uniform regions
# finely instead: a (Y, Cr, Cb) Gaussian of the smoothed pixels around the densest chroma (1-level resolution), and
# the pixels within WALL_SIGMA of it are the wall - the hand differs from it by its shading and by a few chroma
# levels, which at the wall's own spread (~1-2 levels once smoothed) are several standard deviations (measured on
# synthetic skin-coloured walls: hand pixels' median squared distance 87-205, the wall's < 9). Then the same for a
# floor or a door in what is left, and the seams between regions (mixed colours) are wall too.
WALL_SHARE = 0.3   # share of the picture the densest chroma (within WALL_RADIUS) must fill to count as a wall
WALL_SHARE_NEXT = 0.08  # the same for a further uniform region (a floor, a door) once the first is taken out
WALL_REGIONS = 3   # at most this many uniform regions
WALL_BORDER = 0.15  # share of the picture's border pixels a uniform region must hold (a wall or floor runs along the
# border; an arm crosses it over a short stretch, a hand or a face not at all)
WALL_RADIUS = 4.0  # chroma levels around the densest smoothed chroma that seed a region's Gaussian
WALL_SIGMA = 3.0   # Mahalanobis radius of a region's (Y, Cr, Cb) Gaussian: pixels within it are wall
WALL_SMOOTH = 5    # box filter (work-resolution px) on the channels before the fit (chroma noise, JPEG blocks)
WALL_SEAM = 11     # px (work resolution): pixels within this disc of two uniform regions are their seam
WALL_FLOOR = (4.0, 0.25, 0.25)  # variance floor (Y, Cr, Cb) of a region's Gaussian (a flat rendered or clipped wall)


def _back_project(ycc: np.ndarray, table: np.ndarray) -> np.ndarray:
    """The (Cr, Cb) table's values at each pixel of ``ycc``; none in black or blown-out pixels (Y < 25 or
    Y > 252), which carry no chroma."""
    p = cv2.calcBackProject([ycc], [1, 2], table, [0, 256, 0, 256], 1)
    return cv2.bitwise_and(p, cv2.inRange(ycc, (25, 0, 0), (252, 255, 255)))


@lru_cache(maxsize=16)
def _chroma_disc(cr: int, cb: int) -> np.ndarray:
    """256x256 float32 table (Cr rows, Cb columns): 1 within WALL_RADIUS chroma levels of (cr, cb)."""
    c = np.arange(256, dtype=np.int32)
    return (((c[:, None] - cr) ** 2 + (c[None, :] - cb) ** 2) <= WALL_RADIUS ** 2).astype(np.float32)


def on_border(m: np.ndarray) -> int:
    """Non-zero pixels of ``m`` (a single-channel uint8 mask) on the picture's border."""
    return int(cv2.countNonZero(m[0]) + cv2.countNonZero(m[-1]) + cv2.countNonZero(m[1:-1, 0])
               + cv2.countNonZero(m[1:-1, -1]))


def uniform_wall(ycc: np.ndarray, share: float = WALL_SHARE) -> tuple | None:
    """(wall mask uint8 0/255, share of the picture, [(mean, covariance), ...]) of the picture's dominant uniform
    regions (a wall, then a floor or a door), or None when no single colour fills at least ``share`` of it along its
    border. ``ycc``: YCrCb uint8 (no grey-world shift needed: the fit is relative to the picture itself)."""
    h, w = ycc.shape[:2]
    n = h * w
    if h < 3 or w < 3:
        return None
    sm = cv2.blur(ycc, (WALL_SMOOTH, WALL_SMOOTH)) if WALL_SMOOTH > 1 else np.ascontiguousarray(ycc)
    smf = sm.astype(np.float32)
    n_border = 2 * (h + w) - 4
    floor = np.diag(np.asarray(WALL_FLOOR, np.float64))
    wall = np.zeros((h, w), np.uint8)
    models, masks = [], []
    for k in range(WALL_REGIONS):
        free = None if k == 0 else cv2.bitwise_not(wall)
        hist = cv2.GaussianBlur(cv2.calcHist([sm], [1, 2], free, [256, 256], [0, 256, 0, 256]), (0, 0), 1.0)
        _, _, _, (pb, pr) = cv2.minMaxLoc(hist)   # (x = Cb, y = Cr)
        sel = cv2.calcBackProject([sm], [1, 2], _chroma_disc(pr, pb), [0, 256, 0, 256], 255)   # 255: in the disc
        if free is not None:
            sel = cv2.bitwise_and(sel, free)
        need = share if k == 0 else WALL_SHARE_NEXT
        if cv2.countNonZero(sel) < need * n or on_border(sel) < WALL_BORDER * n_border:
            break
        region = None
        for _ in range(2):
            xs = smf[sel > 0]
            if len(xs) < 16:
                region = None
                break
            cov, mu = cv2.calcCovarMatrix(xs, None, cv2.COVAR_NORMAL | cv2.COVAR_ROWS | cv2.COVAR_SCALE, cv2.CV_64F)
            mu = mu.ravel()
            cov = cov + floor
            # squared Mahalanobis distance = |L^T (x - mu)|^2 with inv(cov) = L L^T: one 3x4 transform per pixel
            lt = np.linalg.cholesky(np.linalg.inv(cov)).T
            z = cv2.transform(smf, np.hstack([lt, -(lt @ mu)[:, None]]).astype(np.float32))
            d2 = cv2.transform(cv2.multiply(z, z), np.ones((1, 3), np.float32))
            sel = region = cv2.compare(d2, WALL_SIGMA ** 2, cv2.CMP_LT)
            if free is not None:
                sel = region = cv2.bitwise_and(region, free)
        if region is None or cv2.countNonZero(region) < need * n:
            break
        wall = cv2.bitwise_or(wall, region)
        models.append((mu, cov))
        masks.append(region)
    if not models:
        return None
    frac = cv2.countNonZero(wall) / float(n)
    out = wall
    if len(masks) > 1 and WALL_SEAM > 0:
        # the seam between two uniform regions (a wall meeting the floor): its pixels mix the two colours - often a
        # skin colour (beige over olive) in a line that would join a hand to the frame's sides; a pixel near two
        # regions belongs to the seam, not to a hand (a hand next to one region only keeps its border)
        kk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (WALL_SEAM, WALL_SEAM))
        near = sum((cv2.dilate(m, kk) > 0).astype(np.uint8) for m in masks)
        out = wall.copy()
        out[near >= 2] = 255
    return out, frac, models
