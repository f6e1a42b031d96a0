"""The colour table's growth decisions have hysteresis: a chroma bin whose near-vs-background odds sit at ~0 (a hand
before a wall of its own colour) must not flip with frame-to-frame noise."""

import numpy as np

from blender_handar.handmask import HandMasker

IMG = np.full((48, 64, 3), 128, np.uint8)   # a grey frame: no grey-world shift
BIN = (19, 14)   # a 32-bin chroma histogram cell the skin model calls skin (Cr ~155, Cb ~115)


def _hist(lo_sign: float):
    """near core, far, ring histograms: BIN a little more (+) or less (-) typical of the near core than of the
    background; every other cell the same in all three."""
    h0 = np.full((32, 32), 1.0, np.float32)
    h1, h2 = h0.copy(), h0.copy()
    h0[BIN] = h1[BIN] = h2[BIN] = 50.0
    h0[BIN] *= 1.0 + 0.01 * lo_sign
    return [h / h.sum() for h in (h0, h1, h2)]


def _grows(lut) -> bool:
    r, c = 2 * BIN[0] + 1, 2 * BIN[1] + 1   # (the 64-bin table)
    return lut[r, c] == 128.0


def test_knife_edge_bin_keeps_its_decision():
    hm = HandMasker()
    assert hm.skin_table()[2 * BIN[0] + 1, 2 * BIN[1] + 1] > 0   # (the premise: a skin colour)
    assert _grows(hm.table(_hist(+1), IMG))
    assert _grows(hm.table(_hist(-1), IMG))        # noise below 0: still grows
    hm.reset()
    assert not _grows(hm.table(_hist(-1), IMG))    # without the last table: decided on its own odds
    assert not _grows(hm.table(_hist(+1), IMG))    # ... and it stays off on a small rise


def test_without_hysteresis_the_bin_flips():
    hm = HandMasker(hysteresis=0.0)
    assert _grows(hm.table(_hist(+1), IMG))
    assert not _grows(hm.table(_hist(-1), IMG))


def test_a_clear_change_still_switches():
    hm = HandMasker()
    assert _grows(hm.table(_hist(+1), IMG))
    assert not _grows(hm.table(_hist(-30), IMG))   # clearly more typical of the background now
