"""The Tracker's state machine with a scripted detector on exact geometry: pose recovery, identities, roles,
posture hysteresis, hold-then-lost timing, independent mode, the worker thread and the JSON contract."""

import json

import numpy as np

from blender_handar.commands.bench import hand_template, ideal_rig, planar_hand_pair, pose_matrix, truth_hands
from blender_handar.pose import angle_deg, rotation_angle_deg
from blender_handar.filters import OneEuroParams, PoseFilterParams
from blender_handar.stereo import StereoSettings
from blender_handar.tracker import FrameResult, Tracker, TrackerSettings, TrackerThread
from tests.helpers import Scripted

FPS = 30.0
FLAT = np.full((480, 640, 3), 100, np.uint8)   # no texture: the plane comes from the sparse features


def hands_at(cal, position, posture="open", angles=(0, 0, 0)):
    _, _, truth = planar_hand_pair(cal, pose_matrix(position, *angles), template=TEMPLATE, bg=FLAT)
    hl, hr = truth_hands(cal, truth, posture=posture)
    return hl, hr, truth


TEMPLATE = hand_template()


def make_tracker(frames_l, frames_r, **kw):
    cal = ideal_rig()
    return Tracker(cal, TrackerSettings(**kw), detector=(Scripted(frames_l), Scripted(frames_r)))


def test_pose_is_recovered_exactly_from_sparse_features():
    cal = ideal_rig()
    hl, hr, truth = hands_at(cal, [0.03, -0.02, 0.45], angles=(25, -20, 10))
    tr = make_tracker([[hl]], [[hr]])
    res = tr.process(FLAT, FLAT, 0.0)
    a = res.anchor
    assert a is not None and a.state == "tracking" and a.posture == "open"
    T = np.array(a.camera_from_palm)
    assert np.linalg.norm(T[:3, 3] - truth["palm_center_m"]) < 1e-4
    assert angle_deg(T[:3, 2], truth["palm_normal"]) < 0.5          # +Z out of the palm, towards the camera
    assert rotation_angle_deg(T, truth["camera_from_palm"]) < 3.0   # +Y from the fingers' mean direction
    assert len(a.fingertips_m) == 5
    assert max(np.linalg.norm(np.array(p) - q) for p, q in zip(a.fingertips_m, truth["fingertips_m"])) < 1e-4


def test_dense_plane_on_textured_views_gives_the_pose():
    cal = ideal_rig()
    T0 = pose_matrix([0.0, 0.0, 0.5], -20, 30, 0)
    left, right, truth = planar_hand_pair(cal, T0, template=TEMPLATE)
    hl, hr = truth_hands(cal, truth, right_offset_px=5.0)    # inconsistent palm centres
    tr = make_tracker([[hl]], [[hr]], stereo=StereoSettings(outline_depth_m=0.0, outline_erode_px=1,
                                                                center_from_tip_r=0.0))  # flat, not anatomical
    a = tr.process(left, right, 0.0).anchor
    T = np.array(a.camera_from_palm)
    assert np.linalg.norm(T[:3, 3] - truth["palm_center_m"]) < 0.004
    assert angle_deg(T[:3, 2], truth["palm_normal"]) < 2.0


def test_hold_then_lost_then_dropped():
    cal = ideal_rig()
    hl, hr, _ = hands_at(cal, [0.0, 0.0, 0.5])
    n_seen = 5
    tr = make_tracker([[hl]] * n_seen, [[hr]] * n_seen, hold_s=0.2, forget_s=0.5)
    states = []
    for i in range(30):
        res = tr.process(FLAT, FLAT, i / FPS)
        states.append(res.hands[0].state if res.hands else None)
        if res.hands and res.hands[0].state == "held":
            assert res.hands[0].camera_from_palm is not None and res.hands[0].role == "anchor"
        if res.hands and res.hands[0].state == "lost":
            assert res.hands[0].camera_from_palm is None
    # last seen at t = 4/30: held while age <= 0.2 s (6 frames), lost while age <= 0.5 s, then gone
    assert states[:5] == ["tracking"] * 5
    assert states[5:11] == ["held"] * 6
    assert states[11:20] == ["lost"] * 9
    assert all(s is None for s in states[20:])


