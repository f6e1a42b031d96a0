"""HandDetector: skin segmentation -> candidate blobs -> hand-shape scoring -> features -> posture.

Everything runs on a copy reduced to ``work_width`` pixels wide (LUT back-projection, morphology, distance
transforms) and results are mapped back to the caller's resolution.

When the first look is unsure (some hand's posture confidence below ``RELEARN_BELOW``), the picture's own colours
are re-learnt from the hands found (HandyAR-style, within one image): a (Y, Cr, Cb) histogram of the hand blobs
against everything away from them re-segments the hands (two passes), and the result replaces the first look only
when it is still the same hands (>= 60 % of their pixels kept, at most 2.5x the area, every palm within a palm
radius of a first-look palm). A confident first look is kept as it is (measured: re-learning every picture loses
real photos whose thin fingers carry mixed colours at work resolution).

When no look found a hand, a wall of skin colour may have hidden it (a beige or peach wall, a wooden door: the
chroma model suppresses the picture's dominant colour, and with it a hand a few chroma levels away; the grey-world
shift of a skin-coloured picture turns the hand grey). The wall look (:meth:`HandDetector._wall_look`) models the
picture's uniform regions finely in (Y, Cr, Cb) (:func:`.skin.uniform_wall`), takes them out, and segments the rest
by the learnt chroma model on the picture's own chroma. It runs only when nothing was found (never on the 24 real
photos, which keep their first look and their speed).

When the first look is unsure (its first hand's posture confidence below ``BORDER_BELOW``) or empty, the border look
(:meth:`HandDetector._border_look`) segments the picture again with the room's colours (the non-skin side of the
chroma model) read in a band along the picture's border (:func:`.skin.border_band`, ``IMAGE_BORDER`` of the short
side) instead of over the whole picture. Physical ground: the room surrounds the hands and runs along the border,
while a hand (or a forearm) crosses the border over a short stretch only; a close hand, or a hand beside furniture
of its own colour, makes its colour common in the whole picture, and the whole-picture model suppresses it with the
furniture. Measured on the synthetic postures renders (pixels of the hands with skin probability >= 60 at work
resolution, 72 scenes of seeds 3/5/7): 0.30 -> 0.41, background pixels over the threshold per hand pixel unchanged
(mean 0.37). Used for every picture it lost two fists of the 24 real photos (a whole bare forearm became skin and
the palm circle went to the elbow) and added two false hands, so it is a second look only. Its hands replace the
first look's when the first of them scores higher (score x posture confidence) and is not the same hand (its
contour does not hold the first look's palm centre: the same hand re-read keeps the first look's reading - a real
fist at posture confidence 0.45 was re-read as one finger at 0.9). Measured (``tools/bench_perception.py --only
synth``, count / postures / false hands): seed 5 35.0 -> 36.7 %, 40.0 -> 43.6 %, 17 -> 20; seed 3 24.2 -> 26.7 %,
22.0 -> 32.0 %, 61 -> 54; seed 7 30.0 -> 30.8 %, 34.5 % =, 31 -> 34; held-out seed 11 20.0 % =, 36.4 -> 40.0 %,
70 -> 66; the 24 real photos, their leave-one-out run and the darkened photos unchanged (not on under-exposed
pictures: there it lost 3 of 44 spotlit counts). With BORDER_GROW (a piece of the same hand grown): seeds 3 / 7
count 27.5 / 31.7 %, false 54 / 33; seed 5 false 19. Over seeds 3/5/7/11 (480 hands, /tmp/s10/bytone.py): found
65.0 -> 67.9 %, count 27.3 -> 29.0 %, false hands 179 -> 172 (textured 21 -> 16, cluttered 69 -> 65, room 33 -> 35).
Where it replaced the first look (seeds 3/5/7, 119 runs): 12 first looks empty, 12 another hand, 8 a grown piece.
Cost: it runs on 6 of the 24 real photos (their first hand unsure) and replaces none there, +2-6 ms on those
(tools/bench_perception.py --only speed, interleaved with its base: median detect 4.2-4.6 vs 4.3-5.9 ms, within the
host's noise; 90th percentile 12.6-13.7 vs 9.2-10.9 ms). BORDER_LOOK = False turns it off.
"""

from __future__ import annotations

import math
import time

import cv2
import numpy as np

from . import posture as _posture
from .faces import cut_faces, detect_faces, on_face
from .features import Hand, _label_groups, _label_max, analyse_mask, cc_stats
from .skin import (EXPOSURE_BELOW, SkinModel, exposed_ycc, normalise_exposure, on_border, shifted_ycc, to_bgr8,
                   uniform_wall)


