"""Touching hands in the depth mask: Tracker._split_touching cuts the finger-thin part that joins two hand-sized
blobs when two tracks are live but the mask holds one blob (the pointer's fingers on the anchor's thumb at the
same depth), and leaves the mask alone otherwise."""

import cv2
import numpy as np

from blender_handar.commands.bench import ideal_rig
from blender_handar.tracker import Tracker, TrackerSettings, _Track


def two_hands_joined(bar: bool = True) -> np.ndarray:
    m = np.zeros((120, 213), np.uint8)
    cv2.circle(m, (55, 60), 18, 255, -1)          # two palm-sized pieces ...
    cv2.circle(m, (155, 60), 18, 255, -1)
    cv2.rectangle(m, (55, 100), (70, 119), 255, -1)   # ... with forearms to the border
    cv2.rectangle(m, (150, 100), (165, 119), 255, -1)
    cv2.rectangle(m, (55, 75), (70, 100), 255, -1)
    cv2.rectangle(m, (150, 75), (165, 100), 255, -1)
    if bar:
        cv2.rectangle(m, (70, 58), (140, 61), 255, -1)   # ... joined by a finger 4 px thick
    return m


def tracker_with_live_tracks(n: int) -> Tracker:
    tr = Tracker(ideal_rig(), TrackerSettings())
    tr._now = 1.0
    for i in range(n):
        t = _Track(i + 1, tr.settings)
        t.last_seen = 0.95
        tr.tracks.append(t)
    return tr


def n_blobs(m) -> int:
    return cv2.connectedComponents((m > 0).astype(np.uint8))[0] - 1


def test_two_live_tracks_and_one_blob_is_cut_in_two():
    m = two_hands_joined()
    assert n_blobs(m) == 1
    out = tracker_with_live_tracks(2)._split_touching(m)
    assert n_blobs(out) == 2
    assert out.dtype == np.uint8 and set(np.unique(out)) <= {0, 255}
    # the cut removes the thin joint only: the palms and forearms stay
    assert (out > 0).sum() >= (two_hands_joined(bar=False) > 0).sum() * 0.97


def test_one_live_track_or_enough_blobs_leave_the_mask_alone():
    m = two_hands_joined()
    assert tracker_with_live_tracks(1)._split_touching(m) is m
    apart = two_hands_joined(bar=False)
    assert tracker_with_live_tracks(2)._split_touching(apart) is apart
    stale = tracker_with_live_tracks(2)
    for t in stale.tracks:
        t.last_seen = 0.0                           # not seen within the hold time: not live
    assert stale._split_touching(m) is m