def test_identities_roles_and_hysteresis():
    cal = ideal_rig()
    a_l, a_r, _ = hands_at(cal, [-0.08, 0.0, 0.45])                    # open, on the left: the anchor
    p_l, p_r, _ = hands_at(cal, [0.09, 0.02, 0.40], posture="point")    # pointing hand on the right
    g_l, g_r, _ = hands_at(cal, [-0.08, 0.0, 0.45], posture="grab")     # the anchor closes briefly
    script_l = [[a_l]] * 3 + [[a_l, p_l]] * 3 + [[g_l, p_l]] * 2 + [[a_l, p_l]] * 2 + [[g_l, p_l]] * 4
    script_r = [[a_r]] * 3 + [[p_r, a_r]] * 3 + [[p_r, g_r]] * 2 + [[a_r, p_r]] * 2 + [[g_r, p_r]] * 4
    tr = make_tracker(script_l, script_r, posture_enter_frames=3)
    results = [tr.process(FLAT, FLAT, i / FPS) for i in range(len(script_l))]
    anchor_ids = {r.anchor.id for r in results}
    assert len(anchor_ids) == 1                                        # same identity throughout
    assert all(r.pointer is not None for r in results[3:])
    assert len({r.pointer.id for r in results[3:]}) == 1 and results[3].pointer.id not in anchor_ids
    postures = [r.anchor.posture for r in results]
    assert postures[:12] == ["open"] * 12                              # 2 grab frames: debounced
    assert postures[12:] == ["grab", "grab"]                            # the 3rd grab frame in a row switches
    assert all(r.anchor.role == "anchor" for r in results)              # keeps the role while visible


def test_anchor_side_setting_picks_between_two_open_hands():
    cal = ideal_rig()
    l_l, l_r, _ = hands_at(cal, [-0.08, 0.0, 0.45])
    r_l, r_r, _ = hands_at(cal, [0.09, 0.0, 0.45])
    for l_l.handedness, r_l.handedness in (("unknown", "unknown"),):
        for side, expect_x in (("left", -0.08), ("right", 0.09)):
            tr = make_tracker([[l_l, r_l]], [[l_r, r_r]], anchor_hand=side)
            a = tr.process(FLAT, FLAT, 0.0).anchor
            assert abs(a.palm_center_m[0] - expect_x) < 1e-3


def test_independent_mode_carries_nothing():
    cal = ideal_rig()
    a_l, a_r, _ = hands_at(cal, [0.0, 0.0, 0.45])
    g_l, g_r, _ = hands_at(cal, [0.0, 0.0, 0.45], posture="grab")
    script_l = [[a_l], [a_l], [g_l], []]
    script_r = [[a_r], [a_r], [g_r], []]
    cal = ideal_rig()
    tr = Tracker(cal, TrackerSettings(), independent=True, detector=(Scripted(script_l), Scripted(script_r)))
    res = [tr.process(FLAT, FLAT, i / FPS) for i in range(4)]
    assert [r.hands[0].id for r in res[:3]] == [1, 1, 1]
    assert res[2].hands[0].posture == "grab"                          # no hysteresis
    assert res[3].hands == []                                           # no hold


def _still_scripts(hl, hr, n, edit):
    """Scripts of ``n`` frames of copies of the still hand pair, each pair passed through ``edit(i, a, b)``."""
    import copy

    script_l, script_r = [], []
    for i in range(n):
        a, b = copy.copy(hl), copy.copy(hr)
        edit(i, a, b)
        script_l.append([a])
        script_r.append([b])
    return script_l, script_r


