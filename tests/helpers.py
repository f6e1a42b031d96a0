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
