"""Hand features from a binary mask of one hand: palm circle, wrist direction, forearm cut, fingers (tips, count,
thumb), valleys, handedness. Pure OpenCV/numpy; works at any resolution: the mask is cropped to the hand and
resampled so that the palm radius is about ``WORK_RADIUS`` px (small masks are enlarged with smoothing), and the
results are mapped back to the caller's pixels.

Method (every length is in palm radii r, r = the largest inscribed circle from the distance transform):

1. Palm circle (c, r) = the distance-transform maximum (image borders count as background, so a forearm that
   enters through a border is no wider than it is); when the arm enters through a border, the wide part (at least
   ``PALM_PART`` r wide) farthest from that entry is the palm; without an entry (a sleeve cuts the arm) and with
   two wide parts, the one nearest to the longest finger-like part. Pieces of the mask within ``PIECE_GAP`` r of
   the hand and 3.5 r of c (fingers cut off by the other hand's finger) are bridged back to it. A caller's
   ``palm_hint`` (a tracker's last palm centre) overrides the choice when it lies more than ``HINT_JUMP`` r away:
   the wide part nearest to the hint, within ``HINT_NEAR`` r of it, is the palm (the other hand's fist over the
   palm leaves the fingers held together as the widest part).
2. Body = the hand opened with a disc of radius ``OPEN_R`` r: single fingers (about 0.5 r wide) vanish, the palm,
   the forearm and blocks of fingers held together stay. Wrist direction w: towards the arm's entry on the image
   border (the widest run along a border, runs split by holes narrower than ``ENTRY_GAP`` r joined, at least
   0.7 r wide and covered by the hand ``ENTRY_DEPTH`` r further in, so that a finger lying along
   the border is not the arm; an arm leaving through a corner: the chord between its runs on the two borders; ``SIDE_PRIOR`` weighs borders: arms come from below more often), else opposite the mean direction of
   ``WRIST_FINGERS`` or more clear fingers (fingers point away from the wrist), else towards the largest part of the body
   outside the disc of ``RING`` r (the forearm), else down.
   Everything further than ``WRIST_CUT`` r along w is forearm. (``TOP_ENTRY_RECHECK``: a hand whose entry is the
   top border — the least likely side — and that shows no finger is analysed again as if it did not touch the
   border; that reading is kept when two or more fingers stand out: fingers held together leaving the picture
   through the top while a sleeve cuts the arm inside it look like an arm entering from the top.)
3. Fingers: (a) residual = hand minus body, keeping pixels at least ``SPLIT`` r away from the body (drops edge
   slivers and separates spread fingers joined by webbing). A residual component is a finger when it sticks out
   at least ``FINGER_LEN`` r from the body, is at least ``FINGER_ELONG`` times as long as it is wide, its tip lies
   at least ``TIP_MIN`` r from c and it does not point back towards the wrist (``MAX_FINGER_ANGLE``). Its width is
   the length of the level curves of the distance to the body at 25-45 % of its length; it counts
   floor(width / fw + ``WIDTH_ROUND``) fingers, fw = the mean width of the hand's two narrowest fingers (within
   0.3-``FINGER_WIDTH_MAX`` r), else ``FINGER_WIDTH`` r (three or more: at least
   round(width / ``GROUP_WIDTH`` r), touching fingers are narrower); a wide component counts at least as many fingers as it
   has separate pieces in bands at 35/55/75 % of its length (a V of spread fingers joined at the roots).
   (b) A block of touching fingers: when the body reaches more than ``BLOCK_START`` + ``BLOCK_LEN`` r from c along
   the finger direction (and at least ``BLOCK_VS_TIPS`` of the farthest separate fingertip's distance), the part
   beyond ``BLOCK_START`` r is a block of fingers held together - unless it is wider than ``1 / BLOCK_ELONG`` times
   its length (a fist's knuckles seen from the front). A long block (at least ``BLOCK_FINE_ELONG`` times as long as
   wide, and reaching ``BLOCK_FINE_LEN`` r beyond the palm's end or found by the second look below) is extended
   fingers and counts as many as fit side by side: floor(width / ``BLOCK_FINGER`` r) (1-4; touching fingers are
   narrower than free ones: synthetic blocks of four are 1.39-1.48 r wide, real 64x64 silhouettes' pairs held
   together 1.01 r; not 5: four fingers drawn as wide as free ones, 1.8 r, are as wide as four with the thumb held
   along them); a shorter one, which may be a fist's row of knuckles seen from above, counts
   round(width / ``GROUP_WIDTH`` r) (1-4).
   Second look: fingers held together widen the top of the palm, so the palm circle can sit at the knuckles and
   the block then reaches less than ``BLOCK_LEN`` r beyond ``BLOCK_START``; when the arm enters the picture with a
   clear wrist far below the circle (the first slice narrower than ``WRIST_DROP`` palm widths, the forearm staying
   that narrow and reaching the border), the palm ends ``PALM_FROM_WRIST`` r above that wrist instead (at most
   ``KNUCKLE_SHIFT`` r lower); the block found from there counts by its width over ``KNUCKLE_BASE`` of its length
   (the fingers' full width above the knuckles) and must be narrower than ``KNUCKLE_NARROW`` palm widths. A
   block reaching beyond ``BLOCK_FAR`` r from a circle within ``BLOCK_NEAR_ENTRY`` r of the arm's entry means the
   circle sits on a forearm wider than the hand: the hand is analysed again from the widest point near the
   block's far end (kept when fingers stand out from there).
   (c) A lone finger pointing more than ``SIDE_ANGLE`` degrees from the axis (only a thumb can) counts only when
   its tip reaches ``SIDE_TIP_MIN`` r: a thumb lying across a fist sticks out sideways but stays near the palm.
   (d) Two fingers and a stub: of exactly three separate single fingers, the one with the nearest tip is a thumb
   folded across the palm (or a curled finger) showing at the side, and does not count, when its tip lies nearer
   to c than ``FOLDED_TIP`` times the nearer of the other two tips and it is shorter than ``FOLDED_LEN`` times the
   shorter of them (real silhouettes' correctly counted three-finger hands: >= 0.65 and >= 0.51; their peace signs
   with a stub, synthetic 'two' with the thumb folded: 0.44-0.52 and 0.30-0.45).
   The total is at most 5.
4. Thumb: the outermost tip when it stands apart from the others by more than 28 degrees (or a lone finger more
   than 55 degrees from the hand axis); handedness follows from the thumb's side, assuming the palm faces the
   camera (thumb on the image's left of the wrist->fingers axis -> left hand).
5. Palm centre: the centre of the inscribed circle of the palm alone (the body within 1.3 r of c, without forearm
   and without a finger block): the whole silhouette's maximum drifts towards the knuckles when the fingers are
   together. When the forearm is in view with a clear wrist (the narrowest slice 0.6-2.4 r towards the arm,
   narrower than ``PALM_WRIST_NARROW`` palm widths), the centre is moved along the axis to ``PALM_FROM_WRIST`` r
   above the wrist (by at most 0.8 r).
6. Valleys (the webs between fingers, reported, not counted): convexity defects deeper than ``VALLEY_DEPTH`` r,
   within 2.2 r of c and not more than 0.5 r towards the wrist.

Known limits: fingers hidden behind the other hand (pieces further than ``PIECE_GAP`` r from the hand are dropped,
and HandDetector passes each blob alone, without such pieces); a thumb held against the side of the palm is not
counted; half-curled ('relaxed') fingers that stick out of the silhouette count as extended (on synthetic masks
their tips lie 2.3-3.0 r from the palm centre, p10-p90, against 2.2-3.3 r for the extended fingers of 'four' and
2.0-3.1 r for fingers held together: not separable by length from a silhouette); tightly cropped masks whose
knuckles touch the top border can still take that border for the arm's entry when the real arm is cut off narrower.
A lone thumb pointing along the hand (thumbs-up) counts 1 and reads as the index (``point``): short, thick and
ending near the palm like a sideways index on a fist seen from the side (tracker masks of real pointing show tips
at 2.2-2.4 r, 1.1-1.3 r long, 0.45-0.57 r wide; thumbs-up 2.0-2.4 r, 0.9-1.2 r, 0.5-0.6 r). A thumb folded across
the palm whose tip shows at the side (tip < 1.9 r, < 0.8 r out) counts as extended unless rule 3d applies (beside
exactly two raised fingers): real silhouettes' extended thumbs are as short, and beside three or four fingers the
short extended thumbs of the tracker's open hands (depth-gated masks) lie at 0.46-0.48 of the second-farthest tip,
as near as synthetic folded ones (0.44-0.47). Counting touching fingers by width cannot tell 2 from 4 reliably on short
blocks (real silhouettes' side views of two fingers together reach 1.41 r) and a block of fingers curled halfway
('relaxed') counts like extended ones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

WORK_RADIUS = 12.0   # analysis scale: the mask is resampled so that the palm radius is about this many pixels
RING = 1.45          # palm disc outside which the forearm is looked for (in palm radii)
OPEN_R = 0.45         # radius of the opening disc that separates fingers from the body
SPLIT = 0.2          # residual pixels nearer than this to the body are edge slivers / webbing
FINGER_LEN = 0.5     # a finger sticks out at least this far from the body
TOP_ENTRY_RECHECK = True  # a hand read as 0 fingers with its "arm" entering through the top border is analysed
#                           again without that entry (fingers leaving the picture, the arm cut inside it by a sleeve)
FINGER_ELONG = 0.9   # ... and is at least this many times as long as wide
TIP_MIN = 1.5        # a fingertip lies at least this far from the palm centre
VALLEY_DEPTH = 0.3  # x r: a convexity defect this deep (within 2.2 r of c, not towards the wrist) is a valley between
# fingers. 0.5 before: fingers held a little apart leave shallow webs, and the segmented masks fill the shadowed V
# between fingers (webs 5-13 mm higher than on the true masks), so the tracker's finger-web centre rule
# (stereo.center_from_webs) seldom had two. Measured at 0.3 (19 tracking sessions): held-out static 23 centre
# 10.7 -> 6.6 mm, the others within 0.2 mm; counts, postures, real-photo and silhouette benches unchanged (valleys
# are reported, not counted)
WRIST_CUT = 1.15     # pixels further than this along the wrist direction are forearm
FINGER_WIDTH = 0.5   # one finger's width (a residual component counts by its width)
FINGER_WIDTH_MAX = 0.55  # ... as measured on the hand's two narrowest separate fingers, at most
WIDTH_ROUND = 0.3    # a component w finger widths wide counts floor(w + 0.3) fingers (roots look wider)
GROUP_WIDTH = 0.45   # width of one finger within a block of touching fingers (4 together span about the palm)
BLOCK_FINGER = 0.34  # a long block of fingers held together counts floor(width / this r) (1-4): as many as fit
BLOCK_FINE_ELONG = 0.95  # ... long: at least this many times as long as wide and reaching BLOCK_FINE_LEN r beyond
BLOCK_FINE_LEN = 1.9     # the palm's end (or found by the wrist's second look); else round(width / GROUP_WIDTH)
BLOCK_START = 1.0    # along the hand axis the palm ends about here; body beyond it is a block of fingers
BLOCK_LEN = 1.0      # a block of touching fingers reaches at least this far beyond BLOCK_START
BLOCK_FAR = 3.8     # a block reaching farther than this from the palm centre is the hand beyond a forearm circle
BLOCK_NEAR_ENTRY = 2.0  # ... when that circle lies this near the arm's entry (the forearm is widest near the camera)
BLOCK_RELOCATE = 1.6  # ... the palm is then the widest point within this many r of the block's far end
BLOCK_PALM_MIN = 0.4  # ... when it is at least this wide (x the forearm circle's radius)
KNUCKLE_SHIFT = 1.0  # the palm's end moves down by at most this (r) when the wrist lies far below the circle
KNUCKLE_BASE = (0.0, 0.5)  # ... that block counts by its width over this part of its length from its base
KNUCKLE_NARROW = 0.85  # ... and when its middle is narrower than this many palm widths (2 r)
WRIST_DROP = 0.75    # ... the wrist: the first slice below the palm narrower than this many palm widths (2 r)
BLOCK_ELONG = 0.75   # ... and is at least this many times as long (beyond BLOCK_START) as it is wide
BLOCK_VS_TIPS = 0.72  # ... and at least this fraction of the farthest separate fingertip's distance (0.75 -> 0.72:
#                       real photos 21 -> 22/24 counts: a five whose index and middle held together reach 0.736 of
#                       the farthest tip; silhouettes 8985 -> 8982/9724, implied posture 8251 -> 8258)
WRIST_FINGERS = 3    # without an arm entry, this many clear fingers tell the wrist direction (opposite them)
PALM_FROM_WRIST = 1.4  # the palm centre lies this far above the wrist (narrowest slice below the palm)
PALM_WRIST_NARROW = 0.85  # ... when that slice is narrower than this many palm widths (2 r)
MAX_FINGER_ANGLE = 140.0  # no finger points further back towards the wrist than this (degrees from the axis; a
#                          thumb spread sideways, seen from the palm centre, reaches ~135 deg)
ENTRY_BAND = 0.4     # the arm "enters" through a border when a wide run lies within this many r of it
ENTRY_DEPTH = 0.8    # ... and the hand covers most of that run's span this many r further in
ENTRY_GAP = 0.25     # ... counting runs split by gaps narrower than this many r as one
SIDE_PRIOR = {"bottom": 1.0, "side": 0.75, "top": 0.35}  # where arms enter the picture
MIN_COMPONENT = 0.06  # protrusions smaller than this * r^2 are noise
PIECE_GAP = 0.7      # pieces of the mask this near the hand (r) belong to it (fingers cut off by an occluder)
PIECE_WIDTH_MAX = 0.7  # ... when finger-like: at most this wide (r), PIECE_ELONG times as long as wide, and
PIECE_ELONG = 1.8    # ... pointing at the palm centre (long axis within 30 degrees of the radial direction)
PALM_PART = 0.72     # with an arm entry: the parts at least this wide (x the widest, r) are palm candidates; the one
#                      farthest from the entry is the palm
HINT_JUMP = 2.0      # a caller's palm hint: used when the chosen palm circle lies further than this (r) from it ...
HINT_NEAR = 1.5      # ... and a wide part's centre lies within this (r) of it
SIDE_ANGLE = 90.0    # a lone finger pointing further than this from the hand axis (sideways or back) can only be
SIDE_TIP_MIN = 2.0   # the thumb, and it counts only when its tip reaches this far (r): a thumb lying across a fist
#                      sticks out sideways too, but stays near the palm
FOLDED_TIP = 0.58    # of exactly three separate single fingers, the one with the nearest tip is a folded thumb (or
FOLDED_LEN = 0.5     # a curled finger) showing at the side when its tip lies nearer to c than FOLDED_TIP x the nearer
#                      of the other two tips and it is shorter than FOLDED_LEN x the shorter of the other two fingers


@dataclass
class Hand:
    """One detected hand. Coordinates are pixels (u right, v down) of the image passed to the detector."""
    contour: np.ndarray
    bbox: tuple
    area: float
    palm_center: tuple
    palm_radius: float
    fingertips: list = field(default_factory=list)
    fingertip_names: list = field(default_factory=list)   # 'thumb' / 'finger' / 'fingers' per tip
    thumb_index: int | None = None
    valleys: list = field(default_factory=list)
    extended_fingers: int = 0
    posture: str = "other"
    confidence: float = 0.0
    handedness: str = "unknown"
    direction: tuple = (0.0, -1.0)        # unit vector wrist -> fingers
    wrist: tuple | None = None             # point on the wrist cut line
    score: float = 0.0                     # hand-likeness of the blob (detector's candidate score)
    details: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        r = lambda v: round(float(v), 2)  # noqa: E731
        return {
            "posture": self.posture,
            "extended_fingers": int(self.extended_fingers),
            "confidence": round(float(self.confidence), 3),
            "bbox": [int(v) for v in self.bbox],
            "palm_center": [r(self.palm_center[0]), r(self.palm_center[1])],
            "palm_radius": r(self.palm_radius),
            "fingertips": [[r(u), r(v)] for (u, v) in self.fingertips],
            "handedness": self.handedness,
            "thumb_index": self.thumb_index,
            "direction": [round(float(self.direction[0]), 4), round(float(self.direction[1]), 4)],
            "valleys": [[r(u), r(v)] for (u, v) in self.valleys],
            "area": r(self.area),
        }

    def scaled(self, s: float) -> "Hand":
        """A copy with all image coordinates multiplied by ``s`` (work resolution -> full resolution)."""
        sc = lambda p: (p[0] * s, p[1] * s)  # noqa: E731
        x, y, w, h = self.bbox
        return Hand(
            contour=np.round(self.contour.astype(np.float64) * s).astype(np.int32),
            bbox=(int(round(x * s)), int(round(y * s)), int(round(w * s)), int(round(h * s))),
            area=self.area * s * s, palm_center=sc(self.palm_center), palm_radius=self.palm_radius * s,
            fingertips=[sc(p) for p in self.fingertips], fingertip_names=list(self.fingertip_names),
            thumb_index=self.thumb_index, valleys=[sc(p) for p in self.valleys],
            extended_fingers=self.extended_fingers, posture=self.posture, confidence=self.confidence,
            handedness=self.handedness, direction=self.direction,
            wrist=None if self.wrist is None else sc(self.wrist), score=self.score, details=dict(self.details))


def _unit(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    n = float(np.hypot(v[0], v[1]))
    return v / n if n > 1e-9 else np.array([0.0, 1.0])


def _ang(a, b) -> float:
    """Signed angle from a to b (radians, image coords)."""
    return math.atan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1])


def _runs(line: np.ndarray) -> list:
    """(start, end) index pairs of the True runs of a 1-D array."""
    v = np.concatenate([[0], (np.asarray(line) > 0).astype(np.int8), [0]])
    d = np.diff(v)
    return list(zip((d == 1).nonzero()[0], (d == -1).nonzero()[0]))


def _circular_runs(on: np.ndarray) -> list:
    """Runs of True in a circular 1-D array as (start, length)."""
    n = len(on)
    if on.all():
        return [(0, n)]
    if not on.any():
        return []
    k = int(np.argmin(on))  # rotate so that index 0 is False
    rot = np.roll(on, -k)
    return [((a + k) % n, b - a) for a, b in _runs(rot)]


def _nz(a: np.ndarray):
    """``a.nonzero()`` of a 2-D 0/1 uint8 or bool array: (rows, columns) as intp, in the same (row-major) order,
    from ``cv2.findNonZero`` (~1.5x cheaper)."""
    p = cv2.findNonZero(a.view(np.uint8))
    if p is None:
        e = np.zeros(0, np.intp)
        return e, e.copy()
    p = p.reshape(-1, 2)
    return p[:, 1].astype(np.intp), p[:, 0].astype(np.intp)


def _label_groups(labs: np.ndarray) -> tuple:
    """(order, group starts, group labels) of ``labs`` sorted by label (stable): for :func:`_label_max`."""
    o = np.argsort(labs, kind="stable")
    ls = labs[o]
    starts = np.flatnonzero(np.concatenate(([True], ls[1:] != ls[:-1]))) if len(ls) else np.zeros(0, np.intp)
    return o, starts, ls[starts]


def _label_max(groups: tuple, vals: np.ndarray, out: np.ndarray, ufunc=np.maximum) -> np.ndarray:
    """``ufunc.at(out, labs, vals)`` (max or min) for the ``groups`` of ``labs`` (:func:`_label_groups`): the same
    values from ``ufunc.reduceat`` over the label-sorted values (ufunc.at costs ~80 ns per element: worth it for
    the bridge cut's strand pixels; the few hundred residual pixels of a blob's fingers stay with ufunc.at - the
    sort's fixed cost made analyse_mask 1-3 % slower there)."""
    o, starts, at = groups
    if len(starts):
        out[at] = ufunc(out[at], ufunc.reduceat(vals[o], starts))
    return out


def cc_stats(m: np.ndarray, connectivity: int = 8):
    """``cv2.connectedComponentsWithStats(m, connectivity=...)`` with uint16 labels when they fit (fewer pixels
    than 65536, so fewer labels): OpenCV's int32-label path with statistics is the slow one (8-connected ~30-40 %
    faster); labels, stats and centroids are the same. Used here and by the tracker's depth split."""
    if m.size < 65536:
        return cv2.connectedComponentsWithStats(m, connectivity=connectivity, ltype=cv2.CV_16U)
    return cv2.connectedComponentsWithStats(m, connectivity=connectivity)


def _arm_entry(m: np.ndarray, r: float, ox: int, oy: int, iw: int, ih: int):
    """(run length, point) of the widest single run of hand pixels within a thin band along a true image border:
    one wide run is the wrist or forearm entering the picture; fingers cut by a border give several thin runs.
    None when the hand does not touch a border that way."""
    H, W = m.shape
    band = max(2, int(round(ENTRY_BAND * r)))
    best = None

    def scan(idx: list, horizontal: bool, weight: float, inward: int = 0) -> None:
        # all runs of the given rows (horizontal) or columns at once. Arms come into view from below far more
        # often than from the sides or the top (a user facing the camera, a head-mounted camera): a side prior
        # weighs the run lengths so that knuckles touching the top border do not pass for the wrist.
        nonlocal best
        if not idx:
            return
        lines = m[idx, :] if horizontal else m[:, idx].T
        z = np.zeros((lines.shape[0], lines.shape[1] + 2), np.int8)
        z[:, 1:-1] = lines
        d = z[:, 1:] - z[:, :-1]   # (np.diff without its wrapper)
        # (each line's changes alternate start, end in row-major order: one nonzero gives both)
        rows_, cols_ = d.nonzero()
        if len(cols_) == 0:
            return
        si, sj, ej = rows_[0::2], cols_[0::2], cols_[1::2]
        if len(sj) > 1:
            # runs split by gaps narrower than ENTRY_GAP r are one (a ragged arm with holes; spread fingers cut by
            # the border leave wider gaps)
            keep = np.ones(len(sj), bool)
            join = (si[1:] == si[:-1]) & (sj[1:] - ej[:-1] <= ENTRY_GAP * r)
            if join.any():
                sj = sj.copy()
                for q in join.nonzero()[0]:   # forwards: chains of runs join into one
                    sj[q + 1] = sj[q]
                    keep[q] = False
                si, sj, ej = si[keep], sj[keep], ej[keep]
        ln = ej - sj
        if inward:
            # an arm crosses the border: the hand still covers most of the run's span ENTRY_DEPTH r further in;
            # a finger lying along the border (a thumb beside it) does not
            # (all wide runs at once: hand pixels of each run's span on its deeper line from prefix sums; the
            # mask is 0/1, so "fewer than half covered" is 2 * count < span, = the mean below 0.5)
            qs = (ln >= 0.7 * r).nonzero()[0]
            if len(qs):
                dls = np.asarray(idx)[si[qs]] + inward * int(round(ENTRY_DEPTH * r))
                ok = (dls >= 0) & (dls < (H if horizontal else W))
                qs, dls = qs[ok], dls[ok]
                if len(qs):
                    deep = m[dls, :] if horizontal else m[:, dls].T
                    pre = np.zeros((len(qs), deep.shape[1] + 1), np.int64)
                    deep.cumsum(axis=1, out=pre[:, 1:])
                    rows = np.arange(len(qs))
                    cnt = pre[rows, ej[qs]] - pre[rows, sj[qs]]
                    ln = ln.copy()
                    ln[qs[2 * cnt < ej[qs] - sj[qs]]] = 0
        k = int(ln.argmax())
        if best is None or ln[k] * weight > best[2]:
            mid = 0.5 * (sj[k] + ej[k] - 1)
            line = float(idx[si[k]])
            pt = (mid, line) if horizontal else (line, mid)
            best = (int(ln[k]), np.array(pt), float(ln[k]) * weight)

    offs = sorted({0, band // 3, (2 * band) // 3, band})
    if oy <= band:
        scan([d - oy for d in offs if 0 <= d - oy < H], True, SIDE_PRIOR["top"], 1)
    if oy + H >= ih - band:
        scan([ih - 1 - d - oy for d in offs if 0 <= ih - 1 - d - oy < H], True, SIDE_PRIOR["bottom"], -1)
    if ox <= band:
        scan([d - ox for d in offs if 0 <= d - ox < W], False, SIDE_PRIOR["side"], 1)
    if ox + W >= iw - band:
        scan([iw - 1 - d - ox for d in offs if 0 <= iw - 1 - d - ox < W], False, SIDE_PRIOR["side"], -1)
    def corner(row: int, col: int, rdir: int, cdir: int, weight: float) -> None:
        # an arm leaving through a corner of the picture leaves a short run on each of the two borders; the cut
        # is the chord between their far ends (as wide as the arm however the two runs share it)
        nonlocal best
        if not (0 <= row < H and 0 <= col < W) or not m[row, col]:
            return
        sa = m[row, col::rdir]
        sb = m[row::cdir, col]
        a = int(sa.argmin()) if not sa.all() else len(sa)
        b = int(sb.argmin()) if not sb.all() else len(sb)
        if a < 2 or b < 2:
            return
        chord = math.hypot(a, b)
        if best is not None and chord * weight <= best[2]:
            return
        p1, p2 = np.array([col + rdir * (a - 1), row], np.float64), np.array([col, row + cdir * (b - 1)], np.float64)
        nrm = _unit([p2[1] - p1[1], p1[0] - p2[0]])
        if nrm[0] * rdir + nrm[1] * cdir < 0:
            nrm = -nrm
        inside = 0
        for t in (0.25, 0.5, 0.75):
            q = p1 + t * (p2 - p1) + nrm * ENTRY_DEPTH * r
            qx, qy = int(round(q[0])), int(round(q[1]))
            inside += int(0 <= qx < W and 0 <= qy < H and m[qy, qx] > 0)
        if inside >= 2:
            best = (int(round(chord)), 0.5 * (p1 + p2), chord * weight)

    top, bottom, left, right = -oy, ih - 1 - oy, -ox, iw - 1 - ox
    side_bottom = 0.5 * (SIDE_PRIOR["bottom"] + SIDE_PRIOR["side"])
    side_top = 0.5 * (SIDE_PRIOR["top"] + SIDE_PRIOR["side"])
    corner(bottom, left, 1, -1, side_bottom)
    corner(bottom, right, -1, -1, side_bottom)
    corner(top, left, 1, 1, side_top)
    corner(top, right, -1, 1, side_top)
    if best is None or best[0] < 0.7 * r:
        return None
    return best[:2]


def _component(m: np.ndarray):
    """(filled mask of the largest component with the small pieces right next to it, pieces mask or None, raw
    label data) — holes are filled; returns None when nothing usable is left."""
    cs, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not cs:
        return None
    if len(cs) == 1:
        # one piece (the common case): no labelling needed
        filled = np.zeros(m.shape, np.uint8)   # (m is 0/1 uint8)
        cv2.drawContours(filled, cs, -1, 1, -1)
        return filled, float(cv2.countNonZero(m)), (2, None, None, None, 1)
    n, lab, stats, cents = cc_stats(m)
    if n < 2:
        return None
    main = 1 + int(stats[1:, cv2.CC_STAT_AREA].argmax())
    mm = (lab == main).view(np.uint8) if n > 2 else m   # (a 0/1 view of the bool array: no copy)
    cs, _ = cv2.findContours(mm, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not cs:
        return None
    cnt = max(cs, key=cv2.contourArea)
    raw_area = float(mm.sum())
    filled = np.zeros_like(mm)
    cv2.drawContours(filled, [cnt], -1, 1, -1)
    return filled, raw_area, (n, lab, stats, cents, main)


def analyse_mask(mask: np.ndarray, offset=(0, 0), image_size=None, give_up=None, palm_hint=None) -> Hand | None:
    """Features of the single hand in ``mask`` (non-zero = hand; the largest component is used, with small pieces
    right next to it, e.g. fingertips cut off by an occluder).

    ``mask`` may be a crop of a larger image: ``offset`` (x0, y0) is its position and ``image_size`` (w, h) the
    size of the whole image, so that only the true image borders count as the place the arm enters. The mask is
    cropped to the hand and resampled so that the palm radius is about ``WORK_RADIUS`` pixels (small masks are
    enlarged with smoothing, big ones reduced), so the rules below see the same shape at any input resolution.

    ``give_up(r, area_ratio)``, when given, is asked once the palm circle is known, with bounds of what the hand
    would report: ``r`` >= its ``palm_radius`` and ``area_ratio`` <= its ``details["area_ratio"]`` (the later steps
    only ever move the circle to a smaller one; both in the same expressions as reported). When it answers True,
    None is returned at once: a caller that would reject the hand for those values anyway (a palm too small, a
    blob far from compact: thin strands of noise enlarged up to 6x cost several ms) saves the rest of the work.

    ``palm_hint`` (u, v), in the same pixels as ``offset``: where the caller last saw this hand's palm centre (a
    tracker). When the palm circle the rules choose lies more than ``HINT_JUMP`` palm radii from it, the wide part
    (step 1) nearest to the hint is the palm instead, if its centre is within ``HINT_NEAR`` r of the hint: the
    other hand's fist over the palm leaves the fingers held together as the widest part, far from the wrist."""
    m = np.asarray(mask)
    if m.ndim == 3:
        m = m.max(axis=2)
    if m.ndim != 2 or m.shape[0] < 3 or m.shape[1] < 3:
        return None
    m = m.astype(bool).view(np.uint8) if m.dtype != np.uint8 or m.max() > 1 else np.ascontiguousarray(m)
    npx = cv2.countNonZero(m)
    if npx < 6:
        return None
    H0, W0 = m.shape
    ox, oy = offset
    iw, ih = image_size if image_size is not None else (W0, H0)
    x, y, w, h = cv2.boundingRect(m)
    g = 2
    x0, y0, x1, y1 = max(0, x - g), max(0, y - g), min(W0, x + w + g), min(H0, y + h + g)
    m = m[y0:y1, x0:x1]
    ox, oy = ox + x0, oy + y0
    # palm radius at the input scale (on a reduced copy when the crop is big)
    f = max(1, int(math.ceil(max(m.shape) / 160.0)))
    m255 = None
    if f == 1:
        q = m
    else:
        m255 = m * 255
        q = (cv2.resize(m255, (max(3, m.shape[1] // f), max(3, m.shape[0] // f)),
                        interpolation=cv2.INTER_AREA) >= 128).view(np.uint8)
    r_in = float(cv2.minMaxLoc(cv2.distanceTransform(cv2.copyMakeBorder(q, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0),
                                                     cv2.DIST_L2, 3))[1]) * f
    if r_in < 1.5 or npx < 30:
        return None  # too small to be a hand (a palm needs a few pixels of radius)
    s = min(max(WORK_RADIUS / r_in, 1.0 / 16), 6.0)   # (np.clip of a scalar, without its ~10 us)
    if 0.8 <= s <= 1.25:
        s = 1.0
    if s != 1.0:
        nw, nh = max(3, int(round(m.shape[1] * s))), max(3, int(round(m.shape[0] * s)))
        if m255 is None:
            m255 = m * 255
        if s > 1.0:
            up = cv2.resize(m255, (nw, nh), interpolation=cv2.INTER_LINEAR)
            k = 2 * int(round(0.5 * s)) + 1
            up = cv2.GaussianBlur(up, (k, k), 0)
            mn = (up >= 128).view(np.uint8)
        else:
            mn = (cv2.resize(m255, (nw, nh), interpolation=cv2.INTER_AREA) >= 128).view(np.uint8)
        sx, sy = nw / float(m.shape[1]), nh / float(m.shape[0])
    else:
        mn, sx, sy = m, 1.0, 1.0
    # image border positions in the analysis frame
    gu = None if give_up is None else (lambda r_, ar_: give_up(r_ / sx, ar_))   # (r / 1.0 == r: as reported)
    hint = None if palm_hint is None else ((float(palm_hint[0]) - ox) * sx, (float(palm_hint[1]) - oy) * sy)
    hand = _analyse(mn, ox * sx, oy * sy, iw * sx, ih * sy, give_up=gu, hint=hint)
    if TOP_ENTRY_RECHECK and hand is not None and hand.extended_fingers == 0 and hand.details.get("top_entry"):
        # an "arm" through the top border (the least likely side) with nothing sticking out may be fingers leaving
        # the picture, the real arm cut inside it (a sleeve): analysed again without that entry, kept when two or
        # more fingers then stand out towards the top
        h2 = _analyse(mn, ox * sx, oy * sy, iw * sx, ih * sy, no_top_entry=True, give_up=gu, hint=hint)
        if h2 is not None and h2.extended_fingers >= 2:
            hand = h2
    if hand is None:
        return None
    if s != 1.0:
        hand = _rescale(hand, sx, sy)
    hand.details["scale"] = (sx, sy)
    return hand


def _rescale(hand: Hand, sx: float, sy: float) -> Hand:
    """Analysis frame -> input frame (pixel centres map exactly: u_in = (u + 0.5) / sx - 0.5)."""
    tf = lambda p: ((p[0] + 0.5) / sx - 0.5, (p[1] + 0.5) / sy - 0.5)  # noqa: E731
    x, y, w, h = hand.bbox
    x0, y0 = tf((x, y))
    out = Hand(contour=((hand.contour.astype(np.float64) + 0.5) / np.array([sx, sy]) - 0.5).round().astype(np.int32),
               bbox=(int(round(x0)), int(round(y0)), max(1, int(round(w / sx))), max(1, int(round(h / sy)))),
               area=hand.area / (sx * sy), palm_center=tf(hand.palm_center), palm_radius=hand.palm_radius / sx,
               fingertips=[tf(p) for p in hand.fingertips], fingertip_names=list(hand.fingertip_names),
               thumb_index=hand.thumb_index, valleys=[tf(p) for p in hand.valleys],
               extended_fingers=hand.extended_fingers, posture=hand.posture, confidence=hand.confidence,
               handedness=hand.handedness, direction=hand.direction,
               wrist=None if hand.wrist is None else tf(hand.wrist), score=hand.score, details=dict(hand.details))
    return out


def _band_runs(xs: np.ndarray, ys: np.ndarray, dfb: np.ndarray, length: float, r: float) -> int:
    """Largest number of separate pieces of a residual component within bands of distance from the body at 35 %,
    55 % and 75 % of its length (0.15 r thick; pieces smaller than 0.02 r^2 ignored); stops at 4 (the most a
    component counts)."""
    x0, y0 = int(xs.min()), int(ys.min())
    sub = np.zeros((int(ys.max()) - y0 + 1, int(xs.max()) - x0 + 1), np.uint8)
    d = dfb[ys, xs]
    best = 1
    for q in (0.35, 0.55, 0.75):
        lo = q * length
        on = (d >= lo) & (d < lo + max(0.15 * r, 1.5))
        if not on.any():
            continue
        sub[:] = 0
        sub[ys[on] - y0, xs[on] - x0] = 1
        k, _, st, _ = cc_stats(sub)
        best = max(best, int(np.count_nonzero(st[1:, cv2.CC_STAT_AREA] >= max(2.0, 0.02 * r * r))))
        if best >= 4:
            break   # (the caller counts at most 4)
    return best


def _part_centres(dt, labw, stw, k):
    """(centre [x, y], inscribed radius) of each wide part 1..k-1: the distance transform's maximum inside it."""
    out = []
    for q in range(1, k):
        x_, y_, w_, h_, _a = stw[q]
        sub = np.where(labw[y_:y_ + h_, x_:x_ + w_] == q, dt[y_:y_ + h_, x_:x_ + w_], 0)
        _, rv, _, loc = cv2.minMaxLoc(sub)
        out.append((np.array([loc[0] + x_, loc[1] + y_], np.float64), float(rv)))
    return out


def _wide_parts(dt, r):
    """(count + 1, labels, stats) of the parts at least PALM_PART r wide; labels and stats only when there are
    two or more (the common single part costs one label pass without statistics)."""
    wide = (dt >= PALM_PART * r).view(np.uint8)
    k, labw = cv2.connectedComponents(wide, connectivity=8)
    if k <= 2:
        return k, None, None
    k, labw, stw, _ = cc_stats(wide)
    return k, labw, stw


def _palm_by_fingers(m, dt, r, labw, stw, k):
    """(centre, radius) of the wide part (component of ``labw``) nearest to the longest finger-like residual of
    the hand opened with a disc of OPEN_R r, or None when nothing sticks out FINGER_LEN r."""
    ko = max(1, int(round(OPEN_R * r)))
    core = (dt > ko).view(np.uint8)
    d_core = cv2.distanceTransform(1 - core, cv2.DIST_L2, 3)
    res = ((m > 0) & (d_core > ko + SPLIT * r)).view(np.uint8)
    n, lab, st, cen = cc_stats(res)
    if n < 2:
        return None
    ys, xs = _nz(res)
    length = np.zeros(n)
    np.maximum.at(length, lab[ys, xs], d_core[ys, xs] - ko)
    length[st[:, cv2.CC_STAT_AREA] < MIN_COMPONENT * r * r] = 0
    length[0] = 0
    j = int(length.argmax())
    if length[j] < FINGER_LEN * r:
        return None
    best = None
    for pc, rv in _part_centres(dt, labw, stw, k):
        d = float(np.hypot(*(pc - cen[j])))
        if best is None or d < best[0]:
            best = (d, pc, float(rv))
    return best[1], best[2]


def _wrist_from_fingers(resb, dfb, c, r, min_fingers, keep=None):
    """Unit vector palm -> wrist opposite the mean direction of the clear fingers, or None (too few). ``resb``: the
    hand's pixels outside the body and at least SPLIT r away from it (bool). ``keep`` (a list) receives the
    labelling and the pixel coordinates, (k, labels, stats, ys, xs), for the caller to reuse."""
    res = resb.view(np.uint8)
    k, lab, st, _ = cc_stats(res)
    ys, xs = _nz(res)
    if keep is not None:
        keep.append((k, lab, st, ys, xs))
    if k < 3:
        return None
    labs = lab[ys, xs]
    length = np.zeros(k)
    np.maximum.at(length, labs, dfb[ys, xs])
    dc = np.hypot(xs - c[0], ys - c[1])
    far = np.zeros(k)
    np.maximum.at(far, labs, dc)
    dirs = []
    sx = sy = None
    for j in range(1, k):
        a = float(st[j, cv2.CC_STAT_AREA])
        L = float(length[j])
        if L < FINGER_LEN * r or far[j] < TIP_MIN * r or a < MIN_COMPONENT * r * r:
            continue
        if L < FINGER_ELONG * a / max(L - SPLIT * r, 0.5):
            continue
        if sx is None:  # per-component coordinate sums (integers: exact in float64, so the means are unchanged)
            sx = np.bincount(labs, weights=xs, minlength=k)
            sy = np.bincount(labs, weights=ys, minlength=k)
            cnt = np.bincount(labs, minlength=k)
        dirs.append(_unit([float(sx[j] / cnt[j] - c[0]), float(sy[j] / cnt[j] - c[1])]))
    if len(dirs) < min_fingers:
        return None
    mean = np.sum(dirs, axis=0)
    if np.hypot(*mean) < 0.5 * len(dirs):
        return None  # fingers all around (no consistent direction)
    return -_unit(mean)


def _slice_widths(m: np.ndarray, along: np.ndarray, r: float, a: float, b: float, n: int):
    """The hand's width (px) in ``n`` slices 0.1 r thick from ``a`` r to ``b`` r along the wrist direction (``m``:
    the 0/1 hand, ``along``: each pixel's distance along that direction from the palm circle's centre), or None
    with fewer than 10 pixels there."""
    step = 0.1 * r
    t = along[m.view(np.bool_)]   # (m is 0/1)
    t = t[(t >= a * r) & (t < b * r)]
    if len(t) < 10:
        return None
    return np.bincount(((t - a * r) / step).astype(np.intp), minlength=n)[:n] / step


def _wrist_drop(m: np.ndarray, along: np.ndarray, r: float, t_entry: float):
    """Distance (px along the wrist direction from the circle's centre) of the wrist below a palm circle that sits
    high: the first 0.1 r slice 0.6-3.5 r towards the arm narrower than WRIST_DROP palm widths (2 r) after which the
    forearm stays that narrow (median of the slices up to 1.5 r further) and goes on at least 1 r to where it
    enters the picture (``t_entry``, px along the same axis). None without such a wrist (no arm entering the
    picture, an arm as wide as the hand, the end of the blob)."""
    step = 0.1 * r
    hist = _slice_widths(m, along, r, 0.6, 5.1, 45)
    if hist is None:
        return None
    lim = WRIST_DROP * 2.0 * r
    narrow = (hist[:30] < lim).nonzero()[0]
    if not len(narrow):
        return None
    i = int(narrow[0])
    ti = 0.6 * r + (i + 0.5) * step
    beyond = hist[i:i + 15]
    if t_entry - ti < 1.0 * r or np.median(beyond) >= lim or beyond.min() < 0.4 * r:
        return None
    return ti


def _wrist_position(m: np.ndarray, along: np.ndarray, r: float):
    """Distance (px, along the wrist direction from the palm circle's centre) of the wrist: the narrowest slice
    of the hand 0.6-2.4 r towards the arm, when it is clearly narrower than the palm and the arm continues beyond
    it; None otherwise (no forearm in view)."""
    step = 0.1 * r
    hist = _slice_widths(m, along, r, 0.4, 2.8, 24)   # width per slice, px
    if hist is None:
        return None
    lo, hi = 2, 20   # slices 0.6 r .. 2.4 r
    i = lo + int(hist[lo:hi].argmin())
    if i in (lo, hi - 1) or hist[i] > PALM_WRIST_NARROW * 2.0 * r or hist[min(23, i + 3)] < 0.5 * r:
        return None
    return 0.4 * r + (i + 0.5) * step


def _analyse(m: np.ndarray, ox: float, oy: float, iw: float, ih: float, force=None,
             no_top_entry: bool = False, give_up=None, hint=None) -> Hand | None:
    m_in = m
    comp = _component(m)
    if comp is None:
        return None
    m, raw_area, (n, lab, stats, cents, main) = comp
    area0 = float(cv2.countNonZero(m))   # (m is 0/1)
    hole_frac = 1.0 - raw_area / max(area0, 1.0)
    if area0 < 20:
        return None
    H, W = m.shape
    # 1. palm circle: distance-transform maximum (the image border counts as background, so the forearm
    # entering from a border is no wider than it is and the palm — the widest part of the hand — wins)
    dt = cv2.distanceTransform(cv2.copyMakeBorder(m, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0), cv2.DIST_L2, 3)
    dt = dt[1:-1, 1:-1]
    _, r, _, cmax = cv2.minMaxLoc(dt)
    r = float(r)
    r0 = r
    if r < 1.5:
        return None
    c = np.array(cmax, np.float64)
    if give_up is not None and give_up(r, area0 / (math.pi * r * r)):
        # (every later palm circle - a wide part, the palm by the fingers, the relocated one - is at most this big:
        # the reported radius is at most r and the area ratio at least this one)
        return None
    entry = _arm_entry(m, r, int(round(ox)), int(round(oy)), int(round(iw)), int(round(ih)))
    top_entry = entry is not None and entry[1][1] + oy <= max(2, int(round(ENTRY_BAND * r))) + 0.5
    if top_entry and no_top_entry:
        entry = None
    if force is not None:
        c, r = force   # (second pass: the palm found inside a "finger block" that reached too far, below)
    elif entry is not None:
        # the palm is the wide part farthest from where the arm enters the picture (not the forearm near the
        # camera, which can be as wide as the palm)
        k, labw, stw = _wide_parts(dt, r)
        if k > 2:
            best = None
            for pc, rv in _part_centres(dt, labw, stw, k):
                d_entry = float(np.hypot(*(pc - entry[1])))
                if best is None or d_entry > best[0]:
                    best = (d_entry, pc, float(rv))
            c, r = best[1], best[2]
    else:
        # no arm through a border (a sleeve or the frame cut it inside the picture): when the hand has two wide
        # parts, the forearm near the camera can be wider than a fist or a hand seen edge-on; the palm is the
        # wide part nearest to the longest finger (a thin part sticking out FINGER_LEN r from the opened hand)
        k, labw, stw = _wide_parts(dt, r)
        if k > 2:
            pc = _palm_by_fingers(m, dt, r, labw, stw, k)
            if pc is not None:
                c, r = pc
    hinted = False
    if hint is not None and force is None:
        hv = np.asarray(hint, np.float64)
        if float(np.hypot(*(c - hv))) > HINT_JUMP * r0:
            k, labw, stw = _wide_parts(dt, r0)
            if k > 2:
                pc, rv = min(_part_centres(dt, labw, stw, k), key=lambda q: float(np.hypot(*(q[0] - hv))))
                if float(np.hypot(*(pc - hv))) <= HINT_NEAR * r0:
                    c, r = pc, float(rv)
                    hinted = True
    pieces = None
    if n > 2:
        # pieces cut off the hand (fingers behind the other hand's finger, a gap in the mask) that lie right next
        # to it and within finger reach of the palm belong to it
        # (a piece is bridged to the hand by a band as wide as the piece, from its nearest point towards the palm
        # centre, so that a finger cut by an occluder is one finger again)
        gp = PIECE_GAP * r
        dmain = None
        for j in range(1, n):
            if j == main or stats[j, cv2.CC_STAT_AREA] < MIN_COMPONENT * r * r:
                continue
            if np.hypot(*(cents[j] - c)) > 3.5 * r:
                continue
            if dmain is None:
                dmain = cv2.distanceTransform(1 - m, cv2.DIST_L2, 3)
            x_, y_, w_, h_, _a = stats[j]
            piece = lab[y_:y_ + h_, x_:x_ + w_] == j
            dp = np.where(piece, dmain[y_:y_ + h_, x_:x_ + w_], np.inf)
            q = int(dp.argmin())
            d0 = float(dp.flat[q])
            if d0 > gp:
                continue
            wpc = 2.0 * cv2.minMaxLoc(cv2.distanceTransform(cv2.copyMakeBorder(piece.view(np.uint8), 1, 1, 1, 1,
                                                                      cv2.BORDER_CONSTANT, value=0), cv2.DIST_L2, 3))[1]
            # finger-like only: thin, elongated, its long axis pointing at the palm (a skin speck near the hand,
            # a piece of the other hand, a cuff, are not)
            pys, pxs = piece.nonzero()
            (_, _), (rw, rh), ra = cv2.minAreaRect(np.column_stack([pxs, pys]).astype(np.float32))
            long_, short_ = max(rw, rh), max(1.0, min(rw, rh))
            axis = math.radians(ra if rw >= rh else ra + 90.0)
            radial = _unit(cents[j] - c)
            if wpc > PIECE_WIDTH_MAX * r or long_ < PIECE_ELONG * short_ \
                    or abs(math.cos(axis) * radial[0] + math.sin(axis) * radial[1]) < math.cos(math.radians(30)):
                continue
            if pieces is None:
                pieces = np.zeros_like(m)
            pieces[y_:y_ + h_, x_:x_ + w_][piece] = 1
            p0 = np.array([x_ + q % w_, y_ + q // w_], np.float64)
            p1 = p0 + _unit(c - p0) * (d0 + 1.5)
            cv2.line(pieces, (int(round(p0[0])), int(round(p0[1]))), (int(round(p1[0])), int(round(p1[1]))), 1,
                     max(1, int(round(wpc))))
        if pieces is not None:
            m |= pieces

    # 2. body = the hand opened with a disc of OPEN_R r: single fingers vanish, the palm, the forearm and blocks
    # of fingers held together stay; the residual holds the fingers
    ko = max(1, int(round(OPEN_R * r)))
    # (opening by distance transforms: erode = farther than ko from the background, the image border not
    # counting as background; dilate back = within ko of the eroded set; ~3x cheaper than morphologyEx)
    bx_, by_, bw_, bh_ = cv2.boundingRect(m)   # (the hand touches the frame when its box does)
    if pieces is None and not (bx_ == 0 or by_ == 0 or bx_ + bw_ == W or by_ + bh_ == H):
        dt_in = dt   # the hand does not touch the frame: both borders are background alike
    else:
        dt_in = cv2.distanceTransform(cv2.copyMakeBorder(m, 1, 1, 1, 1, cv2.BORDER_REPLICATE), cv2.DIST_L2,
                                      3)[1:-1, 1:-1]
    mb = m.view(np.bool_)   # (m is 0/1: the hand as a bool array without a comparison pass)
    core = (dt_in > ko).view(np.uint8)
    body = ((cv2.distanceTransform(1 - core, cv2.DIST_L2, 3) <= ko) & mb).view(np.uint8) if core.any() \
        else np.zeros_like(m)
    bodyb = body.view(np.bool_)
    gx = np.arange(W, dtype=np.float32) - np.float32(c[0])
    gy = np.arange(H, dtype=np.float32) - np.float32(c[1])

    # wrist direction: towards where the arm enters the picture, else the widest part of the body beyond the
    # palm disc (the forearm), else down
    wdir = None
    if entry is not None and np.hypot(*(entry[1] - c)) > 0.5 * r:
        wdir = _unit(entry[1] - c)
    dfb = cv2.distanceTransform(1 - body, cv2.DIST_L2, 3)   # (body is uint8: 1 - body is uint8 already)
    # the residual: hand pixels outside the body, at least SPLIT r away from it (the wrist-from-fingers look and the
    # fingers below share it)
    resb = mb & ~bodyb & (dfb >= SPLIT * r)
    wff = []
    if wdir is None:
        # no arm through a border: fingers point away from the wrist — with WRIST_FINGERS or more clear fingers
        # (thin residual parts sticking out FINGER_LEN r, tips beyond TIP_MIN r) the wrist is opposite their mean
        # direction
        wdir = _wrist_from_fingers(resb, dfb, c, r, WRIST_FINGERS, keep=wff)
    if wdir is None:
        d2 = gx[None, :] ** 2 + gy[:, None] ** 2
        outb = bodyb & (d2 > (RING * r) ** 2)
        best = None
        if outb.any():
            k, lab2, st2, cen2 = cc_stats(outb.view(np.uint8))
            for j in range(1, k):
                a = float(st2[j, cv2.CC_STAT_AREA])
                if a > 0.6 * r * r and (best is None or a > best[0]):
                    best = (a, cen2[j])
        wdir = _unit(best[1] - c) if best is not None else np.array([0.0, 1.0])
    fdir = -wdir
    along = gx[None, :] * np.float32(wdir[0]) + gy[:, None] * np.float32(wdir[1])   # towards the wrist
    handside = along <= WRIST_CUT * r

    # 3a. single fingers (or a few touching ones): residual pixels at least SPLIT r away from the body (this
    # drops slivers along the edge and separates spread fingers joined by webbing)
    res = (resb & handside).view(np.uint8)
    fingers = []
    protrusions = []
    if wff and cv2.countNonZero(res) == len(wff[0][3]):
        # (the forearm cut removed no residual pixel: res == resb, whose labelling the wrist look made)
        k, lab4, st4, ys, xs = wff[0]
    else:
        ys, xs = _nz(res)
        k = lab4 = st4 = None
    if len(ys):
        if lab4 is None:
            k, lab4, st4, _ = cc_stats(res)
        labs = lab4[ys, xs]
        dd = dfb[ys, xs]
        rx, ry = xs - c[0], ys - c[1]
        dc = np.sqrt(rx * rx + ry * ry)
        # pixels grouped by component (and by distance from c within it): each component is one slice; its last
        # pixel is the tip (farthest from c), its length the largest distance from the body
        order_ = np.lexsort((dc, labs))
        starts = labs[order_].searchsorted(np.arange(1, k + 1))
        length = np.zeros(k)
        length[1:] = np.maximum.reduceat(dd[order_], starts[:-1]) if k > 1 else []
        t_ = max(0.15 * r, 1.5)
        for j in range(1, k):
            a = float(st4[j, cv2.CC_STAT_AREA])
            if a < MIN_COMPONENT * r * r:
                continue
            L = float(length[j])
            sel_j = order_[starts[j - 1]:starts[j]]
            i = int(sel_j[-1])
            tv = np.array([rx[i], ry[i]])
            ang_s = _ang(fdir, tv)
            ang = abs(ang_s)
            width = a / max(L - SPLIT * r, 0.5)
            protrusions.append((round(L / r, 2), round(float(dc[i] / r), 2), round(math.degrees(ang)),
                                round(width / r, 2)))
            if L < FINGER_LEN * r or dc[i] < TIP_MIN * r or ang > math.radians(MAX_FINGER_ANGLE):
                continue
            if L < FINGER_ELONG * width:
                continue  # short and wide: a knuckle or a bulge, not a finger
            # the width across the finger(s) away from the rounded tip: the length of the level curves of the
            # distance from the body at 25-45 % of the length (area / length underestimates short ones)
            dj = dd[sel_j]
            # (as one count of [a, a + t_): the pixels >= a + t_ are a subset of those >= a)
            bw = [float(np.count_nonzero((dj >= q * L) & (dj < q * L + t_))) / t_ for q in (0.25, 0.45)]
            width = max(width, 0.5 * (bw[0] + bw[1]))
            fingers.append({"n": 1, "tip": np.array([xs[i], ys[i]], np.float64), "dtip": float(dc[i]), "len": L,
                            "width": width, "sel": sel_j, "kind": "residual",
                            "angle": ang_s})
        pts_res = (xs, ys, rx, ry, dc)
        if len(fingers) == 1 and abs(fingers[0]["angle"]) > math.radians(SIDE_ANGLE) \
                and fingers[0]["dtip"] < SIDE_TIP_MIN * r:
            fingers = []  # the only protrusion points sideways and stays near the palm: a thumb along a fist
        # touching fingers count by width, in finger widths measured on this hand when two or more fingers stand
        # apart (fingers are thinner relative to the palm on some hands), else FINGER_WIDTH
        ws = sorted(f_["width"] for f_ in fingers)
        fw = min(max(0.5 * (ws[0] + ws[1]), 0.3 * r), FINGER_WIDTH_MAX * r) if len(ws) >= 2 else FINGER_WIDTH * r
        for f_ in fingers:
            f_["n"] = min(max(math.floor(f_["width"] / fw + WIDTH_ROUND), 1), 4)
            if f_["n"] >= 3:
                # three or more touching fingers: each takes less than a free finger's width (as in a block)
                f_["n"] = min(max(f_["n"], round(f_["width"] / (GROUP_WIDTH * r)), 1), 4)
            if f_["width"] > 1.3 * fw and f_["n"] < 4:   # (4 is the most the runs can make it)
                # a wide component: spread fingers joined near their roots split into separate runs further out;
                # count the runs crossing bands at several heights (touching fingers stay one run: width rules)
                sel = f_["sel"]
                f_["n"] = max(f_["n"], min(4, _band_runs(xs[sel], ys[sel], dfb, f_["len"], r)))
        if len(fingers) == 3 and all(f_["n"] == 1 for f_ in fingers):
            # two fingers and a stub: the protrusion with the nearest tip, shorter than FOLDED_LEN x and with its tip
            # nearer to c than FOLDED_TIP x the nearer of the other two, is a thumb folded across the palm (or a
            # curled finger) showing at the side
            srt = sorted(fingers, key=lambda f_: f_["dtip"])
            if srt[0]["dtip"] < FOLDED_TIP * srt[1]["dtip"] \
                    and srt[0]["len"] < FOLDED_LEN * min(srt[1]["len"], srt[2]["len"]):
                fingers = srt[1:]
    # 3b. a block of fingers held together: the body reaching far beyond the palm along the hand axis; it counts
    # by the width it spans
    # (the distance towards the fingers is -along: the comparisons below are written on along, exactly the same)
    b0 = BLOCK_START * r
    block = None
    reach = width = tdrop = None
    for second in (False, True):
        if second:
            # a block too short from the circle gets a second look when the circle sits high, near the knuckles
            # (fingers held together widen the top of the palm) and the arm entering the picture has a clear wrist
            # far below it: the palm then ends PALM_FROM_WRIST r above that wrist (the first slice narrower than
            # WRIST_DROP palm widths), at most KNUCKLE_SHIFT r lower than BLOCK_START r above c
            if block is not None or entry is None or reach is None or reach >= (BLOCK_START + BLOCK_LEN) * r \
                    or reach < (BLOCK_START + BLOCK_LEN - KNUCKLE_SHIFT) * r:
                break
            # (cheap test first: the hand must still be WRIST_DROP palm widths wide where the wrist would have to
            # be at least for the block to reach BLOCK_LEN r)
            t_min = PALM_FROM_WRIST * r + (BLOCK_START + BLOCK_LEN) * r - reach
            q = np.arange(-2.5 * r, 2.5 * r, 1.0)
            qx = np.rint(c[0] + wdir[0] * t_min - wdir[1] * q).astype(np.intp)
            qy = np.rint(c[1] + wdir[1] * t_min + wdir[0] * q).astype(np.intp)
            ok_ = (qx >= 0) & (qx < W) & (qy >= 0) & (qy < H)
            if np.count_nonzero(m[qy[ok_], qx[ok_]]) < WRIST_DROP * 2.0 * r:
                break
            tdrop = _wrist_drop(m, along, r, float((entry[1] - c) @ wdir))
            shift = 0.0 if tdrop is None else min(tdrop - PALM_FROM_WRIST * r, KNUCKLE_SHIFT * r)
            if shift <= 0.0:
                break
            b0 = BLOCK_START * r - shift
        bsel = (bodyb & handside & (along <= -b0)).view(np.uint8)
        if not cv2.countNonZero(bsel):
            break
        # (the reach first - the largest distance towards the fingers, -min(along) there - and the block's pixels
        # only when it is long enough to be one: the same values as from the pixel list)
        reach = -cv2.minMaxLoc(along, bsel)[0]
        far_tip = max((f_["dtip"] for f_ in fingers), default=0.0)
        # (a block far shorter than the separate fingers is the base they grow from: a long palm, curled fingers)
        if reach >= b0 + BLOCK_LEN * r and reach >= BLOCK_VS_TIPS * far_tip:
            by, bx = _nz(bsel)
            bp = -along[by, bx]   # towards the fingers
            # width measured over the middle of the block (away from the knuckles and the rounded tips)
            lo, hi = b0 + 0.25 * (reach - b0), reach - 0.25 * (reach - b0)
            mid = (bp >= lo) & (bp <= hi)
            width = float(mid.sum()) / max(hi - lo, 1.0)
            wn = width
            if second:
                # (from the knuckle line the wrist implies, the block's lower part holds the fingers at full width;
                # they taper and the little finger ends first)
                lo2, hi2 = b0 + KNUCKLE_BASE[0] * (reach - b0), b0 + KNUCKLE_BASE[1] * (reach - b0)
                wn = max(width, float(((bp >= lo2) & (bp <= hi2)).sum()) / max(hi2 - lo2, 1.0))
            if reach - b0 >= BLOCK_FINE_ELONG * width and (second or reach - b0 >= BLOCK_FINE_LEN * r):
                # (a long block is fingers: touching fingers are narrower than free ones, as many count as fit)
                nb = min(max(math.floor(wn / (BLOCK_FINGER * r)), 1), 4)
            else:
                # (a short one may be a fist's knuckles row: counted as before, by GROUP_WIDTH)
                nb = min(max(round(wn / (GROUP_WIDTH * r)), 1), 4)
        else:
            width = None
        if width is not None and second and width > KNUCKLE_NARROW * 2.0 * r:
            width = None   # (from that lower start, a "block" as wide as the palm is the palm itself)
        if width is not None and reach - b0 >= BLOCK_ELONG * width:
            # (a part beyond the palm wider than it is long is the knuckles of a fist seen from the front)
            rbx, rby = bx - c[0], by - c[1]
            dcb = np.hypot(rbx, rby)
            i = int(dcb.argmax())
            block = {"n": nb, "tip": np.array([bx[i], by[i]], np.float64), "dtip": float(dcb[i]),
                     "len": reach - b0, "width": width, "count_width": wn, "kind": "block",
                     "angle": _ang(fdir, np.array([rbx[i], rby[i]])), "pts": (bx, by, rbx, rby, dcb)}
            fingers.append(block)
            if force is None and block["dtip"] > BLOCK_FAR * r and entry is not None \
                    and float(np.hypot(*(entry[1] - c))) < BLOCK_NEAR_ENTRY * r:
                # no block of fingers reaches this far from a palm centre: the circle sits on the forearm where it
                # enters the picture (wider than a fist or an edge-on hand) and the "block" is the hand; its widest
                # point near the block's far end is the palm — analyse again from there
                far_ = bp >= reach - BLOCK_RELOCATE * r
                if far_.any():
                    vals = dt[by[far_], bx[far_]]
                    q = int(vals.argmax())
                    if vals[q] >= BLOCK_PALM_MIN * r:
                        # (kept only when fingers stand out from there: a hand cut by the border whose visible
                        # fingers form the "block" would read as a fist)
                        h2 = _analyse(m_in, ox, oy, iw, ih, no_top_entry=no_top_entry, give_up=give_up,
                                      force=(np.array([bx[far_][q], by[far_][q]], np.float64), float(vals[q])))
                        if h2 is not None and h2.extended_fingers >= 1:
                            return h2

    # tips: one per finger; a group of n touching fingers is split by angle into n tips
    tips, names, angles = [], [], []
    for fg in sorted(fingers, key=lambda f_: f_["angle"]):
        if fg["n"] == 1:
            tips.append(fg["tip"]); names.append("finger"); angles.append(fg["angle"])
            continue
        if fg["kind"] == "block":
            px, py, prx, pry, pdc = fg["pts"]
        else:
            xs_, ys_, rx_, ry_, dc_ = pts_res
            sel = fg["sel"]
            px, py, prx, pry, pdc = xs_[sel], ys_[sel], rx_[sel], ry_[sel], dc_[sel]
        far = pdc > fg["dtip"] - 0.8 * r
        px, py, prx, pry, pdc = px[far], py[far], prx[far], pry[far], pdc[far]
        a_ = np.arctan2(fdir[0] * pry - fdir[1] * prx, fdir[0] * prx + fdir[1] * pry)
        lo_, hi_ = float(a_.min()), float(a_.max()) + 1e-6
        step_ = (hi_ - lo_) / fg["n"]
        edges = [qk * step_ + lo_ for qk in range(fg["n"])] + [hi_]
        for qk in range(fg["n"]):
            s_ = (a_ >= edges[qk]) & (a_ < edges[qk + 1])
            if s_.any():
                ii = s_.nonzero()[0][int(pdc[s_].argmax())]
                tips.append(np.array([px[ii], py[ii]], np.float64)); names.append("fingers")
                angles.append(float(a_[ii]))
            else:
                tips.append(fg["tip"]); names.append("fingers"); angles.append(fg["angle"])
    count = int(min(5, sum(f_["n"] for f_ in fingers)))
    if len(tips) > 5:
        keep = sorted(np.argsort([-np.hypot(*(t - c)) for t in tips])[:5])
        tips, names, angles = [tips[i] for i in keep], [names[i] for i in keep], [angles[i] for i in keep]

    # 4. thumb and handedness: the outermost tip standing apart from the others by angle, or a lone finger
    # sticking out sideways
    thumb = None
    if len(tips) >= 2:
        order = sorted(range(len(angles)), key=angles.__getitem__)
        gaps = [angles[order[q + 1]] - angles[order[q]] for q in range(len(order) - 1)]
        g_lo, g_hi = gaps[0], gaps[-1]
        if max(g_lo, g_hi) > math.radians(28):
            thumb = int(order[0] if g_lo > g_hi else order[-1])
    elif len(tips) == 1 and abs(angles[0]) > math.radians(55):
        thumb = 0
    if thumb is not None:
        names[thumb] = "thumb"
    handed = "unknown"
    if thumb is not None:
        # palm towards the camera, fingers up: a left hand's thumb is on the image's left (negative angle)
        handed = "left" if angles[thumb] < 0 else "right"

    # 5. palm centre: the centre of the palm's own inscribed circle — the body without the forearm (beyond the
    # wrist line) and without a block of fingers (beyond the knuckle line); the whole silhouette's maximum sits
    # near the knuckles when the fingers are held together
    # (on the box of the 1.3 r disc only)
    rr = 1.3 * r
    px0, py0 = max(0, int(math.floor(c[0] - rr))), max(0, int(math.floor(c[1] - rr)))
    px1, py1 = min(W, int(math.ceil(c[0] + rr)) + 1), min(H, int(math.ceil(c[1] + rr)) + 1)
    gxs, gys = gx[px0:px1], gy[py0:py1]
    palm = bodyb[py0:py1, px0:px1] & handside[py0:py1, px0:px1] & \
        ((gxs[None, :] ** 2 + gys[:, None] ** 2) <= rr ** 2)
    if block is not None:
        palm &= along[py0:py1, px0:px1] > -(BLOCK_START * r)
    c_out = c
    if palm.any():
        dtp = cv2.distanceTransform(cv2.copyMakeBorder(palm.view(np.uint8), 1, 1, 1, 1, cv2.BORDER_CONSTANT,
                                                       value=0), cv2.DIST_L2, 3)[1:-1, 1:-1]
        _, rp, _, lp = cv2.minMaxLoc(dtp)
        if rp >= 0.6 * r:
            c_out = np.array([lp[0] + px0, lp[1] + py0], np.float64)
    # ... and when the forearm is in view with a clear wrist (the narrowest slice 0.6-2.4 r below c, narrower
    # than PALM_WRIST_NARROW palm widths, with arm beyond it), the palm centre lies PALM_FROM_WRIST r above it
    wrist = c + wdir * WRIST_CUT * r
    tw = _wrist_position(m, along, r)
    if tw is not None:
        t_now = float((c_out - c) @ wdir)
        shift = min(max(t_now - (tw - PALM_FROM_WRIST * r), -0.8 * r), 0.8 * r)
        c_out = c_out - shift * wdir
        wrist = c + wdir * tw

    # hand outline without the forearm
    hand_m = (mb & handside).view(np.uint8)
    cs, _ = cv2.findContours(hand_m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not cs:
        return None
    if len(cs) > 1:
        # the forearm cut left pieces: keep the one holding the palm (and pieces cut off the hand, see above)
        kk, lab3, st3, _ = cc_stats(hand_m)
        cl = lab3[int(c[1]), int(c[0])]
        if cl == 0:
            cl = 1 + int(st3[1:, cv2.CC_STAT_AREA].argmax())
        keep_m = (lab3 == cl).view(np.uint8)
        if pieces is not None:
            keep_m |= hand_m & pieces
        hand_m = keep_m
        cs, _ = cv2.findContours(hand_m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        if not cs:
            return None
    valleys = []
    cnt = max(cs, key=cv2.contourArea)
    if len(cnt) >= 5:
        try:
            hull = cv2.convexHull(cnt, returnPoints=False)
            defects = cv2.convexityDefects(cnt, hull) if hull is not None and len(hull) > 3 else None
        except cv2.error:
            defects = None
        if defects is not None:
            dfs = defects[:, 0]
            for s_, e_, f_, dpt in dfs[dfs[:, 3] / 256.0 > VALLEY_DEPTH * r]:   # (the depth test first, for all at once)
                p = cnt[f_, 0].astype(np.float64)
                if math.hypot(p[0] - c[0], p[1] - c[1]) < 2.2 * r \
                        and (p[0] - c[0]) * wdir[0] + (p[1] - c[1]) * wdir[1] < 0.5 * r:
                    valleys.append(p)

    off = np.array([ox, oy], np.float64)
    x, y, w, h = cv2.boundingRect(cnt)
    hand = Hand(contour=(cnt[:, 0, :] + off).round().astype(np.int32),
                bbox=(int(round(x + ox)), int(round(y + oy)), w, h),
                area=float(cv2.countNonZero(hand_m)), palm_center=tuple(c_out + off), palm_radius=r,
                fingertips=[tuple(t + off) for t in tips], fingertip_names=names, thumb_index=thumb,
                valleys=[tuple(v + off) for v in valleys], extended_fingers=count, handedness=handed,
                direction=(float(fdir[0]), float(fdir[1])), wrist=tuple(wrist + off))
    hand.details = {"palm_hint": hinted, "protrusions": protrusions,
                    "fingers": [(f_["n"], round(f_["dtip"] / r, 2), round(f_["len"] / r, 2), round(f_["width"] / r, 2),
                                 f_["kind"]) for f_ in fingers],
                    "circle_center": tuple(c + off), "entry": None if entry is None else tuple(entry[1] + off),
                    "area_ratio": area0 / (math.pi * r * r), "hole_frac": hole_frac, "mask": hand_m,
                    "block_reach": None if reach is None else round(reach / r, 2),
                    "block_width": None if width is None else round(width / r, 2),
                    "block_count_width": None if block is None else round(block["count_width"] / r, 2),
                    "wrist_along": None if tw is None else round(tw / r, 2),
                    "wrist_drop": None if tdrop is None else round(tdrop / r, 2), "block_start": round(b0 / r, 2),
                    "offset": (ox, oy), "top_entry": top_entry}
    return hand