def test_smoothing_reduces_jitter_of_noisy_detections():
    cal = ideal_rig()
    rng = np.random.default_rng(0)
    hl, hr, truth = hands_at(cal, [0.0, 0.0, 0.45], angles=(10, 10, 0))

    def noise(i, a, b):
        for h, h0 in ((a, hl), (b, hr)):
            h.fingertips = [tuple(np.array(p) + rng.normal(0, 0.7, 2)) for p in h0.fingertips]
        for h, h0 in ((a, hl), (b, hr)):
            h.palm_center = tuple(np.array(h0.palm_center) + rng.normal(0, 0.7, 2))

    script_l, script_r = _still_scripts(hl, hr, 90, noise)
    # the defaults are tuned for the low-noise synthetic sessions; for 0.7 px detection noise a lower beta
    filt = PoseFilterParams(OneEuroParams(0.5, 8.0, 1.0), OneEuroParams(0.5, 1.0, 1.0))
    tr = make_tracker(script_l, script_r, filter=filt)
    res = [tr.process(FLAT, FLAT, i / FPS).anchor for i in range(90)]
    raw = np.array([np.array(r.raw_camera_from_palm)[:3, 3] for r in res[30:]])
    out = np.array([np.array(r.camera_from_palm)[:3, 3] for r in res[30:]])
    jit = lambda p: np.sqrt(np.mean(np.sum((p - p.mean(0)) ** 2, axis=1)))  # noqa: E731
    assert jit(out) < jit(raw) / 2


def test_json_contract_and_worker_thread():
    cal = ideal_rig()
    hl, hr, _ = hands_at(cal, [0.0, 0.0, 0.45])
    tr = make_tracker([[hl]] * 50, [[hr]] * 50)
    frames = [(FLAT, FLAT, i / FPS) for i in range(50)]
    seen = []
    worker = TrackerThread(iter(frames), tr, on_result=seen.append).start()
    worker.join(30)
    assert worker.error is None and not worker.running
    latest = worker.latest()
    assert isinstance(latest, FrameResult) and latest.frame == 49 and len(seen) == 50
    line = json.loads(json.dumps(latest.to_json()))
    assert set(line) == {"frame", "time", "hands"}
    h = line["hands"][0]
    for key in ("id", "role", "posture", "extended_fingers", "confidence", "palm_center_px", "palm_center_m",
                "fingertips_m", "palm_normal", "camera_from_palm", "state"):
        assert key in h
    assert h["role"] == "anchor" and h["state"] == "tracking"
    assert np.array(h["camera_from_palm"]).shape == (4, 4) and len(h["palm_center_px"]) == 2


def test_anchor_hands_over_to_a_newly_seen_open_hand():
    cal = ideal_rig()
    a_l, a_r, _ = hands_at(cal, [-0.05, 0.0, 0.45])
    far_l, far_r, _ = hands_at(cal, [0.15, 0.0, 0.45])      # the anchor re-detected beyond the identity gate
    script_l = [[a_l]] * 4 + [[]] * 2 + [[far_l]] * 3
    script_r = [[a_r]] * 4 + [[]] * 2 + [[far_r]] * 3
    tr = make_tracker(script_l, script_r, hold_s=0.5)
    res = [tr.process(FLAT, FLAT, i / FPS) for i in range(9)]
    assert [r.anchor.state for r in res[4:6]] == ["held", "held"]
    assert res[6].anchor.state == "tracking" and res[6].anchor.id != res[0].anchor.id
    assert abs(res[6].anchor.palm_center_m[0] - 0.15) < 1e-3
    assert all(h.role != "anchor" for h in res[6].hands if h.id == res[0].anchor.id)


def _textured_frames(cal, T0, n, edit=None):
    """n identical textured pairs of the procedural hand at pose T0; ``edit(k, hl, hr)`` may change frame k's
    detections (returns the scripts and the views)."""
    import copy

    left, right, truth = planar_hand_pair(cal, T0, template=TEMPLATE)
    sl, sr = [], []
    for k in range(n):
        hl, hr = truth_hands(cal, truth)
        hl, hr = copy.copy(hl), copy.copy(hr)
        if edit is not None:
            edit(k, hl, hr)
        sl.append([hl])
        sr.append([hr])
    return sl, sr, left, right, truth


