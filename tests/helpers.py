"""Small helpers shared by several test files (``from tests.helpers import ...``; pytest's importlib mode with the
repository root on the path makes ``tests`` a namespace package)."""

from __future__ import annotations

import cv2
import numpy as np


class Scripted:
    """A detector that returns the hands scripted for each call (left and right detectors are separate)."""

    def __init__(self, script):
        self.script = list(script)
        self.calls = 0

    def detect(self, image):
        hands = self.script[self.calls] if self.calls < len(self.script) else []
        self.calls += 1
        return list(hands)

    def reset(self):
        pass


def paint_hand(ycc: np.ndarray, m: np.ndarray, centre, rng, hand_ycc, freq: float) -> np.ndarray:
    """Paint the hand ``m`` (non-zero) into the float (Y, Cr, Cb) picture ``ycc``: rounded shading lit from the front
    around ``centre`` (cos over ``freq`` px across, a little darker downwards), luminance noise 3 and chroma noise 1.5
    levels around ``hand_ycc``; returns the picture as BGR after a JPEG round trip at quality 85."""
    cx, cy = centre
    h, w = m.shape
    hand = m > 0
    yy, xx = np.mgrid[0:h, 0:w]
    shade = hand_ycc[0] + 25 * np.cos((xx - cx) / freq) - 10 * (yy - cy) / 200.0
    ycc[..., 0][hand] = shade[hand] + rng.normal(0, 3, int(hand.sum()))
    ycc[..., 1][hand] = hand_ycc[1] + rng.normal(0, 1.5, int(hand.sum()))
    ycc[..., 2][hand] = hand_ycc[2] + rng.normal(0, 1.5, int(hand.sum()))
    bgr = cv2.cvtColor(np.clip(ycc + 0.5, 0, 255).astype(np.uint8), cv2.COLOR_YCrCb2BGR)
    return cv2.imdecode(cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, 85])[1], cv2.IMREAD_COLOR)


def on_palm(hands, palm):
    """The hands whose palm centre lies within the drawn palm (cx, cy, r)."""
    cx, cy, r = palm
    return [hd for hd in hands if np.hypot(hd.palm_center[0] - cx, hd.palm_center[1] - cy) < r]


def cut_bridges_plain(m01, width, min_piece, min_relative):
    """The detector's thin-strand cut (detector._cut_bridges) written plainly, without its speed shortcuts: the
    whole frame, float label maps, ufunc.at (tests/test_detect_speed_exact.py, tests/test_perception_shortcuts.py)."""
    if width <= 7:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (width, width))
        solid = cv2.dilate(cv2.morphologyEx(m01, cv2.MORPH_OPEN, k), k) & m01
    else:
        r = 0.5 * width
        dt = cv2.distanceTransform(cv2.copyMakeBorder(m01, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0), cv2.DIST_L2,
                                   3)[1:-1, 1:-1]
        core = (dt > r).astype(np.uint8)
        if not core.any():
            return m01
        solid = m01 & (cv2.distanceTransform(1 - core, cv2.DIST_L2, 3) <= 2 * r).astype(np.uint8)
    thin = m01 & (1 - solid)
    if not thin.any():
        return m01
    n_p, plab, pst, _ = cv2.connectedComponentsWithStats(solid, connectivity=8)
    if n_p <= 2:
        return m01
    big = np.zeros(n_p, bool)
    areas = pst[1:, cv2.CC_STAT_AREA]
    big[1:] = areas >= max(min_piece, min_relative * float(areas.max()))
    if int(big.sum()) < 2:
        return m01
    n_t, tlab = cv2.connectedComponents(thin, connectivity=8)
    pl = np.where(big[plab], plab, 0).astype(np.float32)
    k3 = np.ones((3, 3), np.uint8)
    hi = cv2.dilate(pl, k3)
    lo = cv2.erode(np.where(pl > 0, pl, np.float32(1e9)), k3)
    sel = (tlab > 0) & (hi > 0)
    t = tlab[sel]
    tmax = np.zeros(n_t, np.float32)
    tmin = np.full(n_t, np.float32(1e9))
    np.maximum.at(tmax, t, hi[sel])
    np.minimum.at(tmin, t, lo[sel])
    bridge = (tmax > 0) & (tmin < tmax)
    out = m01.copy()
    out[bridge[tlab]] = 0
    return out
