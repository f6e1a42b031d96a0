"""A face within reach (a desk stereo camera facing the user) passes the depth gate and has the hand's colour: the
tracker looks for faces (OpenCV's Haar cascades) in the left view, cuts them out of the depth mask and reports no
hand on them. Real photo (tests/data/real_hands) as a pseudo-stereo pair: the room at 3 m, the face at 0.65 m, the
hand at 0.45 m."""

import cv2
import numpy as np
import pytest

from blender_handar.calibration import StereoCalibration
from blender_handar.perception import HandDetector
from blender_handar.perception.faces import detect_faces, face_ellipse, on_face
from blender_handar.tracker import Tracker, TrackerSettings

W, H, F, B = 640, 480, 600.0, 0.06
PHOTO = "1528664299.56_pic00124.jpg"      # a pointing hand beside the person's face
BOX = (149, 41, 282, 343)                  # its labelled hand box (labels.csv, 800x600)


def shift(img, d):
    return cv2.warpAffine(img, np.float32([[1, 0, -d], [0, 1, 0]]), (img.shape[1], img.shape[0]),
                          flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


@pytest.fixture(scope="module")
def pair(data_dir):
    img = cv2.resize(cv2.imread(str(data_dir / "real_hands" / "images" / PHOTO)), (W, H), interpolation=cv2.INTER_AREA)
    s = W / 800.0
    x0, y0, x1, y1 = (int(round(v * s)) for v in BOX)
    hand = np.zeros((H, W), np.uint8)
    hand[y0:y1, x0:x1] = HandDetector().segment(img)[y0:y1, x0:x1]
    faces = detect_faces(img)
    assert faces, "the photo shows a face"
    face = np.zeros((H, W), np.uint8)
    for b in faces:
        c, axes = face_ellipse(b)
        cv2.ellipse(face, c, axes, 0, 0, 360, 255, -1)
    face[hand > 0] = 0
    near = cv2.dilate(np.maximum(hand, face), np.ones((9, 9), np.uint8))
    right = shift(cv2.inpaint(img, near, 5, cv2.INPAINT_TELEA), F * B / 3.0)
    for layer, z in ((face, 0.65), (hand, 0.45)):
        sel = shift(layer, F * B / z) > 127
        right[sel] = shift(img, F * B / z)[sel]
    K = np.array([[F, 0, W / 2], [0, F, H / 2], [0, 0, 1]], np.float64)
    return img, right, StereoCalibration.rectified_identity(K, B, (W, H)), faces


def track(pair, **kw):
    img, right, cal, _ = pair
    return Tracker(cal, TrackerSettings(anchor_hand="any", **kw), rectified_input=True,
                   independent=True).process(img, right, 0.0)


def test_without_face_handling_the_near_face_is_read_as_a_hand(pair):
    res = track(pair, face_interval=0)
    assert any(on_face(h.palm_center_px, b) for h in res.hands for b in pair[3])


def test_the_near_face_is_not_a_hand_and_the_hand_is_still_found(pair):
    res = track(pair)
    assert not any(on_face(h.palm_center_px, b) for h in res.hands for b in pair[3])
    s = W / 800.0
    inside = [h for h in res.hands if BOX[0] * s <= h.palm_center_px[0] <= BOX[2] * s
              and BOX[1] * s <= h.palm_center_px[1] <= BOX[3] * s]
    assert inside and abs(inside[0].palm_center_m[2] - 0.45) < 0.03


def test_faces_are_looked_for_every_interval_pairs(pair):
    img, right, cal, _ = pair
    tr = Tracker(cal, TrackerSettings(face_interval=3), rectified_input=True)
    looks = []
    import blender_handar.perception.faces as faces_mod
    orig = faces_mod.detect_faces
    faces_mod.detect_faces = lambda *a, **k: looks.append(1) or orig(*a, **k)
    try:
        for i in range(7):
            tr.process(img, right, i / 30.0)
    finally:
        faces_mod.detect_faces = orig
    assert len(looks) == 3          # pairs 0, 3 and 6


def test_the_face_is_out_of_both_masks(pair):
    img, right, cal, faces = pair

    def face_cover(**kw):
        tr = Tracker(cal, TrackerSettings(anchor_hand="any", **kw), rectified_input=True, independent=True)
        tr.debug = True
        tr.process(img, right, 0.0)
        d = tr.last_debug
        k = d["mask_scale"]
        x, y, w, h = faces[0]
        core = d["mask_left"][int((y + 0.25 * h) / k):int((y + 0.75 * h) / k), int((x + 0.25 * w) / k):int((x + 0.75 * w) / k)]
        n_right = int((d["mask_right"] > 0).sum())
        return float((core > 0).mean()), n_right

    with_faces, right_px = face_cover()
    without, right_px0 = face_cover(face_interval=0)
    assert without > 0.5            # the face at 0.65 m passes the depth gate with the hand's colour ...
    assert with_faces < 0.05        # ... and is no longer in the left mask
    assert right_px < 0.8 * right_px0   # nor in the right one (its near region is the left one's, shifted)


def test_face_pixels_keep_a_hand_in_front_and_ignore_a_face_beyond_the_gate():
    from blender_handar.commands.bench import ideal_rig
    from blender_handar.depthseg import DepthSegmenter
    from blender_handar.stereo import StereoRig

    seg = DepthSegmenter(StereoRig(ideal_rig(), rectified_input=True))
    k = seg.k
    H, W = 480 // k, 640 // k
    box = (200, 100, 160, 160)                       # a face box in the 640x480 left image
    near = np.zeros((H, W), np.uint8)
    d = np.zeros((H, W), np.float32)
    near[25:65, 50:90] = 1
    d[25:65, 50:90] = 14.0                           # the face, within reach (0.64 m at 600 px, 60 mm)
    near[45:65, 60:75] = 1
    d[45:65, 60:75] = 20.0                           # a hand held in front of it (0.45 m)
    cut = seg._face_pixels(near, d, [box])
    assert cut is not None
    assert cut[30, 55] == 1 and cut[50, 65] == 0     # the face goes, the hand in front of it stays
    far = near.copy()
    far[25:65, 50:90] = 0                            # the face beyond the gate: not near at all ...
    far[45:65, 60:75] = 1                            # ... only a hand beside where it is
    assert seg._face_pixels(far, d, [box]) is None


def test_a_face_box_on_a_tracked_palm_is_not_used():
    from blender_handar.commands.bench import ideal_rig
    from blender_handar.tracker import _Track

    tr = Tracker(ideal_rig(), TrackerSettings())
    tr._now = 1.0
    t = _Track(1, tr.settings)
    t.last_seen, t.last, t.px = 0.95, object(), (300.0, 200.0)
    tr.tracks.append(t)
    on_hand, elsewhere = (250, 150, 100, 100), (450, 50, 120, 120)
    assert tr._faces_without_hands([on_hand, elsewhere]) == [elsewhere]
    t.last_seen = 0.0                                   # not live any more: the box counts again
    assert tr._faces_without_hands([on_hand, elsewhere]) == [on_hand, elsewhere]