def _run(cal, sl, sr, left, right, independent=False, **kw):
    tr = Tracker(cal, TrackerSettings(**kw), detector=(Scripted(sl), Scripted(sr)), independent=independent)
    return [tr.process(left, right, k / FPS) for k in range(len(sl))]


def test_track_size_keeps_the_palm_centre_when_the_palm_radius_shrinks():
    # the other hand covering part of the palm shrinks its distance-transform radius: the centre rule then uses
    # the size the track learnt from earlier views, not this frame's radius
    cal = ideal_rig()
    T0 = pose_matrix([0.0, 0.0, 0.5], -10, 15, 0)

    def shrink(k, hl, hr):
        if k >= 5:
            hl.palm_radius *= 0.8
            hr.palm_radius *= 0.8

    sl, sr, left, right, truth = _textured_frames(cal, T0, 7, shrink)
    kw = dict(smoothing=False, stereo=StereoSettings(outline_depth_m=0.0, center_from_tip_r=2.6))
    tracked = _run(cal, sl, sr, left, right, **kw)
    single = _run(cal, sl, sr, left, right, independent=True, **kw)
    c = lambda r: np.array(r.anchor.camera_from_palm)[:3, 3]  # noqa: E731
    assert np.linalg.norm(c(single[6]) - c(single[4])) > 0.005       # per frame: the centre slides along
    assert np.linalg.norm(c(tracked[6]) - c(tracked[4])) < 0.0015    # tracked: the learnt size keeps it


def test_merged_silhouette_and_direction_jump_keep_the_last_position_and_axis():
    cal = ideal_rig()
    T0 = pose_matrix([0.0, 0.0, 0.5], -10, 15, 0)

    def merge(k, hl, hr):
        if k == 6:  # the other hand merged into the silhouette: twice the area, centre and direction off
            hl.area = hr.area = 2.0
            hl.palm_center = (hl.palm_center[0] + 25.0, hl.palm_center[1])
            hr.palm_center = (hr.palm_center[0] + 25.0, hr.palm_center[1])
        if k >= 8:  # the direction turned by 90 deg (not a clean open view: 4 fingers)
            hl.direction = (-hl.direction[1], hl.direction[0])
            hl.extended_fingers = hr.extended_fingers = 4

    sl, sr, left, right, truth = _textured_frames(cal, T0, 13, merge)
    res = _run(cal, sl, sr, left, right, smoothing=False, axis_jump_frames=4,
               stereo=StereoSettings(outline_depth_m=0.0, center_from_tip_r=0.0))
    T = [np.array(r.anchor.raw_camera_from_palm) for r in res]
    assert all(r.anchor.state == "tracking" for r in res)
    assert np.linalg.norm(T[6][:3, 3] - T[5][:3, 3]) < 0.002         # merged: position from the last pose
    assert rotation_angle_deg(T[8], T[5]) < 3.0                      # a 90 deg jump of +Y is not the hand
    assert rotation_angle_deg(T[12], T[5]) > 60.0                    # ... unless it holds (4 frames here)


def test_association_rejects_a_pair_far_from_the_tracked_depth():
    from blender_handar.stereo import StereoRig, associate

    cal = ideal_rig()
    hl, hr, truth = hands_at(cal, [0.0, 0.0, 0.5])
    rig = StereoRig(cal)
    (i, j, pl, pr, d), = associate(rig, [hl], [hr], StereoSettings())
    assert abs(d - rig.depth_to_disparity(0.5)) < 3.0
    assert len(associate(rig, [hl], [hr], StereoSettings(), expected=[d * 1.05])) == 1   # the tracked depth
    assert associate(rig, [hl], [hr], StereoSettings(), expected=[d * 1.6]) == []         # not this hand


