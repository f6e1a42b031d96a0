"""Hand perception on under-exposed / backlit pictures (skin.exposed_ycc, detector's under-exposed rules).

The darkened photos are made like tools/bench_perception.py's ``--only dark`` row: every pixel x0.35 (an exposure
set for a scene three times brighter), sensor noise and a JPEG round trip (the dark chroma re-quantised)."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from blender_handar.perception import HandDetector
from blender_handar.perception import skin as skin_mod
from blender_handar.perception.skin import exposed_ycc, exposure_gamma, normalise_exposure, shifted_ycc

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT / "tests" / "data" / "real_hands"


def _labels() -> dict:
    with open(REAL / "labels.csv", newline="") as fh:
        return {r["filename"]: (int(r["class"].split("-")[0]),
                                (int(r["xmin"]), int(r["ymin"]), int(r["xmax"]), int(r["ymax"])))
                for r in csv.DictReader(fh)}


def _darken(img: np.ndarray, gain: float = 0.35, seed: int = 0) -> np.ndarray:
    f = img.astype(np.float32) * gain + np.random.default_rng(seed).normal(0.0, 1.5, img.shape).astype(np.float32)
    out = np.clip(f + 0.5, 0, 255).astype(np.uint8)
    ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, 80])
    assert ok
    return cv2.imdecode(buf, cv2.IMREAD_COLOR)


def _in_box(hand, box) -> bool:
    x0, y0, x1, y1 = box
    u, v = hand.palm_center
    return x0 <= u <= x1 and y0 <= v <= y1


def test_well_exposed_picture_is_left_exactly_as_it_was():
    img = cv2.imread(str(REAL / "images" / "1528664299.56_pic00083.jpg"))
    small = cv2.resize(img, (200, 150), interpolation=cv2.INTER_AREA)
    ycc, gamma = exposed_ycc(small)
    assert gamma == 1.0
    assert np.array_equal(ycc, shifted_ycc(small))
    raw = cv2.cvtColor(small, cv2.COLOR_BGR2YCrCb)
    assert normalise_exposure(raw) is raw


def test_normalise_exposure_scales_dark_chroma_up_to_normal_exposure():
    # a dark picture: most pixels Y 30, a skin-like patch whose chroma shrank with the exposure, a dim patch, a
    # well-lit hand (as under a desk lamp) and a bright window
    ycc = np.full((64, 96, 3), (30, 128, 128), np.uint8)
    ycc[4:24, 4:24] = (30, 132, 126)     # Cr +4, Cb -2 at Y 30
    ycc[4:24, 40:60] = (80, 134, 125)    # Cr +6, Cb -3 at Y 80
    ycc[40:60, 4:24] = (150, 140, 122)   # Cr +12, Cb -6 at Y 150
    ycc[40:60, 40:60] = (250, 129, 127)  # near white
    g = exposure_gamma(ycc)
    assert 0.4 <= g < 1.0
    out = normalise_exposure(ycc, g).astype(int) - (0, 128, 128)
    cap, ref = skin_mod.EXPOSURE_MAX_GAIN, skin_mod.EXPOSURE_CHROMA_Y
    k = min(cap, ref / 30.0)
    assert out[14, 14, 0] > 60                                          # the dark patch brightened
    assert abs(out[14, 14, 1] - 4 * k) <= 1 and abs(out[14, 14, 2] + 2 * k) <= 1   # its chroma x min(cap, 120/Y)
    k = ref / 80.0
    assert abs(out[14, 50, 1] - 6 * k) <= 1 and abs(out[14, 50, 2] + 3 * k) <= 1
    assert tuple(out[50, 14, 1:]) == (12, -6)                           # a well-lit hand keeps its chroma
    assert out[50, 50, 0] >= 249 and tuple(out[50, 50, 1:]) == (1, -1)   # so does the window
    assert tuple(out[30, 80, 1:]) == (0, 0)                             # grey stays grey


@pytest.mark.parametrize("name", ["1528664299.56_pic00083.jpg", "1528664299.56_pic00036.jpg"])
def test_darkened_real_photo_still_yields_the_hand(name):
    count, box = _labels()[name]
    img = _darken(cv2.imread(str(REAL / "images" / name)))
    hands = HandDetector().detect(img)
    assert hands, "no hand in the under-exposed photo"
    assert len(hands) == 1    # an under-exposed picture reports at most one hand
    assert _in_box(hands[0], box)
    assert hands[0].extended_fingers == count
    # without the exposure normalisation the chroma model does not see this hand at all (the test needs it)
    det = HandDetector()
    det.exposure = False
    assert not any(_in_box(h, box) for h in det.detect(img))


def test_dark_picture_without_skin_yields_no_hand():
    """A backlit room without skin: a bright window, a dark grey hand-shaped silhouette in front of it, a dark blue
    shirt and dark green and grey objects. A dark blob on a bright background is not thereby a hand."""
    h, w = 480, 640
    img = np.full((h, w, 3), 35, np.uint8)
    cv2.rectangle(img, (300, 40), (620, 300), (235, 240, 245), -1)          # window
    cx, cy, R = 430, 250, 45                                                 # neutral-grey "hand" against it
    cv2.circle(img, (cx, cy), R, (40, 40, 40), -1)
    cv2.rectangle(img, (cx - 33, cy), (cx + 33, h - 1), (40, 40, 40), -1)
    for i in range(5):
        a = math.radians(-90 + (i - 2) * 22)
        cv2.line(img, (int(cx + 0.8 * R * math.cos(a)), int(cy + 0.8 * R * math.sin(a))),
                 (int(cx + 2.9 * R * math.cos(a)), int(cy + 2.9 * R * math.sin(a))), (40, 40, 40), 19)
    cv2.rectangle(img, (40, 260), (260, 479), (60, 25, 20), -1)              # dark blue shirt
    cv2.circle(img, (140, 150), 50, (30, 55, 30), -1)                         # dark green plant
    cv2.rectangle(img, (20, 20), (200, 90), (70, 70, 70), -1)                # grey cabinet
    img = cv2.GaussianBlur(img, (5, 5), 0)
    noisy = np.clip(img.astype(np.float32) + np.random.default_rng(1).normal(0, 2.0, img.shape), 0, 255)
    ok, buf = cv2.imencode(".jpg", noisy.astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, 80])
    dark = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    det = HandDetector()
    assert det.detect(dark) == []
    assert det._exposure_gamma < 1.0   # (the picture did go through the under-exposed path)


def _backlit(img: np.ndarray, seed: int = 0) -> np.ndarray:
    """Luminance Y -> 255 (Y/255)^2 with the colour ratios kept: the hand (mid tones) dark, windows, lamps and white
    walls stay bright, so the picture's mean stays middling (bench_perception's "backlit (Y^2)")."""
    y = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY).astype(np.float32)
    f = img.astype(np.float32) * (np.maximum(y, 1.0) / 255.0)[..., None]
    f += np.random.default_rng(seed).normal(0.0, 1.5, f.shape).astype(np.float32)
    ok, buf = cv2.imencode(".jpg", np.clip(f + 0.5, 0, 255).astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, 80])
    assert ok
    return cv2.imdecode(buf, cv2.IMREAD_COLOR)


@pytest.mark.parametrize("name", ["1528664299.56_pic00083.jpg", "1528664299.56_pic00069.jpg"])
def test_backlit_photo_with_middling_mean_gets_a_second_look(name, monkeypatch):
    """(Only that the hand is found: its finger count on this kind of picture still changes with the noise.)"""
    from blender_handar.perception import detector as det_mod
    count, box = _labels()[name]
    img = _backlit(cv2.imread(str(REAL / "images" / name)))
    mean = float(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY).mean())
    assert skin_mod.EXPOSURE_BELOW <= mean < det_mod.DIM_RETRY_BELOW   # not under-exposed by the mean alone
    det = HandDetector()
    hands = det.detect(img)
    assert det._exposure_gamma < 1.0   # found by the exposure-normalised second look
    assert len(hands) == 1 and _in_box(hands[0], box)
    monkeypatch.setattr(det_mod, "DIM_RETRY_BELOW", 0.0)
    assert not any(_in_box(h, box) for h in HandDetector().detect(img))
