"""Speed shortcuts of the perception core give exactly what the plain steps give (untimed: behaviour only): per-label
maxima without ufunc.at, the bridge cut's uint8 label tables and its one-piece-per-blob exit, the mask split that
labels once, the skin posterior's cached non-skin terms."""

import glob
import os

import cv2
import numpy as np
import pytest

from blender_handar.perception import detector as D
from blender_handar.perception import features as F
from blender_handar.perception import skin as S
from tests.helpers import cut_bridges_plain


@pytest.fixture(scope="module")
def photos(root):
    paths = sorted(glob.glob(os.path.join(str(root), "tests", "data", "real_hands", "images", "*.jpg")))
    assert paths
    return [cv2.resize(cv2.imread(p), (640, 480), interpolation=cv2.INTER_AREA) for p in paths[::4]]


def test_label_max_is_ufunc_at():
    rng = np.random.default_rng(5)
    for n, k, dt in ((0, 3, np.uint16), (1, 2, np.uint16), (50, 4, np.uint16), (3000, 40, np.int32), (700, 300, np.int32)):
        labs = rng.integers(0, k, n).astype(dt)
        vals = rng.random(n).astype(np.float32) * 10
        ref = np.zeros(k)
        np.maximum.at(ref, labs, vals)
        assert np.array_equal(F._label_max(F._label_groups(labs), vals, np.zeros(k)), ref)
        # min, from a sentinel start, in float32 (the bridge cut's use)
        ref = np.full(k, np.float32(1e9))
        np.minimum.at(ref, labs, vals)
        got = F._label_max(F._label_groups(labs), vals, np.full(k, np.float32(1e9)), np.minimum)
        assert got.dtype == np.float32 and np.array_equal(got, ref)


def _masks(photos):
    det = D.HandDetector(adapt=False, use_faces=False)
    rng = np.random.default_rng(2)
    out = []
    for im in photos:
        p, _small, _s, _faces = det.probability(im)
        for thr in (60, 30):
            m = det._mask_from_prob(p, thr)
            # two blobs joined by a strand (cut), and two solid pieces in two separate blobs (not cut)
            m2 = m.copy()
            m2[20:60, 10:40] = 1
            m2[20:60, 70:100] = 1
            m2[38:41, 40:70] = 1
            m3 = m.copy()
            m3[100:150, 10:60] = 1
            m3[100:150, 64:110] = 1
            out += [m, m2, m3]
    # speckle, and a grid of 380 small squares joined by 1-pixel strands (more than 255 solid pieces: the float
    # label maps' path)
    sp = (rng.random((160, 213)) < 0.55).astype(np.uint8)
    out.append(cv2.morphologyEx(sp, cv2.MORPH_CLOSE, np.ones((2, 2), np.uint8)))
    grid = np.zeros((160, 213), np.uint8)
    for y in range(1, 156, 8):
        for x in range(1, 200, 11):
            grid[y:y + 5, x:x + 5] = 1
            grid[y + 2, x + 5:x + 11] = 1
    out.append(grid)
    return out


def test_bridge_cut_shortcuts_give_the_plain_cut(photos):
    cut = 0
    masks = _masks(photos)
    k3 = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
    assert cv2.connectedComponents(cv2.morphologyEx(masks[-1], cv2.MORPH_OPEN, k3), connectivity=8)[0] > 300
    for m in masks:
        blobs = cv2.connectedComponents(m, connectivity=8)[1]
        for width, piece, rel in ((5, 136, 0.12), (5, 12, 0.01), (3, 5, 0.01), (3, 12, 0.05), (9, 24, 0.2),
                                  (13, 24, 0.2)):
            ref = cut_bridges_plain(m, width, piece, rel)
            for b in (None, blobs):
                got = D.cut_bridges(m, width, piece, rel, blobs=b)
                assert np.array_equal(got, ref), (width, piece, rel, b is None)
                if np.array_equal(ref, m):
                    assert got is m   # (nothing cut: the mask itself, which callers test by identity)
            cut += int(not np.array_equal(ref, m))
    assert cut, "some masks had bridges to cut"
    assert not np.array_equal(cut_bridges_plain(masks[-1], 3, 5, 0.01), masks[-1]), "the grid's strands are cut"


def test_mask_split_labelling_once_is_the_plain_split(photos):
    det = D.HandDetector(adapt=False, use_faces=False)
    plain = D.HandDetector(adapt=False, use_faces=False)
    for m in _masks(photos)[:-2]:   # (the photos' masks and the added blobs)
        got = det._split_mask(m, [])
        ref = D.cut_bridges(m, plain.bridge_width, max(12, int(plain.min_area_frac * m.size)), plain.min_relative_area)
        ref = plain._cut_finger_bridges(ref)
        assert np.array_equal(got, ref)
        # the labelling left for the blob analysis is the one of the split mask
        if det._cc_cache is not None:
            n, lab, st = det._cc_cache[1]
            n2, lab2, st2, _ = cv2.connectedComponentsWithStats(det._cc_cache[0], connectivity=8)
            assert n == n2 and np.array_equal(lab, lab2) and np.array_equal(st[1:], st2[1:])


def test_posterior_cached_terms_are_the_plain_formula(photos):
    model = S.SkinModel()
    for im in photos[:3]:
        ycc = S.shifted_ycc(cv2.resize(im, (213, 160)))
        n = model.generic_non
        sub = ycc[::2, ::2]
        hi = cv2.GaussianBlur(S.chroma_hist(sub), (5, 5), 1.2)
        hi /= max(float(hi.sum()), 1e-9)
        mixed = (1 - model.image_weight) * n + model.image_weight * hi
        mass = cv2.boxFilter(hi, -1, (9, 9), normalize=False, borderType=cv2.BORDER_CONSTANT)
        nn = np.where(mass > S.DOMINANT, mixed, np.minimum(mixed, S.MAX_ODDS_DROP * n))
        ps = model.prior * model.generic_skin
        ref = (ps / (ps + (1 - model.prior) * nn + 1e-12) * 255.0).astype(np.float32)
        assert np.array_equal(model.posterior_table(ycc), ref)
    # a new non-skin likelihood or image weight is picked up (the cache follows the model)
    model.image_weight = 0.3
    n_mix, _ = model._non_terms()
    assert np.array_equal(n_mix, (1 - 0.3) * model.generic_non)
    model.generic_non = model.generic_non * np.float32(2.0)
    _, n_cap = model._non_terms()
    assert np.array_equal(n_cap, S.MAX_ODDS_DROP * model.generic_non)
