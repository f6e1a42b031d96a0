"""Roles over time (Tracker._update): the anchor's content stays with the anchor hand when the other hand's track
took the role for a while, or when the anchor's detection fails for a frame (scripted detector, exact geometry)."""

import numpy as np

from blender_handar.commands.bench import hand_template, ideal_rig, planar_hand_pair, pose_matrix, truth_hands
from blender_handar.tracker import Tracker, TrackerSettings
from tests.helpers import Scripted

FPS = 30.0
FLAT = np.full((480, 640, 3), 100, np.uint8)
TEMPLATE = hand_template()


def _hands(cal, position, posture="open"):
    _, _, truth = planar_hand_pair(cal, pose_matrix(position, 0, 0, 0), template=TEMPLATE, bg=FLAT)
    return truth_hands(cal, truth, posture=posture)


def _run(script, **kw):
    tr = Tracker(ideal_rig(), TrackerSettings(**kw),
                 detector=(Scripted([[h[0] for h in f] for f in script]), Scripted([[h[1] for h in f] for f in script])))
    return [tr.process(FLAT, FLAT, i / FPS) for i in range(len(script))]


def test_former_anchor_seen_open_takes_the_role_back_from_an_unseen_anchor():
    cal = ideal_rig()
    a = _hands(cal, [-0.08, 0.0, 0.45])                   # the anchor hand, open
    p = _hands(cal, [0.09, 0.02, 0.40], posture="point")  # the other hand pointing ...
    o = _hands(cal, [0.09, 0.02, 0.40])                   # ... then read open
    # the anchor out of sight beyond the hold time (the other hand, open, takes the role: no claim), then the anchor
    # back in view, open, while the other hand has left
    script = [[a, p]] * 4 + [[o]] * 12 + [[a]] * 5
    res = _run(script, anchor_claim_s=0.0)
    first = res[0].anchor.id
    assert res[15].anchor is not None and res[15].anchor.id != first and res[15].anchor.state == "tracking"
    # the anchor's own track is seen open again while the role's holder is out of sight: it carries the content at
    # once (not after the other track's hold time)
    assert all(r.anchor is not None and r.anchor.id == first and r.anchor.state == "tracking"
               and r.anchor.camera_from_palm is not None for r in res[16:])
    assert all(h.role == "pointer" for r in res[16:] for h in r.hands if h.id != first)


def test_other_hand_does_not_take_the_role_when_the_former_anchor_is_missed_for_a_frame():
    cal = ideal_rig()
    a = _hands(cal, [-0.08, 0.0, 0.45])
    g = _hands(cal, [-0.08, 0.0, 0.45], posture="grab")   # the anchor seen again, closed (read grab)
    p = _hands(cal, [0.09, 0.02, 0.40], posture="point")
    o = _hands(cal, [0.09, 0.02, 0.40])
    # the anchor closes, is out of sight beyond the hold time (loses the role), is back closed; the other hand opens;
    # one frame (23) where the anchor's detection fails
    script = [[a, p]] * 4 + [[g, p]] * 4 + [[p]] * 10 + [[g, p]] * 2 + [[g, o]] * 3 + [[o]] + [[g, o]] * 3
    res = _run(script)
    first = res[0].anchor.id
    assert not any(r.anchor is not None and r.anchor.id != first and r.anchor.state == "tracking" for r in res)
    # (the claim runs out: anchor_claim_s after the anchor was last open, the other hand takes over)
    res = _run(script, anchor_claim_s=0.0)
    assert any(r.anchor is not None and r.anchor.id != first and r.anchor.state == "tracking" for r in res)


def _meas(position, posture="open", with_pose=True, fingers=5):
    """A hand-made measurement (palm facing the camera, fingers up) for Tracker._update."""
    import types

    from blender_handar.commands.bench import pose_matrix
    from blender_handar.tracker import Measurement

    c = np.asarray(position, np.float64)
    hand = types.SimpleNamespace(posture=posture, extended_fingers=fingers, confidence=1.0, palm_radius=40.0,
                                 fingertips=[(0.0, 0.0)] * 3, handedness="unknown", palm_center=(0.0, 0.0))
    P = pose_matrix(c) if with_pose else None
    return Measurement(hand=hand, center=c, normal=np.array([0.0, 0.0, -1.0]), pose=P, fingertips=[],
                       palm_center_px=(0.0, 0.0), image_x=float(c[0]), radius_m=None, area_m2=None)


def test_an_open_view_agreeing_with_the_anchors_last_pose_stays_the_anchors():
    tr = Tracker(ideal_rig(), TrackerSettings(), detector=(Scripted([]), Scripted([])))
    tr._now = 0.0
    ca = np.array([-0.05, 0.0, 0.45])
    near = ca + [0.08, 0.0, 0.0]        # the other hand, open, 8 cm beside the anchor
    frames = [[_meas(ca), _meas(near)]] * 5
    # the anchor read "other" without a pose 9 cm off (the other hand's fingers at its palm), the other hand not seen
    frames += [[_meas(ca + [0.0, 0.09, 0.0], posture="other", with_pose=False, fingers=1)]]
    # the anchor's own open view again: 9 cm from its track's last position, 8 cm from the other track's
    frames += [[_meas(ca)]] * 3
    out = []
    for i, meas in enumerate(frames):
        tr._now = i / FPS
        out.append(tr._update(meas, i / FPS))
    first = next(h.id for h in out[0] if h.role == "anchor")
    for hands in out[6:]:
        a = next(h for h in hands if h.role == "anchor")
        assert a.id == first and a.state == "tracking"
        assert np.allclose(np.asarray(a.camera_from_palm)[:3, 3], ca, atol=2e-3)


def test_a_left_hand_unpaired_beside_a_merged_right_blob_is_paired_by_its_depth():
    from blender_handar.stereo import _pts

    cal = ideal_rig()
    a = _hands(cal, [-0.08, 0.0, 0.45])
    b = _hands(cal, [0.09, 0.02, 0.40])
    tr = Tracker(cal, TrackerSettings(d0_step_px=0.0), detector=(Scripted([]), Scripted([])))
    d_true = float(tr.rig.depth_to_disparity(0.45))

    class Seg:  # the depth pass's disparity over a blob (DepthSegmenter.blob_disparity)
        def blob_disparity(self, contour, center=None, radius=0.0):
            return d_true

    tr.segmenter = Seg()
    hl, hr = [a[0], b[0]], [b[1]]                 # the right view: one blob (the hands merged there)
    got = tr._unpaired_by_depth(hl, hr, [(1, 0, None, None, 70.0)], (None, None, 1.0), [None, None])
    assert [(i, j) for i, j, *_ in got] == [(0, 1)] and len(hr) == 2
    assert abs(got[0][4] - d_true) < 1e-9
    assert np.allclose(_pts(hr[1], "contour"), _pts(a[0], "contour") - [d_true, 0.0], atol=1.0)
    # as many right blobs as left hands: the outline association's answer stands
    assert tr._unpaired_by_depth(hl, [b[1], a[1]], [(1, 0, None, None, 70.0)], (None, None, 1.0), [None, None]) == []
    # a disparity far from the track's: not that hand
    assert tr._unpaired_by_depth(hl, [b[1]], [(1, 0, None, None, 70.0)], (None, None, 1.0),
                                 [0.5 * d_true, None]) == []
