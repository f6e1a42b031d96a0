"""Face detection (OpenCV's bundled Haar cascade) for rejecting faces and learning a person's skin colour."""

from __future__ import annotations

import os

import cv2
import numpy as np

_CASCADES: dict = {}


def _cascade(name: str = "haarcascade_frontalface_default.xml"):
    c = _CASCADES.get(name)
    if c is None:
        path = os.path.join(cv2.data.haarcascades, name)
        c = cv2.CascadeClassifier(path)
        if c.empty():  # pragma: no cover - broken OpenCV install
            c = None
        _CASCADES[name] = c
    return c


def detect_faces(image: np.ndarray, work_width: int = 320, min_size_frac: float = 0.07) -> list[tuple]:
    """Frontal faces as (x, y, w, h) boxes in ``image`` pixels, largest first. Runs on a ``work_width`` wide gray copy.

    Accepts BGR or gray, any depth already converted to 8-bit by the caller."""
    cas = _cascade()
    if cas is None or image is None or image.size == 0:
        return []
    gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    h, w = gray.shape[:2]
    if min(h, w) < 24:
        return []
    s = min(1.0, work_width / float(w))
    small = cv2.resize(gray, (max(1, int(round(w * s))), max(1, int(round(h * s)))), interpolation=cv2.INTER_AREA) \
        if s < 1.0 else gray
    small = cv2.equalizeHist(small)
    ms = max(20, int(min_size_frac * small.shape[1]))
    faces = cas.detectMultiScale(small, scaleFactor=1.15, minNeighbors=5, minSize=(ms, ms))
    # confirm each face with a second, differently trained cascade on its neighbourhood: the default cascade
    # fires on fists now and then, two cascades rarely agree on one
    conf = _cascade("haarcascade_frontalface_alt2.xml")
    kept = []
    for (x, y, w, h) in (faces if len(faces) else []):
        if conf is None:
            kept.append((x, y, w, h))
            continue
        g = int(0.25 * w)
        x0, y0 = max(0, x - g), max(0, y - g)
        roi = small[y0:y + h + g, x0:x + w + g]
        hits = conf.detectMultiScale(roi, scaleFactor=1.1, minNeighbors=2, minSize=(int(0.6 * w), int(0.6 * h)))
        if len(hits):
            kept.append((x, y, w, h))
    out = [tuple(int(round(v / s)) for v in f) for f in kept]
    out.sort(key=lambda b: -b[2] * b[3])
    return out


def face_ellipse(box) -> tuple:
    """((cx, cy), (ax, ay)) in pixels: the ellipse over a face box (x, y, w, h), forehead to chin with a little
    hair, that is cut out of skin masks so that a hand touching or near the face survives as a blob of its own."""
    x, y, w, h = box
    return (int(x + w // 2), int(y + h // 2)), (int(w * 0.55), int(h * 0.75))


def cut_faces(mask: np.ndarray, boxes) -> np.ndarray:
    """``mask`` (uint8, in place) with :func:`face_ellipse` of each box cleared."""
    for b in boxes:
        c, axes = face_ellipse(b)
        cv2.ellipse(mask, c, axes, 0, 0, 360, 0, -1)
    return mask


def on_face(point, box) -> bool:
    """The point (a palm centre) lies on the face box's region that the detector rejects as a face (a little
    wider than the box, from the hairline to the chin)."""
    x, y, w, h = box
    u, v = float(point[0]), float(point[1])
    return x - 0.1 * w <= u <= x + 1.1 * w and y - 0.3 * h <= v <= y + 1.2 * h