def test_merged_silhouette_follows_the_palm_patch_motion():
    # the anchor moves 8 px to the right while the other hand is merged into its silhouette: the position follows
    # the palm's image motion (phase correlation), not the merged blob's centre
    import copy

    cal = ideal_rig()
    T0 = pose_matrix([0.0, 0.0, 0.5], -10, 15, 0)
    left, right, truth = planar_hand_pair(cal, T0, template=TEMPLATE)
    shift = 8
    sl, sr, views = [], [], []
    for k in range(8):
        hl, hr = (copy.copy(h) for h in truth_hands(cal, truth))
        s = shift if k >= 6 else 0
        for h in (hl, hr):
            h.contour = h.contour + np.array([s, 0], np.int32)
            h.palm_center = (h.palm_center[0] + s, h.palm_center[1])
            h.fingertips = [(u + s, v) for u, v in h.fingertips]
        if k >= 6:
            hl.area = hr.area = 2.0
            hl.palm_center = (hl.palm_center[0] + 25.0, hl.palm_center[1])
        sl.append([hl])
        sr.append([hr])
        views.append((np.roll(left, s, axis=1), np.roll(right, s, axis=1)))
    tr = Tracker(cal, TrackerSettings(smoothing=False, stereo=StereoSettings(outline_depth_m=0.0,
                                                                              center_from_tip_r=0.0)),
                 detector=(Scripted(sl), Scripted(sr)))
    res = [tr.process(l, r, k / FPS) for k, (l, r) in enumerate(views)]
    p5, p6 = (np.array(res[k].anchor.raw_camera_from_palm)[:3, 3] for k in (5, 6))
    expect = shift * p5[2] / cal.K1[0, 0]
    assert res[6].anchor.state == "tracking"
    assert abs((p6 - p5)[0] - expect) < 0.0015 and abs((p6 - p5)[1]) < 0.0015


def test_anchor_reading_closed_keeps_a_consistent_pose_and_holds_an_inconsistent_one():
    # fingers hidden behind the other hand: the anchor reads 'other' with 2 fingers; its palm plane still gives a
    # pose, kept while it agrees with the last one; a pose far from it is held instead
    cal = ideal_rig()
    T0 = pose_matrix([0.0, 0.0, 0.5], -10, 15, 0)

    def hide(k, hl, hr):
        if k >= 5:
            for h in (hl, hr):
                h.posture, h.extended_fingers = "other", 2
        if k == 7:  # a wrong detection: the palm 40 px off
            for h in (hl, hr):
                h.palm_center = (h.palm_center[0] + 40.0, h.palm_center[1])
                h.contour = h.contour + np.array([40, 0], np.int32)

    sl, sr, left, right, truth = _textured_frames(cal, T0, 8, hide)
    res = _run(cal, sl, sr, left, right, smoothing=False,
               stereo=StereoSettings(outline_depth_m=0.0, center_from_tip_r=0.0))
    a5, a6, a7 = (res[k].anchor for k in (5, 6, 7))
    assert a5.state == a6.state == "tracking" and a6.camera_from_palm is not None
    assert np.linalg.norm(np.array(a6.camera_from_palm)[:3, 3] - np.array(res[4].anchor.camera_from_palm)[:3, 3]) < 0.003
    assert a7.state == "held"


def test_palm_plane_leaves_out_the_outline_below_the_palm():
    # the wrist bends: the outline beyond 1.5 palm radii towards the wrist (the forearm) does not take part in
    # the palm plane by default; with outline_min_along=None it does
    from blender_handar.stereo import StereoRig, dense_outline_disparity, _hand_axis, _pts

    cal = ideal_rig()
    left, right, truth = planar_hand_pair(cal, pose_matrix([0.0, 0.0, 0.5], -10, 15, 0), template=TEMPLATE)
    hl, hr = truth_hands(cal, truth)
    rig = StereoRig(cal)
    cnt = rig.rectify_points("left", _pts(hl, "contour"))
    pl = np.asarray(hl.palm_center, np.float64)
    r = float(hl.palm_radius)
    direction, _ = _hand_axis(rig, hl, pl, r)
    d0 = rig.depth_to_disparity(0.5)
    along = lambda s: (s[:, :2] - pl) @ direction / r  # noqa: E731
    default = dense_outline_disparity(rig, left, right, cnt, r, d0, StereoSettings(), center=pl, direction=direction)
    every = dense_outline_disparity(rig, left, right, cnt, r, d0, StereoSettings(outline_min_along=None),
                                    center=pl, direction=direction)
    assert len(default) >= 12 and along(default).min() >= -1.5
    assert along(every).min() < -1.5 and len(every) > len(default)


