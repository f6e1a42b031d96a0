"""The detector's speed shortcuts give exactly what the plain code gives (untimed: behaviour only). Each reference
below is the plain version the shortcut replaced, run on the shared photos."""

import glob
import os

import cv2
import numpy as np
import pytest

from blender_handar.perception import detector as D
from blender_handar.perception import skin as S
from tests.helpers import cut_bridges_plain


def _photos(root, n=6):
    paths = sorted(glob.glob(os.path.join(str(root), "tests", "data", "real_hands", "images", "*.jpg")))
    assert paths
    return [cv2.imread(p) for p in paths[:: max(1, len(paths) // n)][:n]]


@pytest.fixture(scope="module")
def photos(root):
    return [cv2.resize(im, (640, 480), interpolation=cv2.INTER_AREA) for im in _photos(root)]


def test_third_size_reduction_is_the_bilinear_one(root):
    d = D.HandDetector()
    for im in _photos(root, 4):
        for w, h in ((640, 480), (700, 500), (767, 577), (514, 300)):
            img = cv2.resize(im, (w, h))
            k = d._factor(w)
            assert k == 3
            sw, sh = w // k, h // k
            ref = cv2.resize(img[: sh * k, : sw * k], (sw, sh), interpolation=cv2.INTER_LINEAR)
            _, small, s = d._prepare(img)
            assert s == 1.0 / 3 and small.shape == ref.shape and np.array_equal(small, ref)


def _grey_shift_ref(ycc):
    sub = ycc[::4, ::4].reshape(-1, 3)
    y = sub[:, 0]
    keep = (y > 40) & (y < 245)
    if keep.sum() < 16:
        return 0.0, 0.0
    cr = float(np.median(sub[keep, 1])) - 128.0
    cb = float(np.median(sub[keep, 2])) - 128.0
    return float(np.clip(cr, -S.MAX_SHIFT, S.MAX_SHIFT)), float(np.clip(cb, -S.MAX_SHIFT, S.MAX_SHIFT))


def test_histogram_medians_equal_np_median(photos):
    rng = np.random.default_rng(3)
    for n in (1, 2, 3, 16, 17, 1000):
        v = rng.integers(0, 256, n).astype(np.uint8)
        assert D._median_u8(v.reshape(1, -1)) == float(np.median(v))
        assert S._median_hist(np.bincount(v, minlength=256)) == float(np.median(v))
    for im in photos:
        g = cv2.cvtColor(im, cv2.COLOR_BGR2GRAY)
        assert D._median_u8(g[::4, ::4]) == float(np.median(g[::4, ::4]))
        for img in (im, (im * 0.4).astype(np.uint8), cv2.add(im, 90), np.zeros_like(im)):
            ycc = cv2.cvtColor(img, cv2.COLOR_BGR2YCrCb)
            assert S.grey_shift(ycc) == _grey_shift_ref(ycc)


def _probability_ref(model, ycc):
    table = model.posterior_table(ycc)
    p = cv2.calcBackProject([ycc], [1, 2], table, [0, 256, 0, 256], 1)
    y = ycc[..., 0]
    p[(y < 25) | (y > 252)] = 0
    return p


def _chroma_hist_ref(ycc, mask=None):
    if mask is None:
        y = ycc[..., 0]
        mask = ((y > 25) & (y < 250)).astype(np.uint8)
    return cv2.calcHist([ycc], [1, 2], mask, [S.BINS, S.BINS], [0, 256, 0, 256])


def test_skin_probability_and_learning_unchanged(photos):
    model = S.SkinModel()
    for im in photos:
        ycc = S.shifted_ycc(cv2.resize(im, (213, 160)))
        assert np.array_equal(model.probability(None, ycc), _probability_ref(model, ycc))
        assert np.array_equal(S.chroma_hist(ycc[::2, ::2]), _chroma_hist_ref(ycc[::2, ::2]))
        disc = np.zeros(ycc.shape[:2], np.uint8)
        cv2.circle(disc, (100, 80), 40, 255, -1)
        # the plain update: 0/1 mask of mask > 0 and 30 < Y < 245, its chroma histogram blurred and normalised
        m = (disc > 0).astype(np.uint8)
        y = ycc[..., 0]
        m &= ((y > 30) & (y < 245)).astype(np.uint8)
        h = cv2.GaussianBlur(_chroma_hist_ref(ycc, m), (5, 5), 1.2)
        h /= max(float(h.sum()), 1e-9)
        ref = h if model.person is None else 0.7 * model.person + 0.3 * h
        assert model.learn_person(ycc, disc.astype(bool), weight=0.3)
        assert np.array_equal(model.person, ref)


def _mask_from_prob_ref(det, p, threshold):
    p = cv2.GaussianBlur(p, (3, 3), 0)
    low = (p >= int(threshold * det.low_ratio)).astype(np.uint8)
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
    low = cv2.morphologyEx(low, cv2.MORPH_OPEN, k)
    low = cv2.morphologyEx(low, cv2.MORPH_CLOSE, k)
    n, lab = cv2.connectedComponents(low, connectivity=8)
    if n <= 1:
        return low
    strong = np.zeros(n, bool)
    strong[lab[p >= threshold]] = True
    strong[0] = False
    return strong[lab].astype(np.uint8)


def test_masks_and_bridge_cuts_unchanged(photos):
    det = D.HandDetector(adapt=False, use_faces=False)
    cut = 0
    for im in photos:
        p, small, s, faces = det.probability(im)
        for thr in (60, 36, 20):
            m = det._mask_from_prob(p, thr)
            assert np.array_equal(m, _mask_from_prob_ref(det, p, thr))
            # two pieces joined by a strand: the strand is cut by both
            m2 = m.copy()
            m2[20:60, 10:40] = 1
            m2[20:60, 70:100] = 1
            m2[38:41, 40:70] = 1
            for width, piece, rel in ((5, 12, 0.12), (9, 24, 0.2), (13, 24, 0.2)):
                for mm in (m, m2):
                    ref = cut_bridges_plain(mm, width, piece, rel)
                    got = D.cut_bridges(mm, width, piece, rel)
                    assert np.array_equal(got, ref)
                    cut += int(not np.array_equal(ref, mm))
    assert cut, "some masks had bridges to cut"


def _relearn_ref(ycc, seed, passes, sh=D.RELEARN_Y):
    ny = 256 >> sh
    idx = ((ycc[..., 0] >> sh).astype(np.int32) << 10) | ((ycc[..., 1] >> 3).astype(np.int32) << 5) | \
        (ycc[..., 2] >> 3).astype(np.int32)
    k3 = np.ones((3, 3), np.uint8)
    y = ycc[..., 0]
    valid = (y > 20) & (y < 250)
    m = seed
    for _ in range(passes):
        core = cv2.erode(m, k3)
        if int(core.sum()) < 20:
            core = m
        away = cv2.dilate(m, np.ones((7, 7), np.uint8)) == 0
        f = np.bincount(idx[(core > 0) & valid], minlength=ny * 1024).astype(np.float32)
        b = np.bincount(idx[away & valid], minlength=ny * 1024).astype(np.float32)
        q = (f + 0.5) / (f + b + 1.0)
        pq = cv2.GaussianBlur((q * 255).astype(np.uint8)[idx], (5, 5), 0)
        nm = cv2.morphologyEx((pq >= 128).astype(np.uint8), cv2.MORPH_OPEN, k3)
        n, lab = cv2.connectedComponents(nm, connectivity=8)
        keep = np.zeros(n, bool)
        keep[lab[(m > 0) & (nm > 0)]] = True
        keep[0] = False
        m = keep[lab].astype(np.uint8)
        if not m.any():
            break
    return m


def test_relearning_and_context_unchanged(photos):
    det = D.HandDetector(adapt=False, use_faces=False)
    n = 0
    for im in photos:
        hands = det.detect(im)
        lab = det._last_lab
        seed = np.zeros(lab.shape, np.uint8)
        for hd in hands:
            seed[lab == hd.details["blob"]] = 1
        for passes in (1, 2):
            assert np.array_equal(det._relearn(det._ycc, seed, passes), _relearn_ref(det._ycc, seed, passes))
        # the context cues of every analysed blob, counted the plain way
        for hd, _sc, _why in det.last_candidates:
            j = hd.details["blob"]
            x, y, w, h = hd.bbox
            H, W = lab.shape
            gx, gy = int(0.3 * w) + 2, int(0.3 * h) + 2
            x0, y0, x1, y1 = max(0, x - gx), max(0, y - gy), min(W, x + w + gx), min(H, y + h + gy)
            wj = lab[y0:y1, x0:x1] == j
            m01 = (lab > 0).astype(np.uint8)
            got = det._context(hd, lab, j, m01)
            assert got["frag"] == (int(np.count_nonzero(m01[y0:y1, x0:x1])) - int(np.count_nonzero(wj))) / max(1.0, hd.area)
            hist = cv2.calcHist([np.ascontiguousarray(det._gray[y0:y1, x0:x1])], [0], wj.view(np.uint8), [256],
                                [0, 256]).ravel()
            if float(hist.sum()) > 20:
                c = np.cumsum(hist)
                nn = float(hist.sum())
                assert got["shade"] == float(np.searchsorted(c, 0.9 * nn) - np.searchsorted(c, 0.1 * nn))
            else:
                assert "shade" not in got
            n += 1
    assert n


def test_boxed_labelling_is_the_frame_labelling(photos):
    from blender_handar.perception.features import cc_stats
    det = D.HandDetector(adapt=False, use_faces=False)
    boxed = 0
    for im in photos:
        p, small, s, faces = det.probability(im)
        m = det._mask_from_prob(p)
        # (content at odd and even offsets: OpenCV numbers components by the 2x2 blocks they start in)
        for mm in (m, np.ascontiguousarray(np.pad(m[40:120, 50:150], ((41, 39), (51, 62)))),
                   np.ascontiguousarray(np.pad(m[40:120, 50:150], ((40, 40), (50, 63))))):
            n, lab, st, _ = cc_stats(mm)
            n2, lab2, st2 = D._cc_stats_boxed(mm)
            x, y, w, h = cv2.boundingRect(mm)
            boxed += int(w * h < 0.7 * mm.size)
            assert n2 == n and np.array_equal(lab2, lab) and np.array_equal(st2[1:], st[1:])
    assert boxed, "some masks were labelled on their box"


def test_boxed_labelling_numbers_components_as_the_frame_does():
    rng = np.random.default_rng(1)
    from blender_handar.perception.features import cc_stats
    for off in ((11, 7), (10, 6), (11, 6), (0, 1)):
        m = cv2.dilate((rng.random((60, 80)) < 0.08).astype(np.uint8), np.ones((2, 2), np.uint8))
        frame = np.zeros((160, 213), np.uint8)
        frame[off[0]:off[0] + 60, off[1]:off[1] + 80] = m
        n, lab, st, _ = cc_stats(frame)
        n2, lab2, st2 = D._cc_stats_boxed(frame)
        assert n2 == n and np.array_equal(lab2, lab) and np.array_equal(st2[1:], st[1:])


def test_person_learning_from_a_few_pixels(photos):
    model = S.SkinModel()
    ycc = S.shifted_ycc(cv2.resize(photos[0], (213, 160)))
    for pts in ([(50, 60)], [(50, 60), (51, 60)], [(10, 10), (150, 100)]):
        m = np.zeros(ycc.shape[:2], np.uint8)
        for (x, y) in pts:
            m[y, x] = 255
        assert not model.learn_person(ycc, m) and model.person is None   # (fewer than 30 pixels)
    m = np.zeros(ycc.shape[:2], np.uint8)
    m[20:26, 30:36] = 7   # 36 pixels of any non-zero value
    assert model.learn_person(ycc, m) == (int(np.count_nonzero((ycc[20:26, 30:36, 0] > 30) & (ycc[20:26, 30:36, 0] < 245))) >= 30)


def _relearn_hands_ref(det, hands, s, faces, full_wh):
    """The re-learning step without its shortcut: always analyses the re-learnt mask."""
    import math
    lab = det._last_lab
    seed = np.zeros(lab.shape, np.uint8)
    for hd in hands:
        j = hd.details.get("blob")
        if j is not None:
            seed[lab == j] = 1
    if not seed.any():
        return hands
    cand = det.last_candidates
    m = det._split_mask(det._relearn(det._ycc, seed, int(D.RELEARN)), faces)
    hands2 = det._hands_from_small_mask(m, s, faces, full_wh)
    ok = bool(hands2)
    if ok:
        lab2 = det._last_lab
        new = np.zeros(lab2.shape, bool)
        for hd in hands2:
            new |= lab2 == hd.details.get("blob", -1)
        a0, a1 = float(seed.sum()), float(new.sum())
        kept = float(np.count_nonzero(new & (seed > 0))) / max(1.0, a0)
        ok = kept >= D.RELEARN_AREA[0] and a1 <= D.RELEARN_AREA[1] * a0
        ok = ok and all(any(math.hypot(h2.palm_center[0] - h1.palm_center[0], h2.palm_center[1] - h1.palm_center[1])
                            <= D.RELEARN_MOVE * max(h1.palm_radius, h2.palm_radius) for h1 in hands) for h2 in hands2)
    if ok:
        return hands2
    det.last_candidates, det._last_lab = cand, lab
    return hands


def test_relearning_shortcut_gives_the_plain_answer(photos):
    det = D.HandDetector(adapt=False, use_faces=False)
    pruned = 0
    for im in photos:
        p, small, s, faces = det.probability(im)
        m = det._candidate_mask(p, faces)
        hands = det._hands_from_small_mask(m, s, faces, (640, 480))
        if not hands:
            continue
        lab, cands = det._last_lab, det.last_candidates
        # the first look's hands, and the same hand with a seed grown over the room (re-learning keeps little)
        grown = lab.copy()
        j = hands[0].details["blob"]
        grown[(grown == 0) & (cv2.dilate((lab == j).astype(np.uint8), np.ones((41, 41), np.uint8)) > 0)] = j
        for seed_lab in (lab, grown):
            det._last_lab, det.last_candidates = seed_lab, cands
            ref = _relearn_hands_ref(det, hands, s, faces, (640, 480))
            ref_state = (_key_list(det.last_candidates), det._last_lab is seed_lab)
            det._last_lab, det.last_candidates = seed_lab, cands
            seed = np.isin(seed_lab, [hd.details["blob"] for hd in hands]).astype(np.uint8)
            mm = det._split_mask(det._relearn(det._ycc, seed, int(D.RELEARN)), faces)
            pruned += int(np.count_nonzero(mm & seed) / max(1.0, float(seed.sum())) < D.RELEARN_AREA[0])
            det._cc_cache = None
            got = det._relearn_hands(hands, s, faces, (640, 480))
            assert [(h.to_json(), h.contour.tobytes()) for h in got] == [(h.to_json(), h.contour.tobytes()) for h in ref]
            assert (_key_list(det.last_candidates), det._last_lab is seed_lab) == ref_state
    assert pruned, "the shortcut was taken on some seed"


def _key_list(cands):
    return [(hd.to_json(), why) for hd, _sc, why in cands]