FLAT_SHADE = 10.0  # grey-level spread (10th-90th percentile) below which a blob is flat paint, not shaded skin
FALLBACK_RATIO = 0.6  # no hand found: look again with the seed threshold x this, for hand-SHAPED blobs only
FINGER_BRIDGE = 1.0   # x a blob's inscribed radius: a finger-thin part joining two hand-sized pieces is cut
RELEARN = 2       # passes of per-image colour re-learning from an unsure first look's hands (0: off)
DARK_MAX_HANDS = 1  # an under-exposed picture (skin.EXPOSURE_BELOW) reports at most this many hands: its mask is
# noisier, and the second blobs it offers were shirts, forearms and faces (measured with 2: false hands 0 -> 1 on the
# real photos, 1 -> 2 / 1 -> 2 / 0 -> 1 on the 44 gain / backlit / spotlit darkened ones)
DIM_RETRY_BELOW = 120.0  # no hand found in a picture with mean luminance below this: one more look with the exposure
# normalised (a backlit hand: a window or lamp in view keeps the mean up; synthetic renders: mean 89-216)
SMALLER_THAN_FIRST = "smaller than the first hand"  # why a second hand was dropped (the tracker takes its anchor back)
GIVE_UP_RATIO = 17.0  # area / (pi r^2) above which _score's 5 / ratio factor alone puts a blob under the 0.3 cut
RELEARN_BELOW = 0.72  # re-learn when some hand's posture confidence is below this (a confident first look stays)
RELEARN_AREA = (0.6, 2.5)  # re-learnt hands must keep >= [0] of the first look's pixels and grow by <= [1] x
RELEARN_MOVE = 1.0  # x palm radius: how far a re-learnt palm centre may lie from the first look's
RELEARN_Y = 5     # luminance bits dropped for the re-learnt (Y, Cr, Cb) histograms (8 levels of Y; Cr, Cb >> 3)
BRIDGE_WIDTH = 5   # work-resolution px: skin-coloured parts thinner than this that join two solid pieces are cut
WALL_LOOK = True   # no hand found: one more look with the picture's dominant uniform regions (skin.uniform_wall)
# taken out and the learnt chroma model on the picture's own chroma (no grey-world shift, no image suppression)
# (at the seed threshold of the first look: a second try at half of it found more synthetic hands, none counted
# right, and added false hands on the backlit real photos)
WALL_MIN_SCORE = 0.6  # a wall-look hand must be clearly hand-like (score) ...
WALL_MAX_FRAG = 0.1  # ... and stand alone: other candidate pixels around it at most this x its area (with the wall
# taken out a hand stands alone; a textured wall leaves many fragments, and a blob among them is not a hand -
# measured on synthetic textured walls: hands 0.00-0.03, false blobs 0.16-0.33)
WALL_MAX_BORDER = 5.0  # ... and meet the picture's border over at most this x its palm radius (an arm crosses the
# border over ~2-3 palm radii; a lit patch of the wall the Gaussian missed runs along it)
FACE_SKIN_MIN = 0.05  # a face box whose inner ellipse has fewer skin-probable pixels (p >= 40) than this share is
# not a face: Haar fires now and then on a plain wall or curtain; such a box only rejected the hands next to it (and
# taught the person model nothing: its learning takes skin-probable pixels only). Measured (skin share of the inner
# ellipse): real faces 0.24-0.78 (a bearded face with glasses 0.24), synthetic cartoon faces 0.88-1.0, Haar boxes on
# plain synthetic walls 0.00
IMAGE_BORDER = 0.15  # the border look reads the picture's own colours (the non-skin side of the chroma model) in
# a band of this share of the short side along the border, not over the whole picture (skin.border_band)
BORDER_LOOK = True   # an unsure or empty first look: one more look with the room's colours read along the border
BORDER_BELOW = 0.72  # ... when the first hand's posture confidence is below this (or no hand was found), in a
# well-exposed picture (an under-exposed one's normalised room is noisy: measured on the spotlit darkened photos,
# the border look there lost 3 of 44 counts)
BORDER_SAME_KEEPS = True  # ... and the same hand read again (its new contour holds the first look's palm centre)
# keeps the first look's reading (a real fist at posture confidence 0.45 was re-read as one finger at 0.9)
BORDER_GROW = 2.5  # ... unless the border look's blob holding its palm is at least this x its area: the first look saw
# only a piece of that hand (synthetic seed 3/7: +1 count each, 1 false hand less each; real photos unchanged)
BORDER_MARGIN = 0.0  # the border look's first hand replaces the first look's when its score x confidence is higher
# by more than this
WALL_EDGE = 12  # chroma levels: the 3x3 chroma range above which a pixel is a mixed edge pixel (see _wall_look)


_WHOLE = np.zeros(0, np.float32)   # (cut_bridges' marker: work on the mask as given, do not crop it again)


def cut_bridges(m01: np.ndarray, width: int = BRIDGE_WIDTH, min_piece: int = 12, min_relative: float = 0.12,
                dt_padded: np.ndarray | None = None, blobs: np.ndarray | None = None) -> np.ndarray:
    """Remove thin skin-coloured strands (a stick, a cable, a line in the picture) that join two solid pieces, so
    that a hand is not merged with the other hand or with the room through them. Solid pieces = what survives an
    opening by a ``width`` disc (restored to their outline); thin parts touching a single piece (fingers) stay,
    thin parts touching two or more pieces of at least ``min_piece`` pixels and ``min_relative`` of the largest piece
    are removed (a fingertip beyond a thin, badly lit finger joint is a small piece: that finger stays).
    ``dt_padded``: the caller's distance transform of ``m01`` padded by one background pixel (the same the wide
    disc's opening computes), when it has it. ``blobs``: the labels of ``m01``'s 8-connected components, when the
    caller has them (they only shorten the work: the result is the same)."""
    if width <= 7 and dt_padded is None:
        # on the box of the mask's pixels with a margin of ``width`` background pixels only: every step below gives
        # the same values there (the morphology reaches width // 2 per pass and sees background beyond the box
        # either way; components, pieces and strands are the same) and nothing outside it (``& m01``)
        H, W = m01.shape[:2]
        bx, by, bw, bh = cv2.boundingRect(m01)
        if bw == 0:
            return m01
        x0, y0, x1, y1 = max(0, bx - width), max(0, by - width), min(W, bx + bw + width), min(H, by + bh + width)
        x0, y0 = x0 - x0 % 2, y0 - y0 % 2   # (on the frame's 2x2 block grid: the same component numbering)
        if (x1 - x0) * (y1 - y0) < 0.8 * H * W:
            sub = np.ascontiguousarray(m01[y0:y1, x0:x1])
            cut = cut_bridges(sub, width, min_piece, min_relative, dt_padded=_WHOLE,
                              blobs=None if blobs is None else blobs[y0:y1, x0:x1])
            if cut is sub:
                return m01
            out = m01.copy()
            out[y0:y1, x0:x1] = cut
            return out
    if width <= 7:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (width, width))
        solid = cv2.dilate(cv2.morphologyEx(m01, cv2.MORPH_OPEN, k), k) & m01
    else:  # a wide disc: opening by distance transforms (cost independent of the width)
        r = 0.5 * width
        if dt_padded is None:
            dt_padded = cv2.distanceTransform(cv2.copyMakeBorder(m01, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0),
                                              cv2.DIST_L2, 3)
        core = (dt_padded[1:-1, 1:-1] > r).astype(np.uint8)
        if not core.any():
            return m01
        near = cv2.distanceTransform(1 - core, cv2.DIST_L2, 3) <= 2 * r  # opening + the dilation back: 2 r
        solid = m01 & near.astype(np.uint8)
    thin = m01 & (1 - solid)
    if not thin.any():
        return m01
    if width > 7 and _cc(solid)[0] <= 2:   # (one blob's pieces: mostly one, found without the statistics)
        return m01
    n_p, plab, pst, _ = cc_stats(solid)
    if n_p <= 2:
        return m01
    big = np.zeros(n_p, bool)
    areas = pst[1:, cv2.CC_STAT_AREA]
    big[1:] = areas >= max(min_piece, min_relative * float(areas.max()))
    if int(big.sum()) < 2:
        return m01
    if blobs is not None:
        # a thin part only touches pieces of its own blob of m01 (8-adjacent pixels of m01 are one component): with
        # at most one big piece per blob, no thin part touches two. (A piece's blob: at a pixel of the piece on the
        # top row of its box.)
        qs = big.nonzero()[0]
        tops = pst[qs, cv2.CC_STAT_TOP]
        cols = (plab[tops] == qs[:, None].astype(plab.dtype)).argmax(axis=1)
        bq = blobs[tops, cols]
        if len(np.unique(bq)) == len(bq):
            return m01
    n_t, tlab = _cc(thin)
    # which solid pieces each thin part touches: the largest and the smallest piece label in its 3x3 neighbourhood
    # (each piece's label, 0 off the big pieces, and the same with a sentinel above every label there: per-label
    # tables gathered by cv2.LUT / np.take; uint8 when the labels fit below 255 - the same labels, max and min)
    if n_p <= 255:
        ids, none = np.arange(n_p, dtype=np.uint8), np.uint8(255)
        lab8 = plab.astype(np.uint8)
        pl = cv2.LUT(lab8, _lut256(np.where(big, ids, np.uint8(0))))
        pl_lo = cv2.LUT(lab8, _lut256(np.where(big, ids, none), none))
    else:
        ids, none = np.arange(n_p, dtype=np.float32), np.float32(1e9)
        pl = _per_label(np.where(big, ids, np.float32(0)), plab)
        pl_lo = _per_label(np.where(big, ids, none), plab)
    k3 = np.ones((3, 3), np.uint8)
    hi = cv2.dilate(pl, k3)
    lo = cv2.erode(pl_lo, k3)
    sel = (tlab > 0) & (hi > 0)
    if not sel.any():
        return m01
    groups = _label_groups(tlab[sel])
    tmax = _label_max(groups, hi[sel], np.zeros(n_t, hi.dtype))
    tmin = _label_max(groups, lo[sel], np.full(n_t, none, lo.dtype), np.minimum)
    bridge = (tmax > 0) & (tmin < tmax)
    if not bridge.any():
        return m01
    out = m01.copy()
    out[_per_label(bridge, tlab)] = 0
    return out