def test_still_anchor_plane_leaves_out_the_outline_beyond_its_shortest_recent_span(monkeypatch):
    # the features' forearm cut moves on a still hand (it follows the jumping distance-transform centre) and the
    # wrist outline it uncovers tilts the palm plane: a still anchor's plane keeps only the outline within the
    # shortest far end -> wrist span of its recent frames; a moving hand (fingertips moving) gets no limit
    import copy

    from blender_handar import tracker as tracker_mod
    from blender_handar.stereo import StereoRig, _hand_axis, _pts, _span, stereo_hand

    cal = ideal_rig()
    T0 = pose_matrix([0.0, 0.0, 0.5], -10, 15, 0)
    left, right, truth = planar_hand_pair(cal, T0, template=TEMPLATE)
    hl, hr = truth_hands(cal, truth)
    assert hl.posture == "open" and hl.extended_fingers >= 5
    rig = StereoRig(cal)
    d0 = rig.depth_to_disparity(0.5)
    pl, pr = rig.rectify_points("left", [hl.palm_center])[0], rig.rectify_points("right", [hr.palm_center])[0]
    st = StereoSettings()
    free = stereo_hand(rig, hl, hr, pl, pr, left, right, st, d0=d0)
    assert free.span_m is not None and 0.1 < free.span_m < 0.3  # far end -> wrist of a ~19 cm hand
    cnt = rig.rectify_points("left", _pts(hl, "contour"))
    direction, _ = _hand_axis(rig, hl, pl, float(hl.palm_radius))
    plane = (free.palm_center, free.plane_normal)
    far = lambda sh: _span(rig, sh.dense_points, cnt, direction, plane)[1]  # noqa: E731
    limit = float(far(free).max()) - 0.03                     # without a limit: the wrist outline is used ...
    cut = stereo_hand(rig, hl, hr, pl, pr, left, right, st, d0=d0, span_limit_m=limit)
    assert far(cut).max() <= limit and len(cut.dense_points) >= st.min_plane_points  # ... with it: left out
    assert angle_deg(cut.plane_normal, free.plane_normal) < 2.0 or angle_deg(cut.plane_normal, -free.plane_normal) < 2

    seen = []
    real = tracker_mod.stereo_hand

    def spy(*a, **kw):
        seen.append(kw.get("span_limit_m"))
        return real(*a, **kw)

    monkeypatch.setattr(tracker_mod, "stereo_hand", spy)

    def moving(k, hl, hr):
        if k >= 6:  # the hand moves: every fingertip 0.2 palm radii a frame
            s = 0.2 * hl.palm_radius * (k - 5)
            hl.fingertips = [(u + s, v) for u, v in hl.fingertips]

    sl, sr, left, right, _ = _textured_frames(cal, T0, 9, moving)
    sl = [[copy.copy(h) for h in f] for f in sl]
    _run(cal, sl, sr, left, right)
    assert all(v is None for v in seen[:4])                   # too few frames yet
    assert all(v is not None and v > 0.1 for v in seen[4:6])  # still anchor: its shortest span
    assert all(v is None for v in seen[6:])                   # moving: no limit
    seen.clear()
    _run(cal, sl, sr, left, right, span_frames=0)
    assert all(v is None for v in seen)                       # off


