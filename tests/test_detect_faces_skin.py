"""A face box without skin in it (Haar fires now and then on a plain wall) must not reject the hand beside it."""

import cv2
import numpy as np
import pytest

from blender_handar.perception import HandDetector
from blender_handar.perception import detector as det_mod

PHOTO = "real_hands/images/2_pic00007.jpg"   # an open hand (5 fingers), palm centre ~(288, 362), a wall beside it
BOX_FULL = (320, 260, 340, 250)              # on the wall and the monitor right of the palm (800x600 pixels)


def _with_fake_face(monkeypatch, box_small):
    monkeypatch.setattr(det_mod, "detect_faces", lambda *a, **k: [box_small])


def test_skinless_face_box_is_dropped(data_dir, monkeypatch):
    img = cv2.imread(str(data_dir / PHOTO))
    det = HandDetector()
    k = det._factor(img.shape[1])
    box = tuple(v // k for v in BOX_FULL)
    hands0 = HandDetector().detect(img)
    assert hands0 and hands0[0].extended_fingers == 5
    # the box would reject the palm as a face (its rejection region covers the palm centre) ...
    assert det_mod.on_face(tuple(np.asarray(hands0[0].palm_center) / k), box)
    # ... but its inner ellipse holds no skin
    _, small, _ = det._prepare(img)
    from blender_handar.perception.skin import EXPOSURE_BELOW, exposed_ycc

    p0 = det.skin.probability(small, exposed_ycc(small, EXPOSURE_BELOW)[0])
    assert det_mod._face_skin_share(p0, box) < det_mod.FACE_SKIN_MIN
    _with_fake_face(monkeypatch, box)
    hands = det.detect(img)
    assert det.last_faces == []
    assert hands and hands[0].extended_fingers == 5
    assert np.hypot(*(np.asarray(hands[0].palm_center) - hands0[0].palm_center)) < 5


def test_face_box_on_skin_still_rejects(data_dir, monkeypatch):
    """The same box moved onto the palm (skin inside) is kept as a face and the palm under it is rejected."""
    img = cv2.imread(str(data_dir / PHOTO))
    det = HandDetector()
    k = det._factor(img.shape[1])
    hands0 = HandDetector().detect(img)
    cx, cy = (np.asarray(hands0[0].palm_center) / k).astype(int)
    box = (int(cx - 20), int(cy - 25), 40, 45)
    _with_fake_face(monkeypatch, box)
    hands = det.detect(img)
    assert len(det.last_faces) == 1
    assert not any(det_mod.on_face(tuple(np.asarray(h.palm_center) / k), box) for h in hands)


@pytest.mark.parametrize("share", [0.0, 1.0])
def test_face_skin_share(share):
    p = np.full((60, 80), 255 if share else 0, np.uint8)
    assert det_mod._face_skin_share(p, (10, 10, 40, 40)) == share
