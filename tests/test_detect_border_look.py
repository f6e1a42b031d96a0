"""The border look (issue 4, detector.BORDER_LOOK): when the first look is unsure or empty, the room's colours are
read along the picture's border (skin.border_band) instead of over the whole picture. A hand that is close (a big
share of the picture) beside a piece of furniture of its own colour makes that colour the picture's dominant one,
and the whole-picture model suppresses it with the furniture; along the border the room is the wall, and the hand
stands out again."""

import cv2
import numpy as np

from blender_handar.perception import HandDetector, detector, skin
from tests.helpers import on_palm, paint_hand


def _close_hand_beside_a_panel(seed=0):
    """640x480 BGR: a blue-grey wall along the border, a flat wooden panel of the hand's chroma on the left, a close
    shaded open hand (5 spread fingers) on the right on a forearm from the bottom border; JPEG q85."""
    rng = np.random.default_rng(seed)
    h, w = 480, 640
    ycc = np.empty((h, w, 3), np.float32)
    ycc[..., 0] = 125 + rng.normal(0, 4, (h, w))
    ycc[..., 1] = 122 + rng.normal(0, 1.0, (h, w))
    ycc[..., 2] = 138 + rng.normal(0, 1.0, (h, w))
    panel = np.zeros((h, w), np.uint8)
    cv2.rectangle(panel, (40, 60), (250, 420), 255, -1)
    sel = panel > 0
    ycc[..., 0][sel] = 150 + rng.normal(0, 2, int(sel.sum()))
    ycc[..., 1][sel] = 150 + rng.normal(0, 1.0, int(sel.sum()))
    ycc[..., 2][sel] = 112 + rng.normal(0, 1.0, int(sel.sum()))
    m = np.zeros((h, w), np.uint8)
    cx, cy, r = 450, 270, 75
    cv2.circle(m, (cx, cy), r, 255, -1)
    cv2.rectangle(m, (cx - 58, cy), (cx + 58, h), 255, -1)
    for k, ang in enumerate(np.linspace(-70, 50, 5)):
        a = np.deg2rad(ang - 90)
        length = 110 if k else 80
        p0 = (int(cx + 0.8 * r * np.cos(a)), int(cy + 0.8 * r * np.sin(a)))
        p1 = (int(cx + (r + length) * np.cos(a)), int(cy + (r + length) * np.sin(a)))
        cv2.line(m, p0, p1, 255, 28)
    return paint_hand(ycc, m, (cx, cy), rng, (140, 150, 112), 110.0), (cx, cy, r)


def test_border_band_holds_the_border_only():
    ycc = np.full((100, 200, 3), 128, np.uint8)
    band = skin.border_band(ycc, 0.15)
    assert band[0, 100] == 255 and band[50, 5] == 255 and band[50, 100] == 0
    assert cv2.countNonZero(band) == 100 * 200 - (100 - 30) * (200 - 30)
    dark = ycc.copy()
    dark[:5] = 10   # (no chroma in black pixels: not counted, as chroma_hist's own mask)
    assert skin.border_band(dark, 0.15)[2, 100] == 0


def test_close_hand_beside_furniture_of_its_colour(monkeypatch):
    img, palm = _close_hand_beside_a_panel()
    det = HandDetector()
    det.wall_look = False   # (the wall look is another rescue: measured here without it)
    monkeypatch.setattr(detector, "BORDER_LOOK", False)
    assert not on_palm(det.detect(img), palm)   # the whole-picture model takes the hand with the panel
    monkeypatch.setattr(detector, "BORDER_LOOK", True)
    det = HandDetector()
    det.wall_look = False
    hands = det.detect(img)
    assert len(hands) == 1 and on_palm(hands, palm)   # the panel (flat paint) is not a hand
    assert hands[0].extended_fingers == 5 and hands[0].posture == "open"


def test_the_border_look_keeps_the_first_looks_reading_of_the_same_hand(monkeypatch):
    """The same hand read again by the border look keeps the first look's reading, however unsure it was
    (measured: the re-read turned a real photo's fist, posture confidence 0.45, into one finger at 0.9)."""
    img, palm = _close_hand_beside_a_panel()
    det = HandDetector()
    det.wall_look = False
    hands = det.detect(img)   # (found by the border look; det keeps this picture's colours)
    assert on_palm(hands, palm)
    _, small, s = det._prepare(img)
    weak = hands[0].scaled(1.0)
    weak.extended_fingers, weak.confidence, weak.posture = 0, 0.05, "grab"
    assert det._border_look(small, s, [], (640, 480), [weak])[0] is weak
    monkeypatch.setattr(detector, "BORDER_SAME_KEEPS", False)
    again = det._border_look(small, s, [], (640, 480), [weak])
    assert again[0] is not weak and again[0].extended_fingers == 5


def test_the_border_look_replaces_a_piece_of_the_same_hand():
    """The first look saw only a piece of the hand (its blob less than 1 / BORDER_GROW of the border look's): the
    border look's whole hand replaces it."""
    img, palm = _close_hand_beside_a_panel()
    det = HandDetector()
    det.wall_look = False
    hands = det.detect(img)
    _, small, s = det._prepare(img)
    piece = hands[0].scaled(1.0)
    piece.extended_fingers, piece.confidence, piece.posture = 0, 0.05, "grab"
    piece.area = hands[0].area / (detector.BORDER_GROW + 0.5)
    again = det._border_look(small, s, [], (640, 480), [piece])
    assert again[0] is not piece and again[0].extended_fingers == 5