def test_center_across_counts_wider_slices_when_told():
    # a still anchor's slices across the palm count up to 2.5 radii wide (2.4 otherwise): a slice whose width
    # flickers about 2.4 r made the across-centre jump between two modes on a still hand
    from blender_handar.stereo import StereoRig, _center_across

    rig = StereoRig(ideal_rig())
    z, r3 = 0.5, 0.04
    px = rig.f * r3 / z                                       # one palm radius in pixels at z
    x0, x1 = rig.cx - 1.125 * px, rig.cx + 1.325 * px         # 2.45 r wide, its middle 0.1 r right of the centre
    y0, y1 = rig.cy - 2 * px, rig.cy + 2 * px
    n = 40
    cnt = np.vstack([np.column_stack([np.linspace(x0, x1, n), np.full(n, y0)]),
                     np.column_stack([np.full(n, x1), np.linspace(y0, y1, n)]),
                     np.column_stack([np.linspace(x1, x0, n), np.full(n, y1)]),
                     np.column_stack([np.full(n, x0), np.linspace(y1, y0, n)])])
    center = np.array([0.0, 0.0, z])
    normal = np.array([0.0, 0.0, -1.0])
    axis = np.array([0.0, -1.0, 0.0])
    narrow = _center_across(rig, cnt, center, normal, axis, r3)
    wide = _center_across(rig, cnt, center, normal, axis, r3, 2.5)
    assert np.allclose(narrow, center)                        # every slice 2.45 r: none counts
    assert abs(abs(wide[0]) - 0.1 * r3) < 0.1 * 0.1 * r3 and abs(wide[1]) < 1e-9


class WithCandidates(Scripted):
    """A scripted left detector that also lists, per call, the candidates it dropped (``last_candidates``)."""

    def __init__(self, script, candidates):
        super().__init__(script)
        self.candidates = list(candidates)

    def detect(self, image):
        k = self.calls
        self.last_candidates = list(self.candidates[k]) if k < len(self.candidates) else []
        return super().detect(image)


def test_anchor_dropped_as_smaller_than_the_pointer_is_taken_back_when_its_pose_agrees():
    # the pointer's fist covers part of the anchor's palm: the detector drops the anchor as "smaller than the first
    # hand"; the tracker takes it back (its track vouches for it) and reports its pose as tracking when it agrees
    # with the last one; a wrong candidate (palm 40 px off) is held, and a candidate the detector rejected on its
    # own (low score) is not taken back
    import copy

    cal = ideal_rig()
    a_l, a_r, _ = hands_at(cal, [-0.06, 0.0, 0.45])
    p_l, p_r, _ = hands_at(cal, [0.08, 0.02, 0.42], posture="point")
    off = copy.copy(a_l)
    off.palm_center = (a_l.palm_center[0] + 40.0, a_l.palm_center[1])
    off.contour = a_l.contour + np.array([40, 0], np.int32)
    small = "smaller than the first hand"
    script_l = [[a_l, p_l]] * 4 + [[p_l]] * 4
    cands = [[]] * 4 + [[(a_l, 0.7, small)]] * 2 + [[(off, 0.7, small)]] + [[(a_l, 0.12, "low score 0.12")]]
    script_r = [[a_r, p_r]] * 8
    tr = Tracker(cal, TrackerSettings(smoothing=False),
                 detector=(WithCandidates(script_l, cands), Scripted(script_r)))
    res = [tr.process(FLAT, FLAT, i / FPS) for i in range(8)]
    ref = np.array(res[3].anchor.camera_from_palm)
    for k in (4, 5):
        a = res[k].anchor
        assert a.state == "tracking" and a.id == res[0].anchor.id and a.camera_from_palm is not None
        T = np.array(a.camera_from_palm)
        assert np.linalg.norm(T[:3, 3] - ref[:3, 3]) < 1e-3 and rotation_angle_deg(T, ref) < 0.5
        assert res[k].pointer is not None and res[k].pointer.id != a.id
    assert res[6].anchor.state == "held"   # the 40 px palm: not consistent with the last pose
    assert res[7].anchor.state == "held"   # rejected on its own: not taken back


