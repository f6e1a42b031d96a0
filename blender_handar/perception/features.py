"""Hand features from a binary mask of one hand: palm circle, wrist direction, forearm cut, fingers (tips, count,
thumb), valleys, handedness. Pure OpenCV/numpy; works at any resolution (the detector calls it on a reduced copy
and scales the results back).

Method (all lengths relative to the palm radius r, the largest inscribed circle from the distance transform):

1. Palm centre c and radius r = the distance-transform maximum (image borders count as "inside", so a hand cut
   by the border keeps its palm circle).
2. Wrist direction w: towards the blob's pixels on the image border (the arm enters from there), else towards the
   widest protrusion (the forearm), else down. Pixels further than ``WRIST_CUT`` r along w are the forearm: cut.
3. Fingers: the hand minus the disc of radius ``RING`` r leaves one component per finger or per group of touching
   fingers (plus small bumps). A component is extended when its far end lies at least ``TIP_MIN`` r from c; a group
   of touching fingers counts ``round(width / FINGER_WIDTH r)`` fingers — so an open hand with the fingers held
   together still counts as four or five by the width it spans.
4. Thumb: the outermost extended finger when it stands apart from the others by angle (or lies far to the side of
   the hand axis); handedness follows from the thumb's side, assuming the palm faces the camera.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

RING = 1.45          # palm disc removed before looking for fingers (in palm radii)
TIP_MIN = 2.05       # a finger's far end is at least this far from the palm centre
WRIST_CUT = 1.15     # pixels further than this along the wrist direction are forearm
FINGER_WIDTH = 0.55  # one finger's width in palm radii (touching fingers count by width)
THUMB_TIP_MIN = 1.8  # reach needed by a finger sticking out sideways (the thumb)
THUMB_ANGLE = 45.0   # degrees from the hand axis beyond which a finger counts as "sideways"
MAX_FINGER_ANGLE = 120.0  # no finger points further back towards the wrist than this
GROUP_WIDTH = 0.45   # width of one finger within a group of touching fingers (4 together span ~ the palm)
ROOT_SINGLE_MAX = 3.0  # the same on the innermost circle, where the roots of spread fingers merge
SINGLE_MAX = 1.8     # an arc narrower than this many finger widths is one finger
ENTRY_BAND = 0.4     # the arm "enters" through a border when a wide run lies within this many r of it
SIDE_PRIOR = {"bottom": 1.0, "side": 0.75, "top": 0.45}  # where arms enter the picture
MIN_COMPONENT = 0.06  # protrusions smaller than this * r^2 are noise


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
    return list(zip(np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]))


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


def _arc_fingers(lab: np.ndarray, j: int, c: np.ndarray, r: float, rho: float, fw: float) -> tuple[int, list]:
    """Fingers of component ``j`` crossing the circle of radius ``rho``: one per arc, or more by its width."""
    n = max(48, int(2 * math.pi * rho))
    th = np.linspace(0, 2 * math.pi, n, endpoint=False)
    x = np.round(c[0] + rho * np.cos(th)).astype(int)
    y = np.round(c[1] + rho * np.sin(th)).astype(int)
    H, W = lab.shape
    ok = (x >= 0) & (y >= 0) & (x < W) & (y < H)
    on = np.zeros(n, bool)
    on[ok] = lab[y[ok], x[ok]] == j
    total, arcs = 0, []
    step = 2 * math.pi * rho / n
    for a, ln in _circular_runs(on):
        width = ln * step
        if width < 0.18 * r:
            continue
        k = int(np.clip(np.floor(width / fw + 0.35), 1, 4))
        total += k
        arcs.append((a, ln, k, width))
    return total, arcs


_TRIG: dict = {}


def _arc_counts(lab: np.ndarray, k: int, c: np.ndarray, r: float, radii, fw: float) -> np.ndarray:
    """Per label, the largest (over the circles of radius ``radii`` * r) number of fingers crossing the circle: one
    per arc, more when an arc is several finger widths wide. The finger width is measured on this hand when some
    finger stands alone on an outer circle (fingers near the camera look wide next to the palm), else ``fw``."""
    H, W = lab.shape
    arcs = []  # (radius index, label, width)
    for qi, q in enumerate(radii):
        rho = q * r
        n = max(48, int(2 * math.pi * rho))
        cs = _TRIG.get(n)
        if cs is None:
            th = np.linspace(0, 2 * math.pi, n, endpoint=False)
            cs = _TRIG[n] = (np.cos(th), np.sin(th))
        x = np.round(c[0] + rho * cs[0]).astype(np.intp)
        y = np.round(c[1] + rho * cs[1]).astype(np.intp)
        ok = (x >= 0) & (y >= 0) & (x < W) & (y < H)
        seq = np.zeros(n, np.int32)
        seq[ok] = lab[y[ok], x[ok]]
        if not seq.any():
            continue
        z = np.nonzero(seq == 0)[0]
        if len(z):
            seq = np.roll(seq, -int(z[0]))
        chg = np.nonzero(np.diff(seq))[0] + 1
        starts = np.concatenate([[0], chg])
        ends = np.concatenate([chg, [n]])
        labs = seq[starts]
        width = (ends - starts) * (2 * math.pi * rho / n)
        keep = (labs > 0) & (width >= 0.18 * r)
        arcs.append((np.full(int(keep.sum()), qi), labs[keep], width[keep]))
    best = np.zeros(k, int)
    if not arcs:
        return best
    aq = np.concatenate([x[0] for x in arcs])
    al = np.concatenate([x[1] for x in arcs]).astype(np.intp)
    aw = np.concatenate([x[2] for x in arcs])
    if len(aw) == 0:
        return best
    singles = aw[(aq >= 1) & (aw < 1.3 * fw)]
    fw_est = float(np.clip(np.median(singles), 0.35 * r, 0.8 * r)) if len(singles) >= 2 else fw
    # a component that splits into several arcs somewhere (a V of spread fingers merging at the base) counts its
    # arcs, wide ones by the measured finger width; one that is a single solid block on every circle (fingers
    # held together) counts by its width in group-finger widths
    nq = len(radii)
    n_arcs = np.zeros((nq, k), int)
    np.add.at(n_arcs, (aq, al), 1)
    solid = (n_arcs.max(axis=0) <= 1)[al]
    mid = min(1, nq - 1)
    outer = aq >= mid
    by_width = np.clip(np.round(aw / fw_est), 2, 4)
    by_group = np.clip(np.round(aw / min(fw_est, GROUP_WIDTH * r)), 2, 4)
    per = np.where(aw < SINGLE_MAX * fw_est, 1,
                   np.where(solid,
                            # a solid block: measured away from the knuckles (curled fingers bulge near the palm)
                            np.where(outer, by_group, 1),
                            # near the palm, spread fingers still merge at their roots: only a clearly wide arc
                            # counts more there
                            np.where(outer | (aw >= ROOT_SINGLE_MAX * fw_est), by_width, 1))).astype(int)
    cnt = np.zeros((nq, k), int)
    np.add.at(cnt, (aq, al), per)
    best = cnt[mid:].max(axis=0)
    if mid > 0:
        # the innermost circle may add at most one finger to what the outer circles see (two spread fingers whose
        # roots merge); more would be the palm's own bulge
        root = cnt[0]
        best = np.where(root <= best + 1, np.maximum(best, root), best)
    return best


def _arm_entry(m: np.ndarray, r: float, ox: int, oy: int, iw: int, ih: int):
    """(run length, point) of the widest single run of hand pixels within a thin band along a true image border:
    one wide run is the wrist or forearm entering the picture; fingers cut by a border give several thin runs.
    None when the hand does not touch a border that way."""
    H, W = m.shape
    band = max(2, int(round(ENTRY_BAND * r)))
    best = None

    def scan(lines: np.ndarray, horizontal: bool, first: int, weight: float) -> None:
        nonlocal best
        # lines: (n, L) array of rows (horizontal) or columns. Arms come into view from below far more often
        # than from the sides or the top (a user facing the camera, a head-mounted camera): a side prior weighs
        # the run lengths so that knuckles touching the top border do not pass for the wrist.
        for i in range(lines.shape[0]):
            for a_, b_ in _runs(lines[i]):
                if best is None or (b_ - a_) * weight > best[2]:
                    mid = 0.5 * (a_ + b_ - 1)
                    pt = (mid, float(first + i)) if horizontal else (float(first + i), mid)
                    best = (b_ - a_, np.array(pt), (b_ - a_) * weight)

    offs = sorted({0, band // 3, (2 * band) // 3, band})
    if oy <= band:
        rows = [d - oy for d in offs if 0 <= d - oy < H]
        for i in rows:
            scan(m[i:i + 1], True, i, SIDE_PRIOR["top"])
    if oy + H >= ih - band:
        rows = [ih - 1 - d - oy for d in offs if 0 <= ih - 1 - d - oy < H]
        for i in rows:
            scan(m[i:i + 1], True, i, SIDE_PRIOR["bottom"])
    if ox <= band:
        cols = [d - ox for d in offs if 0 <= d - ox < W]
        for i in cols:
            scan(m[:, i:i + 1].T, False, i, SIDE_PRIOR["side"])
    if ox + W >= iw - band:
        cols = [iw - 1 - d - ox for d in offs if 0 <= iw - 1 - d - ox < W]
        for i in cols:
            scan(m[:, i:i + 1].T, False, i, SIDE_PRIOR["side"])
    if best is None or best[0] < 0.7 * r:
        return None
    return best[:2]


def analyse_mask(mask: np.ndarray, offset=(0, 0), image_size=None) -> Hand | None:
    """Features of the single hand in ``mask`` (non-zero = hand; the largest component is used).

    ``mask`` may be a crop of a larger image: ``offset`` (x0, y0) is its position and ``image_size`` (w, h) the
    size of the whole image, so that only the true image borders count as the place the arm enters."""
    m = (np.asarray(mask) > 0).astype(np.uint8)
    if m.ndim != 2 or m.shape[0] < 3 or m.shape[1] < 3 or not m.any():
        return None
    H, W = m.shape
    ox, oy = offset
    iw, ih = image_size if image_size is not None else (W, H)
    n, lab, stats, cents = cv2.connectedComponentsWithStats(m, connectivity=8)
    main = 1
    if n > 2:
        main = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        m = (lab == main).astype(np.uint8)
    # fill holes
    cs, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not cs:
        return None
    cnt = max(cs, key=cv2.contourArea)
    raw_area = float(m.sum())
    m = np.zeros_like(m)
    cv2.drawContours(m, [cnt], -1, 1, -1)
    area0 = float(m.sum())
    hole_frac = 1.0 - raw_area / max(area0, 1.0)
    if area0 < 20:
        return None

    # the image border counts as background here, so the forearm entering from a border is no wider than it is
    # and the palm (the widest part of the hand) wins
    dt = cv2.distanceTransform(cv2.copyMakeBorder(m, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0), cv2.DIST_L2, 3)
    dt = dt[1:-1, 1:-1]
    _, r, _, cmax = cv2.minMaxLoc(dt)
    r = float(r)
    if r < 1.5:
        return None
    c = np.array(cmax, np.float64)
    entry = _arm_entry(m, r, ox, oy, iw, ih)
    if entry is not None:
        # the palm is the wide part farthest from where the arm enters the picture (not the forearm near the
        # camera, which can be as wide as the palm)
        k, labw, stw, _ = cv2.connectedComponentsWithStats((dt >= 0.72 * r).astype(np.uint8), connectivity=8)
        if k > 2:
            best = None
            for j in range(1, k):
                x_, y_, w_, h_, _a = stw[j]
                sub = np.where(labw[y_:y_ + h_, x_:x_ + w_] == j, dt[y_:y_ + h_, x_:x_ + w_], 0)
                _, rv, _, loc = cv2.minMaxLoc(sub)
                pc = np.array([loc[0] + x_, loc[1] + y_], np.float64)
                d_entry = float(np.hypot(*(pc - entry[1])))
                if best is None or d_entry > best[0]:
                    best = (d_entry, pc, float(rv))
            c, r = best[1], best[2]

    pieces = None
    if n > 2:
        # pieces cut off the hand (fingers behind the other hand's finger, a gap in the mask) that lie right next
        # to it and within finger reach of the palm belong to it
        g = max(1, int(round(0.35 * r)))
        near = cv2.dilate(m, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * g + 1, 2 * g + 1)))
        for j in range(1, n):
            if j == main or stats[j, cv2.CC_STAT_AREA] < MIN_COMPONENT * r * r:
                continue
            if np.hypot(*(cents[j] - c)) > 3.5 * r:
                continue
            x_, y_, w_, h_, _a = stats[j]
            piece = lab[y_:y_ + h_, x_:x_ + w_] == j
            if np.any(near[y_:y_ + h_, x_:x_ + w_][piece]):
                m[y_:y_ + h_, x_:x_ + w_][piece] = 1
                if pieces is None:
                    pieces = np.zeros_like(m)
                pieces[y_:y_ + h_, x_:x_ + w_][piece] = 1
    # 2. wrist direction: towards where the arm enters the picture
    wdir = None
    if entry is not None and np.hypot(*(entry[1] - c)) > 0.5 * r:
        wdir = _unit(entry[1] - c)
    ys, xs = np.nonzero(m)
    pts = np.stack([xs, ys], 1).astype(np.float64)
    rel = pts - c
    dist = np.hypot(rel[:, 0], rel[:, 1])
    if wdir is None:
        # widest protrusion beyond the ring = forearm, if it is wide
        out = dist > RING * r
        best = None
        if out.any():
            pm = np.zeros_like(m)
            pm[ys[out], xs[out]] = 1
            k, lab2, st2, cen2 = cv2.connectedComponentsWithStats(pm, connectivity=8)
            for j in range(1, k):
                a = st2[j, cv2.CC_STAT_AREA]
                sel = lab2[ys, xs] == j
                far = dist[sel].max()
                width = a / max(far - RING * r, 1.0)
                if width > 1.15 * r and far > 2.0 * r and (best is None or a > best[0]):
                    best = (a, cen2[j])
        wdir = _unit(best[1] - c) if best is not None else np.array([0.0, 1.0])
    fdir = -wdir

    # cut the forearm
    along = rel @ wdir
    keep = along <= WRIST_CUT * r
    hand_m = np.zeros_like(m)
    hand_m[ys[keep], xs[keep]] = 1
    k, lab3, st3, _ = cv2.connectedComponentsWithStats(hand_m, connectivity=8)
    if k > 2:
        cl = lab3[int(c[1]), int(c[0])]
        if cl == 0:
            cl = 1 + int(np.argmax(st3[1:, cv2.CC_STAT_AREA]))
        keep_m = (lab3 == cl).astype(np.uint8)
        if pieces is not None:
            keep_m |= hand_m & pieces
        hand_m = keep_m
    ys, xs = np.nonzero(hand_m)
    pts = np.stack([xs, ys], 1).astype(np.float64)
    rel = pts - c
    dist = np.hypot(rel[:, 0], rel[:, 1])
    wrist = c + wdir * WRIST_CUT * r

    # 3. fingers: components beyond the palm disc that reach far enough; their finger count is the largest number
    # of finger-wide arcs they cut on circles of a few radii (touching fingers count by the width they span)
    out = dist > RING * r
    fingers = []
    protrusions = []
    if out.any():
        pm = np.zeros_like(hand_m)
        pm[ys[out], xs[out]] = 1
        k, lab4, st4, _ = cv2.connectedComponentsWithStats(pm, connectivity=8)
        labs = lab4[ys, xs]
        dtip = np.zeros(k)
        np.maximum.at(dtip, labs, dist)
        good = np.zeros(k, bool)
        # far end of each component and its angle from the hand axis: a thumb sticks out sideways and reaches
        # less far from the palm centre than the other fingers, so it gets a lower reach threshold
        itip = np.zeros(k, np.intp)
        order_ = np.lexsort((dist, labs))
        last = np.r_[np.nonzero(np.diff(labs[order_]))[0], len(order_) - 1]
        itip[labs[order_][last]] = order_[last]
        tv = rel[itip]
        ang_ = np.abs(np.arctan2(fdir[0] * tv[:, 1] - fdir[1] * tv[:, 0], tv @ fdir))
        side = ang_ > math.radians(THUMB_ANGLE)
        reach = np.where(side, THUMB_TIP_MIN, TIP_MIN) * r
        reach[ang_ > math.radians(MAX_FINGER_ANGLE)] = np.inf  # towards the wrist: a corner of the cut, no finger
        good[1:] = (st4[1:, cv2.CC_STAT_AREA] >= MIN_COMPONENT * r * r) & (dtip[1:] >= reach[1:])
        protrusions = [(round(float(dtip[j] / r), 2), round(math.degrees(float(ang_[j]))), round(float(st4[j, 4] / r / r), 2))
                       for j in range(1, k) if st4[j, 4] >= MIN_COMPONENT * r * r]
        if good.any():
            nf = _arc_counts(lab4, k, c, r, [RING + 0.15, RING + 0.45, RING + 0.8], FINGER_WIDTH * r)
            for j in np.nonzero(good)[0]:
                sel = np.nonzero(labs == j)[0]
                i_tip = sel[int(np.argmax(dist[sel]))]
                tipv = rel[i_tip]
                n_j = int(max(1, min(5, nf[j])))
                if n_j >= 2 and float(_unit(tipv) @ wdir) > 0.5:
                    continue  # wide and pointing along the wrist: forearm
                width = float(st4[j, cv2.CC_STAT_AREA]) / max(float(dtip[j]) - RING * r, 1.0)
                fingers.append({"n": n_j, "tip": pts[i_tip], "dtip": float(dtip[j]), "width": width, "idx": sel,
                                "angle": _ang(fdir, tipv)})
    # split groups of touching fingers into separate tips by angle
    tips, names, angles = [], [], []
    for f in sorted(fingers, key=lambda f: f["angle"]):
        if f["n"] == 1:
            tips.append(f["tip"]); names.append("finger"); angles.append(f["angle"])
            continue
        sel = f["idx"]
        far = sel[dist[sel] > f["dtip"] - 0.8 * r]
        far = far[:: max(1, len(far) // 200)]
        rv = rel[far]
        a_ = np.arctan2(fdir[0] * rv[:, 1] - fdir[1] * rv[:, 0], fdir[0] * rv[:, 0] + fdir[1] * rv[:, 1])
        lo, hi = float(a_.min()), float(a_.max())
        edges = np.linspace(lo, hi + 1e-6, f["n"] + 1)
        for q in range(f["n"]):
            s = (a_ >= edges[q]) & (a_ < edges[q + 1])
            if s.any():
                i = far[s][int(np.argmax(dist[far[s]]))]
                tips.append(pts[i]); names.append("fingers"); angles.append(_ang(fdir, rel[i]))
            else:
                tips.append(f["tip"]); names.append("fingers"); angles.append(f["angle"])
    count = int(min(5, sum(f["n"] for f in fingers)))
    tips, names, angles = tips[:5], names[:5], angles[:5]

    # 4. thumb and handedness
    thumb = None
    if len(tips) >= 2:
        order = np.argsort(angles)
        a_sorted = np.array(angles)[order]
        gaps = np.diff(a_sorted)
        g_lo, g_hi = gaps[0], gaps[-1]
        if max(g_lo, g_hi) > math.radians(28):
            thumb = int(order[0] if g_lo > g_hi else order[-1])
    elif len(tips) == 1 and abs(angles[0]) > math.radians(55):
        thumb = 0
    if thumb is not None:
        names[thumb] = "thumb"
    handed = "unknown"
    if thumb is not None:
        handed = "right" if angles[thumb] < 0 else "left"

    # valleys: convexity defects deep enough and near the palm
    valleys = []
    cs, _ = cv2.findContours(hand_m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cnt = max(cs, key=cv2.contourArea) if cs else cnt
    if len(cnt) >= 5:
        try:
            hull = cv2.convexHull(cnt, returnPoints=False)
            defects = cv2.convexityDefects(cnt, hull) if hull is not None and len(hull) > 3 else None
        except cv2.error:
            defects = None
        if defects is not None:
            for s_, e_, f_, dpt in defects[:, 0]:
                p = cnt[f_, 0].astype(np.float64)
                if dpt / 256.0 > 0.5 * r and np.hypot(*(p - c)) < 2.2 * r and float((p - c) @ wdir) < 0.5 * r:
                    valleys.append(p)

    off = np.array([ox, oy], np.float64)
    x, y, w, h = cv2.boundingRect(cnt)
    hand = Hand(contour=(cnt[:, 0, :] + np.array([ox, oy])).astype(np.int32), bbox=(x + ox, y + oy, w, h),
                area=float(hand_m.sum()), palm_center=tuple(c + off), palm_radius=r,
                fingertips=[tuple(t + off) for t in tips], fingertip_names=names, thumb_index=thumb,
                valleys=[tuple(v + off) for v in valleys], extended_fingers=count, handedness=handed,
                direction=(float(fdir[0]), float(fdir[1])), wrist=tuple(wrist + off))
    hand.details = {"protrusions": protrusions, "fingers": [(f["n"], round(f["dtip"] / r, 2), round(f["width"] / r, 2)) for f in fingers],
                    "area_ratio": area0 / (math.pi * r * r), "hole_frac": hole_frac, "mask": hand_m, "offset": (ox, oy)}
    return hand