def _cc(m: np.ndarray):
    """``cv2.connectedComponents(m, connectivity=8)`` with uint16 labels when they fit (the same labels)."""
    if m.size < 65536:
        return cv2.connectedComponents(m, connectivity=8, ltype=cv2.CV_16U)
    return cv2.connectedComponents(m, connectivity=8)


def _lut256(table: np.ndarray, fill=0) -> np.ndarray:
    """A per-label uint8 ``table`` (at most 256 labels) padded to cv2.LUT's 256 entries with ``fill``."""
    full = np.full(256, fill, np.uint8)
    full[:len(table)] = table
    return full


def _per_label(table: np.ndarray, lab: np.ndarray) -> np.ndarray:
    """``table[lab]`` (a per-label value gathered into a label image): by ``cv2.LUT`` when there are at most 256
    labels (~2-3x cheaper than np.take), else np.take. ``table``: uint8 or float32 (bool is returned as bool)."""
    if len(table) <= 256 and lab.dtype in (np.uint16, np.int32) and table.dtype in (np.uint8, np.float32, np.bool_):
        full = np.zeros(256, np.uint8 if table.dtype == np.bool_ else table.dtype)
        full[:len(table)] = table
        out = cv2.LUT(lab.astype(np.uint8), full)
        return out.view(np.bool_) if table.dtype == np.bool_ else out
    return np.take(table, lab)


def _cc_stats_boxed(m01: np.ndarray):
    """(n, labels, stats) of ``cc_stats(m01)`` for the foreground: labelled on the box of the mask's pixels only
    when that box is clearly smaller than the frame (the same labels and the same foreground statistics once
    shifted; the background's row 0 then holds the frame as its box and the background's pixel count: nothing
    reads that row). The box starts on an even row and column: OpenCV numbers components in the order of the 2x2
    pixel blocks they start in, so a box on the frame's block grid gets the frame's numbering (an odd offset
    reorders components that start in the same block row)."""
    H, W = m01.shape[:2]
    bx, by, bw, bh = cv2.boundingRect(m01)
    if bw == 0 or bw * bh >= 0.7 * H * W:
        n, lab, st, _ = cc_stats(m01)
        return n, lab, st
    bw, bh = bw + bx % 2, bh + by % 2
    bx, by = bx - bx % 2, by - by % 2
    n, sub, st, _ = cc_stats(np.ascontiguousarray(m01[by:by + bh, bx:bx + bw]))
    lab = np.zeros((H, W), sub.dtype if H * W < 65536 else np.int32)
    lab[by:by + bh, bx:bx + bw] = sub
    st[1:, cv2.CC_STAT_LEFT] += bx
    st[1:, cv2.CC_STAT_TOP] += by
    st[0] = (0, 0, W, H, H * W - int(st[1:, cv2.CC_STAT_AREA].sum()))
    return n, lab, st