def test_a_lost_anchor_seen_again_closed_keeps_the_other_hand_from_taking_its_role():
    cal = ideal_rig()
    a_l, a_r, _ = hands_at(cal, [-0.08, 0.0, 0.45])                     # the anchor, open
    g_l, g_r, _ = hands_at(cal, [-0.08, 0.0, 0.45], posture="grab")      # ... seen again closed
    p_l, p_r, _ = hands_at(cal, [0.09, 0.02, 0.40], posture="point")     # the other hand pointing
    o_l, o_r, _ = hands_at(cal, [0.09, 0.02, 0.40])                      # ... then read open
    # open, closing (read grab from the 3rd frame on), out of sight for 1/3 s, back closed while the other opens
    script_l = [[a_l, p_l]] * 4 + [[g_l, p_l]] * 4 + [[p_l]] * 10 + [[g_l, o_l]] * 8
    script_r = [[a_r, p_r]] * 4 + [[g_r, p_r]] * 4 + [[p_r]] * 10 + [[g_r, o_r]] * 8
    for claim, other_takes_over in ((1.0, False), (0.0, True)):
        tr = make_tracker(script_l, script_r, anchor_claim_s=claim)
        res = [tr.process(FLAT, FLAT, i / FPS) for i in range(len(script_l))]
        first = res[0].anchor.id
        assert res[17].anchor is None or res[17].anchor.state == "lost"   # out of sight beyond the hold time
        took = [r.anchor is not None and r.anchor.id != first and r.anchor.state == "tracking" for r in res[18:]]
        assert any(took) == other_takes_over


def test_rest_filter_holds_a_still_hand_and_lets_a_moving_one_go():
    """Fingertips that stay put in the picture (within TrackerSettings.rest_tips_r palm radii) put the pose filter at
    rest (PoseFilterParams.rest_*): a still hand's jittering pose is held far more firmly than by the moving-hand
    parameters, and a hand that starts to move leaves rest at once and is followed."""
    cal = ideal_rig()
    rng = np.random.default_rng(1)
    hl, hr, _ = hands_at(cal, [0.0, 0.0, 0.45], angles=(10, 10, 0))

    def jumps(i, a, b):  # the palm centre (not the fingertips) jumps by ~1.5 mm between two places, as a far end does
        shift = np.array([0.0, 2.0 if i % 3 == 0 else 0.0])
        for h, h0 in ((a, hl), (b, hr)):
            h.palm_center = tuple(np.array(h0.palm_center) + shift + rng.normal(0, 0.3, 2))

    script_l, script_r = _still_scripts(hl, hr, 60, jumps)
    for i in range(1, 31):  # then it moves sideways at 0.15 m/s
        a, b, _ = hands_at(cal, [0.005 * i, 0.0, 0.45], angles=(10, 10, 0))
        script_l.append([a])
        script_r.append([b])
    jit = lambda p: np.sqrt(np.mean(np.sum((p - p.mean(0)) ** 2, axis=1)))  # noqa: E731

    def run(**kw):
        tr = make_tracker(list(script_l), list(script_r), **kw)
        res, still = [], []
        for i in range(90):
            res.append(tr.process(FLAT, FLAT, i / FPS).anchor)
            still.append(tr.tracks[0].still)
        return np.array([np.array(r.camera_from_palm)[:3, 3] for r in res]), still

    at_rest, still = run()
    moving_params, _ = run(filter=PoseFilterParams(rest_position=None, rest_rotation=None))
    assert all(still[5:60]) and not any(still[61:])
    assert jit(at_rest[15:60]) < 0.5 * jit(moving_params[15:60])
    truth_x = 0.005 * 30
    assert abs(at_rest[-1, 0] - truth_x) < 0.012 and abs(at_rest[-1, 0] - moving_params[-1, 0]) < 0.004
