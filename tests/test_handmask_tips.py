"""Thin skin parts leaving the depth gate's near region (DepthSegmenter._extend_thin): fingertips that SGBM at 1/4
resolution gave the background's disparity join the near region when both their edges are found in the right view
at the hand's disparity; a face of skin colour just beyond the gate, touching a finger, does not."""

import cv2
import numpy as np
import pytest

from blender_handar.calibration import StereoCalibration
from blender_handar.depthseg import DepthSegmenter
from blender_handar.handmask import HandMasker
from blender_handar.stereo import StereoRig

W, H, F, B = 640, 480, 600.0, 0.06
SKIN = (110, 140, 190)      # BGR
FACE = (105, 135, 185)      # a face: skin as well
D_HAND, D_FACE, D_WALL = 20, 9, 3   # low-res disparities (d_min = 10.6: the face is just beyond the gate)


def _seg():
    K = np.array([[F, 0, W / 2], [0, F, H / 2], [0, 0, 1]], np.float64)
    seg = DepthSegmenter(StereoRig(StereoCalibration.rectified_identity(K, B, (W, H)), rectified_input=True))
    seg.handmask = None  # the near/far ratio's table (below) decides what is skin
    seg.tips = 8
    seg.tip_rows = 1
    return seg


def _scene(face=False):
    """Low-res (160x120) rectified views, the left view's true hand mask and the near region SGBM would give:
    a palm and four upright fingers at disparity 20 before a textured wall; the fingers' top 20 rows are not near
    (the background's disparity). ``face``: a wide skin blob at disparity 9 right of the little finger, touching
    it, and a strip of it next to the finger in the near region (block matching's fattening)."""
    rng = np.random.default_rng(1)
    wall = cv2.GaussianBlur(rng.uniform(0, 255, (120, 200, 3)).astype(np.uint8), (0, 0), 1.0)
    wall = (wall * 0.3 + np.array([160, 60, 40]) * 0.7).astype(np.uint8)  # bluish, textured
    hand = np.zeros((120, 160), bool)
    hand[60:110, 50:90] = True
    for x in (51, 61, 71, 81):
        hand[18:60, x:x + 5] = True
    views, masks = [], []
    for shift_h, shift_f, shift_w in ((0, 0, 0), (D_HAND, D_FACE, D_WALL)):
        img = wall[:, shift_w:shift_w + 160].copy()
        if face:
            fm = np.zeros((120, 160), bool)
            fm[5:70, 86 - shift_f:140 - shift_f] = True
            img[fm] = FACE
        hm = np.roll(hand, -shift_h, axis=1)
        img[hm] = SKIN
        views.append(img)
        masks.append(hm)
    near = hand.copy()
    near[:40] = False                                  # the fingertips lost by SGBM
    d = np.full((120, 160), float(D_WALL), np.float32)
    d[near] = D_HAND
    if face:
        d[5:70, 86:140][~hand[5:70, 86:140]] = D_FACE
        # block matching fattened the little finger onto the face: a strip of it is near, with the hand's disparity
        near[40:70, 86:112] = True
        d[40:70, 86:112] = D_HAND
    return views[0], views[1], hand, near.astype(np.uint8), d