def _face_core(shape, box) -> np.ndarray:
    """0/255 mask of a face box's inner ellipse (cheeks, nose, forehead: the skin a face is learnt from)."""
    x, y, w, h = box
    fm = np.zeros(shape, np.uint8)
    cv2.ellipse(fm, (x + w // 2, y + int(h * 0.55)), (int(w * 0.3), int(h * 0.35)), 0, 0, 360, 255, -1)
    return fm


def _face_skin_share(p: np.ndarray, box) -> float:
    """Share of a face box's inner ellipse whose skin probability ``p`` (uint8) is at least 40."""
    sel = _face_core(p.shape[:2], box) > 0
    return float((p[sel] >= 40).mean()) if sel.any() else 0.0


def _median_u8(img: np.ndarray) -> float:
    """``float(np.median(img))`` of a uint8 image from its histogram (the same value: the middle element, or the
    mean of the two middle ones)."""
    c = np.cumsum(cv2.calcHist([np.ascontiguousarray(img)], [0], None, [256], [0, 256]).ravel().astype(np.int64))
    n = int(c[-1])
    return 0.5 * (int(np.searchsorted(c, (n - 1) // 2, side="right")) + int(np.searchsorted(c, n // 2, side="right")))


class HandDetector:
    """Finds up to ``max_hands`` hands, largest first. Holds an adaptive skin model: on a sequence, call
    :meth:`detect` on every frame and the person's skin colour (from the face and from the palms found) is
    re-learnt with exponential forgetting; a single image works on its own too."""

    def __init__(self, work_width: int = 256, max_hands: int = 2, use_faces: bool = True, adapt: bool = True,
                 face_interval: int = 10, threshold: int = 60, skin_model: SkinModel | None = None,
                 min_area_frac: float = 0.004, blob_size: int = 400,
                 low_ratio: float = 0.6):
        self.work_width = int(work_width)
        self.max_hands = int(max_hands)
        self.use_faces = use_faces
        self.adapt = adapt
        self.face_interval = max(1, int(face_interval))
        self.threshold = int(threshold)
        self.skin = skin_model or SkinModel()
        self.min_area_frac = float(min_area_frac)
        self.blob_size = int(blob_size)
        self.low_ratio = float(low_ratio)
        self.max_candidates = 4
        self.two_pass = False  # single images: re-segment with the first palm's colour (measured worse: off)
        self._palm_learnt = False
        self.min_relative_area = 0.12
        self.fallback_ratio = FALLBACK_RATIO  # 0: no second look at a lower threshold when nothing is found
        self.finger_bridge = FINGER_BRIDGE  # 0: keep touching hands as one blob
        self.bridge_width = BRIDGE_WIDTH  # 0: do not cut thin strands between solid skin pieces
        self.exposure = True  # normalise the exposure of under-exposed pictures before the chroma model
        self.wall_look = WALL_LOOK  # nothing found: look again with the picture's uniform walls taken out
        self._exposure_gamma = 1.0  # tone-curve exponent used on the last picture (1.0: well exposed, untouched)
        self._frame = 0
        self._gray = None
        self._faces_small: list = []
        self._cc_cache = None  # (mask copy, (n, labels, stats)) of the last mask labelled by _cut_finger_bridges
        self.last_faces: list = []     # face boxes (full resolution) of the last detect()
        self.last_candidates: list = []  # (Hand at work res, score, reason) for debugging
        self.last_timings: dict = {}     # {"segment": ms, "features": ms} of the last detect()

    def rejected_candidates(self) -> list:
        """(Hand at full resolution, reason) of the blobs the last call rejected (for debug pictures)."""
        s = getattr(self, "_last_scale", 1.0)
        return [(hd.scaled(1.0 / s) if s != 1.0 else hd, why) for hd, sc, why in self.last_candidates if why != "ok"]

    def reset(self) -> None:
        self.skin.reset()
        self._palm_learnt = False
        self._frame = 0
        self._faces_small = []

    # ---------------------------------------------------------------------------------------------------------
    def _prepare(self, image):
        bgr = to_bgr8(image)
        h, w = bgr.shape[:2]
        k = self._factor(w)
        return bgr, self._reduce(bgr, k), 1.0 / k

    def _reduce(self, img: np.ndarray, k: int) -> np.ndarray:
        """``img`` reduced by the integer factor ``k`` (the top-left (w // k) k x (h // k) k pixels)."""
        if k <= 1:
            return img
        h, w = img.shape[:2]
        sw, sh = max(1, w // k), max(1, h // k)
        if k == 3 and self._interp(k) == cv2.INTER_LINEAR and sw > 1 and sh > 1:
            # bilinear at exactly 1/3 samples at 3 i + 1: pixel (3 i + 1, 3 j + 1) itself, which nearest sampling
            # of the picture without its first row and column gives (the same pixels, ~2.5x cheaper)
            small = cv2.resize(img[1: sh * k, 1: sw * k], None, fx=1.0 / 3.0, fy=1.0 / 3.0,
                               interpolation=cv2.INTER_NEAREST)
            if small.shape[:2] == (sh, sw):
                return small
        # (integer factors keep INTER_AREA on its fast path)
        return cv2.resize(img[: sh * k, : sw * k], (sw, sh), interpolation=self._interp(k))

    @staticmethod
    def _interp(k: int) -> int:
        # bilinear is ~7x cheaper than INTER_AREA and good enough for colour at small factors; large factors
        # (4K input) need the box filter so that thin fingers are averaged, not skipped
        return cv2.INTER_LINEAR if k <= 3 else cv2.INTER_AREA

    def _factor(self, w: int) -> int:
        return max(1, int(math.ceil(w / float(self.work_width))))

    def _faces(self, small: np.ndarray, single: bool) -> list:
        if not self.use_faces or min(small.shape[:2]) < 24:
            return []
        if single or self._frame % self.face_interval == 0:
            self._faces_small = detect_faces(small, work_width=small.shape[1], min_size_frac=0.08)
        return self._faces_small

    def probability(self, image, faces_small=None, exposure_below: float = EXPOSURE_BELOW) -> tuple:
        """(skin probability uint8 at work resolution, small BGR, scale, faces at work resolution)."""
        bgr, small, s = self._prepare(image)
        if self.exposure:
            ycc, self._exposure_gamma = exposed_ycc(small, exposure_below)
        else:
            ycc, self._exposure_gamma = shifted_ycc(small), 1.0
        faces = self._faces(small, single=False) if faces_small is None else faces_small
        p = None
        if faces:
            p0 = self.skin.probability(small, ycc)
            faces = [f for f in faces if _face_skin_share(p0, f) >= FACE_SKIN_MIN]
            learnt = False
            if faces and self.adapt:
                fm = _face_core(small.shape[:2], faces[0])
                fm[p0 < 40] = 0  # eyes, glasses, beard
                learnt = self.skin.learn_person(ycc, fm, weight=1.0 if self.skin.person is None else 0.3)
            if not learnt:
                p = p0   # (the model is as it was: the same map)
        if p is None:
            p = self.skin.probability(small, ycc)
        self._ycc = ycc
        return p, small, s, faces

    def _mask_from_prob(self, p: np.ndarray, threshold: int | None = None) -> np.ndarray:
        threshold = self.threshold if threshold is None else int(threshold)
        p = cv2.GaussianBlur(p, (3, 3), 0)
        # hysteresis: pixels above the low threshold are kept when connected to a pixel above the high one
        low = (p >= int(threshold * self.low_ratio)).astype(np.uint8)
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
        low = cv2.morphologyEx(low, cv2.MORPH_OPEN, k)
        low = cv2.morphologyEx(low, cv2.MORPH_CLOSE, k)
        n, lab = _cc(low)
        if n <= 1:
            return low
        strong = np.zeros(n, np.uint8)
        strong[lab[p >= threshold]] = 1   # (fancy assignment: no sort needed)
        strong[0] = 0
        return _per_label(strong, lab)

    def _candidate_mask(self, p: np.ndarray, faces: list, threshold: int | None = None) -> np.ndarray:
        return self._split_mask(self._mask_from_prob(p, threshold), faces)

    def _relearn(self, ycc: np.ndarray, seed: np.ndarray, passes: int) -> np.ndarray:
        """HandyAR-style re-learning within one picture: a (Y, Cr, Cb) histogram of the found hand (``seed``, 0/1,
        eroded) against one of everything away from it gives this picture's own hand / background posterior; the
        pixels it calls hand and that connect to the seed are the new hand. The hand's own shading (luminance)
        and exact tint separate it from a wall of a similar colour that the generic chroma model cannot tell apart,
        and a dull or shaded part of the hand that fell under the generic threshold comes back."""
        sh = int(RELEARN_Y)
        ny = 256 >> sh
        idx = ((ycc[..., 0] >> sh).astype(np.int32) << 10) | ((ycc[..., 1] >> 3).astype(np.int32) << 5) | \
            (ycc[..., 2] >> 3).astype(np.int32)
        # the (Y >> sh, Cr >> 3, Cb >> 3) histograms by cv2.calcHist over ny x 32 x 32 uniform bins (bin = v >> k
        # exactly: power-of-two bins of 8-bit values; flattened, bin = the packed index): the same counts as
        # np.bincount of the packed index, without gathering the pixels first
        bins, ranges = [ny, 32, 32], [0, 256, 0, 256, 0, 256]
        k3 = np.ones((3, 3), np.uint8)
        valid = cv2.inRange(ycc, (21, 0, 0), (249, 255, 255))   # 20 < Y < 250
        m = seed
        for _ in range(passes):
            core = cv2.erode(m, k3)
            if cv2.countNonZero(core) < 20:   # (m is 0/1)
                core = m
            away = cv2.compare(cv2.dilate(m, np.ones((7, 7), np.uint8)), 0, cv2.CMP_EQ)
            f = cv2.calcHist([ycc], [0, 1, 2], cv2.bitwise_and(valid, core), bins, ranges).reshape(-1)
            b = cv2.calcHist([ycc], [0, 1, 2], cv2.bitwise_and(valid, away), bins, ranges).reshape(-1)
            q = (f + 0.5) / (f + b + 1.0)
            # (x 255 and cast on the table, then gathered: the same per-element values, 8k instead of a frame)
            pq = cv2.GaussianBlur(np.take((q * 255).astype(np.uint8), idx), (5, 5), 0)
            nm = cv2.morphologyEx((pq >= 128).astype(np.uint8), cv2.MORPH_OPEN, k3)
            n, lab = _cc(nm)
            keep = np.zeros(n, np.uint8)
            keep[lab[(m > 0) & (nm > 0)]] = 1
            keep[0] = 0
            m = _per_label(keep, lab)
            if not m.any():
                break
        return m

    def _split_mask(self, m: np.ndarray, faces: list) -> np.ndarray:
        cc = None
        if self.bridge_width:
            # (the finger-bridge cut labels the mask anyway: labelled first, the thin-strand cut can skip masks
            # without two solid pieces in one blob, and the finger-bridge cut reuses the labels when it left m as is)
            cc = _cc_stats_boxed(m) if self.finger_bridge else None
            m2 = cut_bridges(m, self.bridge_width, max(12, int(self.min_area_frac * m.size)), self.min_relative_area,
                             blobs=None if cc is None else cc[1])
            if m2 is not m:
                m, cc = m2, None
        if self.finger_bridge:
            m = self._cut_finger_bridges(m, cc)
        return cut_faces(m, faces)  # cut faces out so that a hand touching the face survives as a blob

    def _cut_finger_bridges(self, m01: np.ndarray, cc: tuple | None = None) -> np.ndarray:
        """Touching hands (a pointing finger on the other palm): in each large blob, a part thinner than
        ``finger_bridge`` x the blob's widest inscribed radius (a finger, not a palm or a forearm) that joins two
        solid, hand-sized pieces is cut, so that each hand is analysed on its own. A finger touching only its own
        palm (every finger of one hand) stays. ``cc``: ``_cc_stats_boxed(m01)`` when the caller has it."""
        n, lab, st = _cc_stats_boxed(m01) if cc is None else cc
        if n <= 1:
            return m01
        min_area = max(12, self.min_area_frac * m01.size)
        out = None
        for j in (np.argsort(-st[1:, cv2.CC_STAT_AREA]) + 1)[: self.max_candidates]:
            x, y, w, h, a = st[j]
            if a < 4 * min_area:
                break
            crop = (lab[y:y + h, x:x + w] == j).view(np.uint8)
            dtp = cv2.distanceTransform(cv2.copyMakeBorder(crop, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0),
                                        cv2.DIST_L2, 3)
            r = cv2.minMaxLoc(dtp)[1]
            k = int(round(self.finger_bridge * r)) | 1
            if k <= self.bridge_width:
                continue
            cut = cut_bridges(crop, k, int(2 * min_area), 0.2, dt_padded=dtp)
            if cut is crop:
                continue
            if out is None:
                out = m01.copy()
            sub = out[y:y + h, x:x + w]
            sub[(crop > 0) & (cut == 0)] = 0
        if out is None:  # unchanged: _hands_from_small_mask can reuse this labelling (when no face is cut out)
            self._cc_cache = (m01.copy(), (n, lab, st))
            return m01
        return out

    def segment(self, image) -> np.ndarray:
        """uint8 0/255 skin / hand-candidate mask at the image's full resolution."""
        bgr = to_bgr8(image)
        h, w = bgr.shape[:2]
        if h == 0 or w == 0:
            return np.zeros((h, w), np.uint8)
        p, small, s, faces = self.probability(bgr)
        m = self._mask_from_prob(p)
        return self._upsample(m, (w, h))

    @staticmethod
    def _upsample(m01: np.ndarray, size) -> np.ndarray:
        w, h = size
        m255 = cv2.threshold(m01, 0, 255, cv2.THRESH_BINARY)[1]
        if m01.shape[1] == w and m01.shape[0] == h:
            return m255
        up = cv2.resize(m255, (w, h), interpolation=cv2.INTER_LINEAR)
        return cv2.threshold(up, 127, 255, cv2.THRESH_BINARY)[1]

    # ---------------------------------------------------------------------------------------------------------
    def _context(self, hand: Hand, lab: np.ndarray, j: int, m01: np.ndarray) -> dict:
        """Cues from around the blob: ``frag`` = other skin pixels near it relative to its area (a face breaks
        into many skin fragments around the eyes, glasses and beard; a hand stands alone against the room);
        ``dark_above`` = share of dark pixels just above it (hair above a face; wall or ceiling above a hand)."""
        H, W = lab.shape
        x, y, w, h = hand.bbox
        gx, gy = int(0.3 * w) + 2, int(0.3 * h) + 2
        x0, y0, x1, y1 = max(0, x - gx), max(0, y - gy), min(W, x + w + gx), min(H, y + h + gy)
        win = lab[y0:y1, x0:x1]
        sel = cv2.compare(win, int(j), cv2.CMP_EQ) if win.size else np.zeros(win.shape, np.uint8)   # (0/255)
        n_j = cv2.countNonZero(sel) if sel.size else 0
        other = (int(cv2.countNonZero(m01[y0:y1, x0:x1])) if sel.size else 0) - n_j
        out = {"frag": other / max(1.0, hand.area)}
        g = self._gray
        if g is not None:
            bh = max(2, int(0.35 * h))
            band = g[max(0, y - bh):max(0, y), x:x + w]
            med = self._gray_med
            out["dark_above"] = np.count_nonzero(band < 0.45 * med) / band.size if band.size else 0.0
            # shading spread inside the blob: skin is shaded and textured, paint, paper and walls are flat
            n = float(n_j)   # (the pixels the histogram below counts)
            if n > 20:  # 10th-90th percentile from the blob's grey-level histogram
                hist = cv2.calcHist([g[y0:y1, x0:x1]], [0], sel, [256], [0, 256]).ravel()
                c = np.cumsum(hist)
                out["shade"] = float(np.searchsorted(c, 0.9 * n) - np.searchsorted(c, 0.1 * n))
        return out

    def _score(self, hand: Hand, img_wh, face_boxes, trusted: bool = False) -> tuple[float, str]:
        """Hand-likeness in 0..1 with the reason for a rejection (explainable). ``trusted`` masks (given by the
        caller, e.g. gated by depth) skip the wall rules: a close hand may fill the frame."""
        iw, ih = img_wh
        x, y, w, h = hand.bbox
        r = hand.palm_radius
        if r < max(2.0, 0.012 * iw):
            return 0.0, "too small"
        sides = int(x <= 1) + int(y <= 1) + int(x + w >= iw - 1) + int(y + h >= ih - 1)
        if not trusted:
            if sides >= 3:
                return 0.0, "touches 3+ borders (wall)"
            if w * h > 0.6 * iw * ih:
                return 0.0, "frame-sized (wall)"
            if r > 0.35 * min(iw, ih):
                return 0.0, "too wide for a hand"
        cx, cy = hand.palm_center
        for (fx, fy, fw, fh) in face_boxes:
            if on_face((cx, cy), (fx, fy, fw, fh)):
                return 0.0, "face"
            if fx + 0.1 * fw <= cx <= fx + 0.9 * fw and fy + fh <= cy <= fy + 1.9 * fh and hand.extended_fingers < 4:
                return 0.0, "neck (under a face)"
        ar = hand.details.get("area_ratio", 2.0)
        dark = hand.details.get("dark_above", 0.0)
        frag = hand.details.get("frag", 0.0)
        shade = hand.details.get("shade", 255.0)
        if not trusted and shade < FLAT_SHADE:
            return 0.0, f"flat colour (shading spread {shade:.0f}): paint, paper or wall"
        if dark >= 0.7 and hand.extended_fingers <= 3:
            return 0.0, f"dark above ({dark:.2f}): hair over a face"
        if dark >= 0.5 and frag >= 0.15:
            return 0.0, f"dark above ({dark:.2f}) and broken skin around ({frag:.2f}): a face"
        score = 1.0
        if dark > 0.35:
            score *= 1.0 - 0.8 * (dark - 0.35)
        if frag > 0.4:
            score *= max(0.3, 1.0 - 0.6 * (frag - 0.4))
        if ar > 5.0:
            score *= 5.0 / ar
        if hand.extended_fingers == 0 and ar > 3.0:
            score *= 0.7
        if not trusted:
            score *= 1.0 if sides <= 1 else 0.8
            if sides >= 2 and r > 0.2 * min(iw, ih):
                score *= 0.4  # wide and on two borders: more like a wall or a floor than a hand
        return float(score), "ok"

    def _hands_from_small_mask(self, m01: np.ndarray, s: float, faces_small: list, full_wh,
                               trusted: bool = False, palm_hints=()) -> list[Hand]:
        H, W = m01.shape
        self._last_scale = s
        cc, self._cc_cache = self._cc_cache, None
        if cc is not None and cc[0].shape == m01.shape and np.array_equal(cc[0], m01):
            n, lab, stats = cc[1]   # the same mask was labelled by _cut_finger_bridges (same labels)
        else:
            n, lab, stats = _cc_stats_boxed(m01)
        self._last_lab = lab
        min_area = max(12, self.min_area_frac * H * W)
        cands = []
        self.last_candidates = []
        order = np.argsort(-stats[1:, cv2.CC_STAT_AREA]) + 1 if n > 1 else []
        biggest = stats[order[0], cv2.CC_STAT_AREA] if n > 1 else 0
        for j in list(order)[: self.max_candidates]:
            x, y, w, h, a = stats[j]
            if a < min_area or a < self.min_relative_area * biggest:
                break  # (sorted by area) too small to be a hand next to the biggest candidate
            x0, y0 = max(0, x - 2), max(0, y - 2)
            x1, y1 = min(W, x + w + 2), min(H, y + h + 2)
            crop = (lab[y0:y1, x0:x1] == j).view(np.uint8)   # (0/1, no copy)
            hint = next((q for q in palm_hints if 0 <= int(q[1]) < H and 0 <= int(q[0]) < W
                         and lab[int(q[1]), int(q[0])] == j), None)   # a caller's palm hint inside this blob
            # analyse_mask resamples the crop to its own working scale; blob_size only bounds huge blobs
            f = max(1, int(math.ceil(max(x1 - x0, y1 - y0) / float(self.blob_size))))
            # a blob _score rejects whatever else it shows - a palm under its minimum radius, or an area ratio
            # above GIVE_UP_RATIO (score <= 5 / ratio < 0.3) - stops as soon as its palm circle is known: thin
            # strands of noise, enlarged for the analysis, cost several ms each (the hands reported are the same)
            give_up = (lambda r_, ar_, f_=f: r_ * f_ < max(2.0, 0.012 * W) or ar_ > GIVE_UP_RATIO)
            if f > 1:  # big blobs are analysed at ~blob_size pixels: enough for fingers, bounded cost
                cw, ch = max(3, (x1 - x0) // f), max(3, (y1 - y0) // f)
                cs = cv2.resize(crop * 255, (cw, ch), interpolation=cv2.INTER_AREA)
                crop_s = (cs >= 128).astype(np.uint8)
                hand = analyse_mask(crop_s, offset=(x0 // f, y0 // f), image_size=(W // f, H // f),
                                    give_up=give_up, palm_hint=None if hint is None else (hint[0] / f, hint[1] / f))
                if hand is not None:
                    details = hand.details
                    hand = hand.scaled(float(f))
                    hand.details = details
            else:
                hand = analyse_mask(crop, offset=(x0, y0), image_size=(W, H), give_up=give_up, palm_hint=hint)
            if hand is None:
                continue
            hand.details["blob"] = int(j)
            hand.details.update(self._context(hand, lab, j, m01))
            score, why = self._score(hand, (W, H), faces_small, trusted)
            hand.score = score
            self.last_candidates.append((hand, score, why))
            if score <= 0.3:
                if why == "ok":
                    self.last_candidates[-1] = (hand, score, f"low score {score:.2f}")
                continue
            _posture.apply(hand)
            cands.append(hand)
        # the first hand: the best-scoring among the larger blobs; further hands must look like a hand of the
        # same person (similar palm size), be clearly hand-shaped and not sit on or under a face
        cands.sort(key=lambda hd: -hd.area * hd.score * (1.5 if hd.extended_fingers > 0 else 1.0))
        out = cands[:1]
        for hd in cands[1:]:
            if len(out) >= (self.max_hands if self._exposure_gamma >= 1.0 else min(self.max_hands, DARK_MAX_HANDS)):
                break
            first = out[0]
            why = None
            if hd.palm_radius < 0.7 * first.palm_radius:
                why = SMALLER_THAN_FIRST
            elif hd.score < 0.6:
                why = f"second hand, low score {hd.score:.2f}"
            elif hd.extended_fingers == 0 and hd.details.get("area_ratio", 2.0) > 3.5:
                why = "second hand, not a compact fist"
            elif hd.confidence < 0.4:
                why = "second hand, low confidence"
            if why:
                self.last_candidates.append((hd, hd.score, why))
                continue
            out.append(hd)
        out.sort(key=lambda hd: -hd.area)
        return [hd.scaled(1.0 / s) if s != 1.0 else hd for hd in out]

    def detect(self, image) -> list[Hand]:
        """Hands in a BGR/gray image (8/16-bit), largest first, at most ``max_hands``, faces rejected."""
        t0 = time.perf_counter()
        bgr = to_bgr8(image)
        h, w = bgr.shape[:2]
        if h < 8 or w < 8:
            self.last_timings = {"segment": 0.0, "features": 0.0}
            return []
        hands, small, s, faces, t1 = self._look(bgr, (w, h))
        if not hands and self.exposure and self._exposure_gamma >= 1.0 and DIM_RETRY_BELOW > 0:
            # nothing found in a picture of middling brightness: a backlit hand (a window or lamp in view kept the
            # mean up) may still be too dark for the chroma model - look once more with the exposure normalised
            if float(self._gray[::8, ::8].mean()) < DIM_RETRY_BELOW:   # (_look's grey of ``small``)
                hands, small, s, faces, _ = self._look(bgr, (w, h), DIM_RETRY_BELOW)
        if BORDER_LOOK and self._exposure_gamma >= 1.0 and (not hands or hands[0].confidence < BORDER_BELOW):
            hands = self._border_look(small, s, faces, (w, h), hands)
        walled = False
        if self.wall_look and not hands:
            more = self._wall_look(small, s, faces, (w, h))
            if more:
                hands, walled = more, True
        self.last_timings = {"segment": (t1 - t0) * 1000.0, "features": (time.perf_counter() - t1) * 1000.0}
        self.last_faces = [tuple(int(round(v / s)) for v in f) for f in faces]
        if self.adapt and hands and not walled:
            self._learn_from_palm(small, hands[0], s)
        self._frame += 1
        return hands

    def _look(self, bgr: np.ndarray, full_wh, exposure_below: float = EXPOSURE_BELOW) -> tuple:
        """One look at a picture: (hands, small BGR, scale, faces at work resolution, time the mask was ready)."""
        w, h = full_wh
        p, small, s, faces = self.probability(bgr, exposure_below=exposure_below)
        self._gray = cv2.cvtColor(small, cv2.COLOR_BGR2GRAY)
        self._gray_med = _median_u8(self._gray[::4, ::4]) if self._gray.size else 128.0
        m = self._candidate_mask(p, faces)
        t1 = time.perf_counter()
        hands = self._hands_from_small_mask(m, s, faces, (w, h))
        if self.fallback_ratio and (not hands or (len(hands) == 1 and hands[0].extended_fingers == 0
                                                   and hands[0].confidence < 0.5)):
            # nothing (or only an unsure fingerless blob) at the normal threshold: colour alone rates the hand lower
            # (a dull or greyish hand, a picture whose grey point is pulled by a coloured wall); look again at a
            # lower threshold but accept only a blob whose SHAPE says hand (fingers, a confident posture, a clean
            # score), and when it replaces the first look's blob it must contain it
            cand, lab1 = self.last_candidates, self._last_lab
            m2 = self._candidate_mask(p, faces, int(self.threshold * self.fallback_ratio))
            more = [hd for hd in self._hands_from_small_mask(m2, s, faces, (w, h))
                    if hd.extended_fingers >= 1 and hd.confidence >= 0.5 and hd.score >= 0.6][:1]
            if more and hands:
                cx, cy = hands[0].palm_center
                if cv2.pointPolygonTest(more[0].contour.reshape(-1, 1, 2).astype(np.float32),
                                        (float(cx), float(cy)), False) < 0:
                    more = []
            if more:
                hands = more
            else:
                self.last_candidates, self._last_lab = cand, lab1
        if RELEARN and hands and min(hd.confidence for hd in hands) < RELEARN_BELOW:
            hands = self._relearn_hands(hands, s, faces, (w, h))
        if self.adapt and self.two_pass and not self._palm_learnt and hands and hands[0].confidence >= 0.5:
            # no palm seen yet (a single image, or the first frame): re-learn the skin colour from the best hand's
            # palm disc and segment again (HandyAR's re-learning, within one picture)
            self.skin.learn_person(self._ycc, self._palm_disc(small, hands[0], s), weight=1.0)
            p = self.skin.probability(small, self._ycc)
            m = cut_faces(self._mask_from_prob(p), faces)
            hands2 = self._hands_from_small_mask(m, s, faces, (w, h))
            if hands2:
                hands = hands2
        return hands, small, s, faces, t1

    def _border_contact(self, hand: Hand) -> int:
        """Pixels of the hand's blob (``_last_lab``, work resolution) on the picture's border."""
        j = hand.details.get("blob")
        return 0 if j is None else on_border((self._last_lab == j).view(np.uint8))

    def _wall_look(self, small: np.ndarray, s: float, faces: list, full_wh) -> list:
        """Hands in front of a wall of skin colour (see skin.uniform_wall): the wall's pixels are taken out and the
        rest is segmented by the learnt chroma model on the picture's own chroma - no grey-world shift (a skin-
        coloured wall pulls the grey point towards skin, which turns the hand grey) and no suppression of the
        picture's dominant colour (the hand shares it within the histograms' resolution). Only clearly hand-like
        blobs that stand alone are kept; [] when the picture has no dominant uniform region."""
        ycc = cv2.cvtColor(small, cv2.COLOR_BGR2YCrCb)
        if self._exposure_gamma < 0.995:
            ycc = normalise_exposure(ycc, self._exposure_gamma)
        wall = uniform_wall(ycc)
        if wall is None:
            return []
        p = cv2.bitwise_and(self.skin.generic_probability(ycc), cv2.bitwise_not(wall[0]))
        if WALL_EDGE > 0:
            # pixels on a strong chroma edge (the wall against a red box: mixed colours, skin-like) are not skin;
            # the hand's own border against a wall of nearly its colour is a weak edge and stays
            g = cv2.morphologyEx(ycc, cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8))
            p = cv2.bitwise_and(p, cv2.inRange(g, (0, 0, 0), (255, WALL_EDGE, WALL_EDGE)))   # (255: no strong edge)
        cand, lab = self.last_candidates, getattr(self, "_last_lab", None)
        hands = [hd for hd in self._hands_from_small_mask(self._candidate_mask(p, faces), s, faces, full_wh)
                 if hd.score >= WALL_MIN_SCORE and hd.details.get("frag", 0.0) <= WALL_MAX_FRAG
                 and self._border_contact(hd) <= WALL_MAX_BORDER * hd.palm_radius * s]
        if not hands:
            self.last_candidates, self._last_lab = cand, lab
        return hands

    def _border_look(self, small: np.ndarray, s: float, faces: list, full_wh, hands: list) -> list:
        """Hands segmented with the room's colours read along the picture's border (see IMAGE_BORDER) instead of
        over the whole picture; they replace ``hands`` (the first look's) when the first of them is more clearly a
        hand (score x posture confidence)."""
        ycc = getattr(self, "_ycc", None)
        if ycc is None or ycc.shape[:2] != small.shape[:2]:
            return hands
        p = self.skin.probability(small, ycc, image_border=IMAGE_BORDER)
        cand, lab = self.last_candidates, getattr(self, "_last_lab", None)
        more = self._hands_from_small_mask(self._candidate_mask(p, faces), s, faces, full_wh)
        q = (lambda hs: hs[0].score * hs[0].confidence if hs else 0.0)
        if more and hands and BORDER_SAME_KEEPS:
            cx, cy = hands[0].palm_center
            if cv2.pointPolygonTest(more[0].contour.reshape(-1, 1, 2).astype(np.float32), (float(cx), float(cy)),
                                    False) >= 0 and more[0].area < BORDER_GROW * hands[0].area:
                more = []   # the same hand read again: the first look's reading stays
        if more and q(more) > q(hands) + BORDER_MARGIN:
            return more
        self.last_candidates, self._last_lab = cand, lab
        return hands

    def _relearn_hands(self, hands: list, s: float, faces: list, full_wh) -> list:
        lab = self._last_lab
        seed = np.zeros(lab.shape, np.uint8)
        for hd in hands:
            j = hd.details.get("blob")
            if j is not None:
                seed[lab == j] = 1
        if not seed.any():
            return hands
        cand = self.last_candidates
        m = self._relearn(self._ycc, seed, int(RELEARN))
        if RELEARN_AREA and float(np.count_nonzero(m & seed)) / max(1.0, float(seed.sum())) < RELEARN_AREA[0]:
            # (the split below only clears pixels: a re-learnt mask keeping too few of the first look's pixels
            # keeps too few after it - the early answer below, without splitting it)
            self._cc_cache = None
            return hands
        m = self._split_mask(m, faces)
        if RELEARN_AREA and float(np.count_nonzero(m & seed)) / max(1.0, float(seed.sum())) < RELEARN_AREA[0]:
            # the re-learnt hands are blobs of m: when m itself keeps less than RELEARN_AREA[0] of the first look's
            # pixels, no reading of it passes the test below - the first look stays, without analysing m (the
            # same answer; 21 of 68 re-learnings on the synthetic frames)
            self._cc_cache = None
            return hands
        hands2 = self._hands_from_small_mask(m, s, faces, full_wh)
        ok = bool(hands2)
        if ok and RELEARN_AREA:
            # the re-learnt hands must stay the same hands: most of the first look's hand pixels kept (not broken
            # into pieces) and not grown into a wall or a piece of furniture of the hand's colour
            lab2 = self._last_lab
            new = np.zeros(lab2.shape, bool)
            for hd in hands2:
                new |= lab2 == hd.details.get("blob", -1)
            a0, a1 = float(seed.sum()), float(new.sum())
            kept = float(np.count_nonzero(new & (seed > 0))) / max(1.0, a0)
            ok = kept >= RELEARN_AREA[0] and a1 <= RELEARN_AREA[1] * a0
            # ... and stay where they were: every palm within a palm radius of a first-look palm
            ok = ok and all(any(math.hypot(h2.palm_center[0] - h1.palm_center[0], h2.palm_center[1] - h1.palm_center[1])
                                <= RELEARN_MOVE * max(h1.palm_radius, h2.palm_radius) for h1 in hands) for h2 in hands2)
        if ok:
            return hands2
        self.last_candidates, self._last_lab = cand, lab
        return hands

    def _learn_from_palm(self, small: np.ndarray, hand: Hand, s: float) -> None:
        if hand.confidence < 0.5:
            return
        ycc = self._ycc if getattr(self, "_ycc", None) is not None and self._ycc.shape == small.shape else \
            shifted_ycc(small)
        self.skin.learn_person(ycc, self._palm_disc(small, hand, s), weight=0.15)
        self._palm_learnt = True

    @staticmethod
    def _palm_disc(small: np.ndarray, hand: Hand, s: float) -> np.ndarray:
        dm = np.zeros(small.shape[:2], np.uint8)
        cx, cy = hand.palm_center
        cv2.circle(dm, (int(cx * s), int(cy * s)), max(1, int(0.7 * hand.palm_radius * s)), 255, -1)
        return dm

    def hands_from_mask(self, mask, image_bgr=None, palm_hints=()) -> list[Hand]:
        """Features and posture from a binary mask (non-zero = hand) at the image's resolution, e.g. a skin mask
        already gated by depth. With ``image_bgr``, blobs on detected faces are rejected. ``palm_hints``: (u, v)
        mask pixels where a tracker last saw palm centres; a blob holding one uses it (features.analyse_mask's
        ``palm_hint``)."""
        m = np.asarray(mask)
        if m.ndim == 3:
            m = m.max(axis=2)
        h, w = m.shape[:2]
        if h < 8 or w < 8:
            return []
        k = self._factor(w)
        s = 1.0 / k
        if k > 1:
            m01 = (self._reduce((m > 0).astype(np.uint8) * 255, k) >= 128).astype(np.uint8)
        else:
            m01 = (m > 0).astype(np.uint8)   # (the same 0/1 mask as via 0/255 and >= 128)
        faces = []
        self._gray = None
        self._exposure_gamma = 1.0  # (a mask the caller trusts: no under-exposed rules, whatever the last picture was)
        if image_bgr is not None and self.use_faces:
            _, small, _ = self._prepare(image_bgr)
            if small.shape[:2] == m01.shape:
                faces = detect_faces(small, work_width=small.shape[1], min_size_frac=0.08)
        hints = [(float(u) * s, float(v) * s) for (u, v) in palm_hints]
        return self._hands_from_small_mask(m01, s, faces, (w, h), trusted=True, palm_hints=hints)


def hand_mask(hands: list[Hand], size) -> np.ndarray:
    """uint8 0/255 mask of the reported hands (their forearm-cut contours) at ``size`` = (w, h)."""
    w, h = size
    out = np.zeros((h, w), np.uint8)
    if hands:
        cv2.drawContours(out, [hd.contour.reshape(-1, 1, 2) for hd in hands], -1, 255, -1)
    return out
