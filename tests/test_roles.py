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