def _ratio(*imgs):
    """A 32x32 near/far table that calls the skin colours 255 and everything else 0."""
    t = np.zeros((32, 32), np.float32)
    for img in imgs:
        ycc = cv2.cvtColor(img, cv2.COLOR_BGR2YCrCb)
        for c in (SKIN, FACE):
            m = np.all(img == np.array(c, np.uint8), axis=2)
            if m.any():
                cr, cb = ycc[m][0, 1], ycc[m][0, 2]
                t[cr // 8, cb // 8] = 255.0
    return t


def test_fingertips_join_with_the_hands_disparity():
    ll, rl, hand, near, d = _scene()
    seg = _seg()
    ycc = cv2.cvtColor(ll, cv2.COLOR_BGR2YCrCb)
    out, d2 = seg._extend_thin(ll, rl, ycc, d, near, _ratio(ll))
    tips = hand & (near == 0)
    got = out > 0
    # 8 steps from the near region: rows 32..39 of every finger (the tips beyond reach stay out)
    reach = tips.copy()
    reach[:32] = False
    assert got[reach].mean() > 0.95
    assert not (got & ~hand).any()                     # nothing but the fingers
    assert np.all(np.abs(d2[got & tips] - D_HAND) < 0.3)   # with the hand's disparity
    assert np.array_equal(got[near > 0], np.ones(int(near.sum()), bool))  # the near region itself is kept
    assert seg.last_tips == int((got & tips).sum())


def test_pieces_of_fewer_than_tip_rows_rows_are_left_out():
    ll, rl, hand, near, d = _scene()
    near[20:40] = hand[20:40]                          # only the top 2 rows of every finger are missing
    d[near > 0] = D_HAND
    seg = _seg()
    ycc = cv2.cvtColor(ll, cv2.COLOR_BGR2YCrCb)
    out, _ = seg._extend_thin(ll, rl, ycc, d, near, _ratio(ll))
    assert seg.last_tips == int((hand & (near == 0)).sum()) > 0
    seg.tip_rows = 3
    out, _ = seg._extend_thin(ll, rl, ycc, d, near, _ratio(ll))
    assert np.array_equal(out, near) and seg.last_tips == 0


def test_not_without_the_right_views_evidence():
    ll, rl, hand, near, d = _scene()
    seg = _seg()
    ycc = cv2.cvtColor(ll, cv2.COLOR_BGR2YCrCb)
    # the right view's fingers at another disparity (the tips really are the background's): nothing joins
    rl2 = rl.copy()
    fingers = np.roll(hand, -D_HAND, axis=1)
    fingers[40:] = False
    rl2[fingers] = ll[0, 0]
    rl2[np.roll(fingers, -2, axis=1)] = SKIN  # 2 px further: edges 2 px from where the left view's say
    out, _ = seg._extend_thin(ll, rl2, ycc, d, near, _ratio(ll))
    assert np.array_equal(out, near)


@pytest.mark.parametrize("width, tol", [(0.8, 1.5), (0.8, 1e3), (1e3, 1.5)])
def test_a_skin_coloured_face_beyond_the_gate_touching_a_finger_stays_out(width, tol):
    # each check alone keeps it out: the finger's run merged with the face is wide; and its edges in the right
    # view (finger and face apart there, at their own disparities) are not the left run's shifted
    ll, rl, hand, near, d = _scene(face=True)
    seg = _seg()
    seg.tip_width, seg.tip_tol = width, tol
    ycc = cv2.cvtColor(ll, cv2.COLOR_BGR2YCrCb)
    out, _ = seg._extend_thin(ll, rl, ycc, d, near, _ratio(ll, rl))
    face = np.zeros_like(hand)
    face[5:70, 86:140] = True
    face &= ~hand & (near == 0)
    assert not (out[face] > 0).any()
    # the fingers left of the face still join
    tips = hand & (near == 0)
    tips[:32] = False
    tips[:, 80:] = False
    assert (out[tips] > 0).mean() > 0.95


def test_through_masks_the_extension_only_adds():
    """Through masks() on a drawn pair (SGBM loses a few fingertip pixels): with the extension the masks hold the
    masks without it; off (tips = 0, the default) nothing is added."""
    rng = np.random.default_rng(3)
    wall = cv2.GaussianBlur(rng.uniform(0, 255, (H, W + 64, 3)).astype(np.uint8), (0, 0), 2.0)
    wall = (wall * 0.4 + np.array([150, 70, 50]) * 0.6).astype(np.uint8)
    hand = np.zeros((H, W), np.uint8)
    cv2.rectangle(hand, (260, 240), (400, 420), 255, -1)
    for i, x in enumerate((266, 302, 338, 374)):
        cv2.rectangle(hand, (x, 90 + 10 * i), (x + 18, 250), 255, -1)
    dh, dw = 4 * D_HAND, 4 * D_WALL
    left = wall[:, :W].copy()
    right = wall[:, dw:dw + W].copy()
    shade = np.array(SKIN, np.float32) * (0.9 + 0.1 * rng.uniform(size=(H, W, 1)))
    left[hand > 0] = shade[hand > 0].astype(np.uint8)
    hr = np.roll(hand, -dh, axis=1)
    right[hr > 0] = np.roll(shade, -dh, axis=1)[hr > 0].astype(np.uint8)
    seg_off, seg_on = _seg(), _seg()
    seg_off.tips = 0
    seg_on.handmask, seg_off.handmask = HandMasker(), HandMasker()
    m_off = seg_off.masks(left, right)
    m_on = seg_on.masks(left, right)
    assert m_off is not None and m_on is not None
    for a, b in zip(m_off, m_on):
        assert not ((a > 0) & (b == 0)).any()
    assert seg_off.last_tips == 0 and seg_on.last_tips > 0
