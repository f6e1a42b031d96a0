"""Procedural background images for synthetic sessions (numpy + OpenCV, deterministic for a seed).

Kinds: ``plain``, ``gradient``, ``textured`` (stripes, wood-like grain, noise), ``cluttered`` (random rectangles,
discs, lines, shelves, like a desk or a room), ``skinwall`` (beige/orange/peach walls whose colour overlaps skin
tones: the thing that breaks skin detectors in real rooms), ``room`` (a wall, a door or window, furniture-like
clutter). ``mixed`` picks one per session (or per block in the ``postures`` preset).
"""

from __future__ import annotations

import numpy as np

KINDS = ("plain", "gradient", "textured", "cluttered", "skinwall", "room")


def _noise(rng, h, w, scale, octaves=3):
    import cv2

    out = np.zeros((h, w), np.float32)
    amp, total = 1.0, 0.0
    for o in range(octaves):
        s = max(int(scale / (2 ** o)), 1)
        small = rng.standard_normal((h // s + 2, w // s + 2)).astype(np.float32)
        out += amp * cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC)
        total += amp
        amp *= 0.5
    out /= total
    return out


def _rand_color(rng, lo=20, hi=235):
    return rng.integers(lo, hi, 3).astype(np.float32)


SKIN_LIKE_WALLS = ((178, 200, 226), (150, 183, 222), (120, 160, 215), (170, 190, 210), (110, 140, 190),
                   (140, 175, 235), (95, 130, 175))
"""BGR colours of beige, peach, orange and tan walls (overlap the skin chroma range on purpose)."""


def make_background(kind: str, size: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """A BGR uint8 image of ``size`` (width, height)."""
    import cv2

    w, h = size
    if kind == "plain":
        img = np.empty((h, w, 3), np.float32)
        img[:] = _rand_color(rng, 40, 220)
        img += _noise(rng, h, w, 64)[..., None] * 4.0
    elif kind == "gradient":
        c0, c1 = _rand_color(rng), _rand_color(rng)
        ang = rng.uniform(0, 2 * np.pi)
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        t = (np.cos(ang) * xx / w + np.sin(ang) * yy / h)
        t = (t - t.min()) / max(float(t.max() - t.min()), 1e-6)
        img = c0 * (1 - t[..., None]) + c1 * t[..., None]
    elif kind == "textured":
        style = rng.integers(0, 3)
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        c0, c1 = _rand_color(rng), _rand_color(rng)
        if style == 0:  # stripes
            ang = rng.uniform(0, np.pi)
            period = rng.uniform(12, 60)
            t = 0.5 + 0.5 * np.sin((np.cos(ang) * xx + np.sin(ang) * yy) * 2 * np.pi / period)
        elif style == 1:  # wood-like grain
            n = _noise(rng, h, w, 48)
            t = 0.5 + 0.5 * np.sin((yy / rng.uniform(6, 14)) + 6.0 * n)
            c0 = np.array([40, 80, 130], np.float32) + rng.uniform(-15, 15, 3)
            c1 = np.array([70, 120, 175], np.float32) + rng.uniform(-15, 15, 3)
        else:  # blotchy noise
            t = np.clip(0.5 + 0.6 * _noise(rng, h, w, 24, 4), 0, 1)
        img = c0 * (1 - t[..., None]) + c1 * t[..., None]
    elif kind == "skinwall":
        base = np.array(SKIN_LIKE_WALLS[rng.integers(len(SKIN_LIKE_WALLS))], np.float32) + rng.uniform(-12, 12, 3)
        img = np.empty((h, w, 3), np.float32)
        img[:] = base
        yy = np.mgrid[0:h, 0:w][0].astype(np.float32)
        img *= (0.85 + 0.3 * (1 - yy / h))[..., None] ** rng.uniform(0.5, 1.5)  # light falloff
        img += _noise(rng, h, w, 40)[..., None] * 6.0
        if rng.random() < 0.6:  # a skirting board / table edge
            y0 = int(rng.uniform(0.6, 0.9) * h)
            img[y0:] = _rand_color(rng, 30, 200)
    elif kind in ("cluttered", "room"):
        if kind == "room":
            base = np.array(SKIN_LIKE_WALLS[rng.integers(len(SKIN_LIKE_WALLS))], np.float32) if rng.random() < 0.5 \
                else _rand_color(rng, 120, 230)
        else:
            base = _rand_color(rng, 60, 200)
        img = np.empty((h, w, 3), np.float32)
        img[:] = base
        img += _noise(rng, h, w, 50)[..., None] * 8.0
        n_items = int(rng.integers(6, 14)) if kind == "room" else int(rng.integers(15, 40))
        for _ in range(n_items):
            c = tuple(float(v) for v in _rand_color(rng, 10, 245))
            r = rng.random()
            if r < 0.55:
                x0, y0 = int(rng.integers(-w // 4, w)), int(rng.integers(-h // 4, h))
                x1, y1 = x0 + int(rng.integers(w // 20, w // 2)), y0 + int(rng.integers(h // 20, h // 2))
                cv2.rectangle(img, (x0, y0), (x1, y1), c, -1)
                if rng.random() < 0.4:
                    cv2.rectangle(img, (x0, y0), (x1, y1), tuple(v * 0.6 for v in c), max(1, w // 200))
            elif r < 0.8:
                cv2.circle(img, (int(rng.integers(0, w)), int(rng.integers(0, h))), int(rng.integers(w // 40, w // 8)),
                           c, -1)
            else:
                cv2.line(img, (int(rng.integers(0, w)), int(rng.integers(0, h))),
                         (int(rng.integers(0, w)), int(rng.integers(0, h))), c, int(rng.integers(1, max(2, w // 60))))
        if kind == "room":  # a door or window and a shelf
            x0 = int(rng.uniform(0.05, 0.7) * w)
            cv2.rectangle(img, (x0, int(0.1 * h)), (x0 + int(0.22 * w), h), tuple(float(v) for v in _rand_color(rng)), -1)
            y0 = int(rng.uniform(0.3, 0.7) * h)
            cv2.rectangle(img, (0, y0), (w, y0 + max(3, h // 40)), (40.0, 60.0, 90.0), -1)
        img = cv2.GaussianBlur(img, (0, 0), 0.8)
    else:
        raise ValueError(f"unknown background kind {kind!r}; known: {', '.join(KINDS)}, mixed")
    return np.clip(img, 0, 255).astype(np.uint8)
