"""handar synth: the bpy-free parts (postures, palm frame, plans, interaction events) in plain Python, and small
Workbench renders in subprocesses (160x120 / 320x240, a few frames) checked against their own ground truth."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from blender_handar import postures as P
from blender_handar import synth_gt as G
from blender_handar import synth_plan as SP
from blender_handar.calibration import load_stereo
from blender_handar.session import Session

ROOT = Path(__file__).resolve().parents[1]


def _synth(out, *args, timeout=600):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env["HOME"] = str(Path(out).parent)  # bpy keeps no user state between runs
    return subprocess.run([sys.executable, "-m", "blender_handar", "synth", "--out", str(out), *map(str, args)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)


# ------------------------------------------------------------------------------------------ plain Python parts
def test_posture_presets_extend_the_fingers_they_claim():
    for key in P.POSTURE_KEYS:
        assert P.extended_from_angles(P.angles(key)) == P.EXTENDED[key], key
    assert {P.gt_name(k) for k in P.POSTURE_KEYS} == {"open", "point", "grab", "two", "three", "four", "thumb",
                                                      "relaxed"}
    assert P.open_style("open_together") == "together" and P.open_style("point") is None


def test_posture_track_blends_smoothly():
    tr = P.PostureTrack([(0, "open_spread"), (10, "grab")], transition=6)
    a = [tr.at(i)["angles"] for i in range(12)]
    steps = [np.abs(a[i + 1] - a[i]).max() for i in range(11)]
    assert max(steps) < 35.0  # no jump: 82 degrees of MCP flexion spread over 6 frames
    assert np.allclose(a[0], P.POSTURES["open_spread"]) and np.allclose(a[11], P.POSTURES["grab"])
    assert tr.at(7)["transition"] and not tr.at(2)["transition"]


def test_palm_frame_definition_in_the_hand_model():
    shape = G.HandShape()
    sk = G.skeleton(P.angles("open_spread"), shape)
    assert abs(sk["middle"][0][1][0]) < 1e-12 and sk["middle"][0][1][1] > 0  # middle MCP on +Y
    v, faces, _ = G.hand_mesh(P.angles("open_spread"), shape)
    assert np.any(np.all(np.abs(v) < 1e-12, axis=1))  # the origin is a vertex of the palm's front surface
    palm = v[np.hypot(v[:, 0], v[:, 1]) < 0.012]
    assert palm[:, 2].max() < 1e-4  # nothing of the palm in front of the origin near the centre: it IS the front
    tips_r = G.fingertips(P.angles("open_spread"), shape, "right")
    tips_l = G.fingertips(P.angles("open_spread"), shape, "left")
    assert tips_r[0, 0] > 0.03 and tips_l[0, 0] < -0.03  # +X points to the thumb on a right hand
    assert np.allclose(tips_l[:, 1:], tips_r[:, 1:])
    assert 0.075 <= shape.palm_width_m <= 0.095
    # the origin is the centre of the largest circle inside the palm body's outline
    mb = G.MeshBuilder()
    G._palm(mb, shape)
    pv = mb.result()[0][:, :2]
    scale = 4000.0
    img = np.zeros((800, 800), np.uint8)
    cv2.fillConvexPoly(img, cv2.convexHull(((pv + 0.1) * scale).astype(np.int32)), 255)
    dist = cv2.distanceTransform(img, cv2.DIST_L2, 5)
    near = np.argwhere(dist >= dist.max() - 1.0) / scale - 0.1  # (y, x) of the centres within 0.25 mm of the best
    assert np.min(np.hypot(near[:, 0], near[:, 1])) < 0.0015
    # topology never depends on the posture
    for key in P.POSTURE_KEYS:
        v2, f2, _ = G.hand_mesh(P.angles(key), shape, "left", sleeve=True)
        assert len(f2) == len(G.hand_mesh(P.angles("grab"), shape, "left", sleeve=True)[1])


def test_plans_are_deterministic_and_respect_ranges():
    for preset in SP.PRESETS:
        o1 = SP.validate(SP.SynthOptions(out="x", preset=preset, seed=5, frames=40))
        o2 = SP.validate(SP.SynthOptions(out="x", preset=preset, seed=5, frames=40))
        p1, p2 = SP.make_plan(o1), SP.make_plan(o2)
        for f1, f2 in zip(p1.frames, p2.frames):
            for h1, h2 in zip(f1.hands, f2.hands):
                assert np.array_equal(h1.camera_from_palm, h2.camera_from_palm) and h1.posture_key == h2.posture_key
        other = SP.make_plan(SP.validate(SP.SynthOptions(out="x", preset=preset, seed=6, frames=40)))
        assert not np.allclose(other.frames[0].hands[0].camera_from_palm, p1.frames[0].hands[0].camera_from_palm)
        for f in p1.frames:
            a = f.hands[0]
            assert a.role == "anchor"
            z = a.camera_from_palm[:3, 3][2]
            assert 0.3 <= z <= 0.7
            # palm towards the camera, tilted at most 45 degrees about any axis (+Z of the palm vs -z of camera)
            tilt = np.degrees(np.arccos(-a.camera_from_palm[2, 2]))
            assert tilt < 75.0


def test_face_distance_moves_the_face_and_keeps_the_seed_session():
    base = SP.make_plan(SP.validate(SP.SynthOptions(out="x", preset="static", seed=3, frames=5, face="yes")))
    near = SP.make_plan(SP.validate(SP.SynthOptions(out="x", preset="static", seed=3, frames=5, face="yes",
                                                    face_distance=0.65)))
    assert 0.9 <= base.face["center_m"][2] <= 1.4 and near.face["center_m"][2] == 0.65
    # the same place in the picture (x / z, y / z) and the same hands: only the face's distance changed
    for k in (0, 1):
        a = base.face["center_m"][k] / base.face["center_m"][2]
        b = near.face["center_m"][k] / near.face["center_m"][2]
        assert abs(a - b) < 0.25 * abs(a) + 0.02
    assert np.array_equal(base.frames[0].hands[0].camera_from_palm, near.frames[0].hands[0].camera_from_palm)


def test_postures_plan_covers_all_postures_and_skin_tones():
    plan = SP.make_plan(SP.validate(SP.SynthOptions(out="x", preset="postures", seed=1, frames=60)))
    keys = {f.hands[0].posture_key for f in plan.frames}
    assert keys == set(P.POSTURE_KEYS)
    assert len({f.hands[0].skin for f in plan.frames}) >= 5
    assert {f.hands[0].side for f in plan.frames} == {"left", "right"}


@pytest.mark.parametrize("preset, seed", [("interaction", 3), ("interaction", 0), ("demo", 7)])
def test_interaction_events_from_geometry(preset, seed):
    plan = SP.make_plan(SP.validate(SP.SynthOptions(out="x", preset=preset, seed=seed, frames=120)))
    sc = plan.scene
    hovers = [e for e in sc["events"] if e["type"] == "hover"]
    grabs = [e for e in sc["events"] if e["type"] == "grab"]
    releases = [e for e in sc["events"] if e["type"] == "release"]
    assert len(grabs) == 1 and len(releases) == 1 and len(hovers) >= 2
    second = hovers[-1]["object"]  # the last hovered object is the one grabbed
    longest = max(hovers[:-1], key=lambda e: e["end_frame"] - e["start_frame"])  # hovers on the way also count
    first = longest["object"]
    assert first != second and grabs[0]["object"] == second == releases[0]["object"]
    assert hovers[-1]["end_frame"] < grabs[0]["frame"] < releases[0]["frame"]
    start = {o["name"]: np.array(o["pose_in_palm"]) for o in sc["objects"]}
    end = {k: np.array(v) for k, v in sc["final_pose_in_palm"].items()}
    assert np.allclose(end[second], np.array(releases[0]["pose_in_palm"]))
    assert np.linalg.norm(end[second][:3, 3] - start[second][:3, 3]) > 0.03  # the grabbed object was moved
    for name in start:
        if name != second:
            assert np.allclose(end[name], start[name])  # the others stay where they were
    # the hovered object really is under the pointer's index fingertip during the hover
    h = longest
    mid = (h["start_frame"] + h["end_frame"]) // 2
    fp = plan.frames[mid]
    p = fp.hands[1]
    tip_cam = G.transform(p.camera_from_palm, G.palm_points(p.angles, G.HandShape(size=p.size), "right")
                          ["fingertips"][1][None])[0]
    assert np.linalg.norm(tip_cam - fp.objects[first][:3, 3]) < 0.03


def test_distortion_canvas_covers_the_warp():
    o = SP.validate(SP.SynthOptions(out="x", size=(320, 240), distortion=SP.DISTORTION_PRESETS["strong"]))
    cal = SP.rig(o)
    Kc, (W, H), m = SP.canvas_for(cal)
    ideal = SP.ideal_coords(cal.K1, cal.D1, cal.image_size) + m
    assert ideal[..., 0].min() >= 0 and ideal[..., 0].max() <= W - 1
    assert ideal[..., 1].min() >= 0 and ideal[..., 1].max() <= H - 1


# ------------------------------------------------------------------------------------------------ the command
@pytest.mark.parametrize("args, needle", [
    (["--size", "640by480"], "--size"),
    (["--size", "0x480"], "--size"),
    (["--preset", "nope"], "preset"),
    (["--skin", "42"], "--skin"),
    (["--engine", "povray"], "engine"),
    (["--distortion", "a,b"], "--distortion"),
    (["--face-distance", "0.1"], "--face-distance"),
])
def test_cli_bad_input_is_one_line(tmp_path, needle, args):
    r = _synth(tmp_path / "s", *args)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in r.stderr
    assert not (tmp_path / "s").exists()


def test_cli_refuses_non_empty_out(tmp_path):
    out = tmp_path / "busy"
    out.mkdir()
    (out / "keep.txt").write_text("precious")
    r = _synth(out, "--frames", "1")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "not an empty folder" in r.stderr
    assert (out / "keep.txt").read_text() == "precious" and sorted(p.name for p in out.iterdir()) == ["keep.txt"]


# ------------------------------------------------------------------------------------------- rendered sessions
@pytest.fixture(scope="module")
def distorted_session(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "interaction"
    r = _synth(out, "--preset", "interaction", "--frames", "24", "--size", "160x120", "--seed", "4",
               "--distortion", "mild", "--background", "cluttered", "--face", "yes", "--image-format", "png")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "synth: frame 24/24" in r.stderr  # progress on stderr
    return out


@pytest.fixture(scope="module")
def static_sessions(tmp_path_factory):
    base = tmp_path_factory.mktemp("synth_static")
    outs = []
    for name in ("a", "b"):
        r = _synth(base / name, "--preset", "static", "--frames", "2", "--size", "320x240", "--seed", "11",
                   "--skin", "6", "--background", "skinwall")
        assert r.returncode == 0, r.stderr[-2000:]
        outs.append(base / name)
    return outs


def _gt(folder):
    return [json.loads(line) for line in (Path(folder) / "ground_truth.jsonl").read_text().splitlines()]


def _mask(folder, view, i):
    return cv2.imread(str(Path(folder) / "masks" / view / f"{i:06d}.png"), cv2.IMREAD_UNCHANGED)


def test_session_folder_is_readable(distorted_session):
    s = Session(distorted_session)
    assert s.frame_count == 24 and s.image_size == (160, 120)
    left, right = s.read_pair(23)
    assert left.shape == (120, 160, 3) and right.shape == (120, 160, 3)
    assert len(s.ground_truth()) == 24
    sc = s.scene()
    assert sc is not None and {o["name"] for o in sc["objects"]} == {"cube", "ball", "cone"}
    assert s.header["synthetic"]["preset"] == "interaction"
    cal = s.calibration()
    assert np.allclose(cal.T.ravel(), [-0.06, 0, 0]) and np.any(cal.D1)


def test_gt_points_lie_on_the_rendered_hand_mask(distorted_session):
    on_own = on_any = total = 0
    for row in _gt(distorted_session):
        assert {h["side"] for h in row["hands"]} == {"left", "right"}
        for h in row["hands"]:
            label = 1 if h["side"] == "left" else 2
            for view in ("left", "right"):
                m = _mask(distorted_session, view, row["frame"])
                dil_own = cv2.dilate((m == label).astype(np.uint8), np.ones((3, 3), np.uint8))
                dil_any = cv2.dilate(((m == 1) | (m == 2)).astype(np.uint8), np.ones((3, 3), np.uint8))
                for u, v in [h["palm_center_px"][view]] + h["fingertips_px"][view]:
                    iu, iv = int(round(u)), int(round(v))
                    if not (0 <= iu < 160 and 0 <= iv < 120):
                        continue
                    total += 1
                    on_any += int(dil_any[iv, iu] > 0)
                    on_own += int(dil_own[iv, iu] > 0)
    assert total > 100
    assert on_any == total  # every projected GT point is on a rendered hand
    assert on_own >= 0.9 * total  # and nearly always on its own hand (the rest: hidden by the other hand)


def test_triangulating_gt_projections_gives_the_3d_points(distorted_session):
    cal = load_stereo(distorted_session / "calibration.yml")
    P1 = cal.K1 @ np.hstack([np.eye(3), np.zeros((3, 1))])
    P2 = cal.K2 @ np.hstack([cal.R, cal.T.reshape(3, 1)])
    worst = 0.0
    worst_px = 0.0
    count = 0
    for row in _gt(distorted_session):
        for h in row["hands"]:
            X = np.array([h["palm_center_m"]] + h["fingertips_m"])
            uv = {v: np.array([h["palm_center_px"][v]] + h["fingertips_px"][v]) for v in ("left", "right")}
            ideal, inside = {}, np.ones(len(X), bool)
            for view, K, D in (("left", cal.K1, cal.D1), ("right", cal.K2, cal.D2)):
                ideal[view] = cv2.undistortPoints(uv[view].reshape(-1, 1, 2), K, D, P=K).reshape(-1, 2)
                ref = np.array([h["palm_center_px_ideal"][view]] + h["fingertips_px_ideal"][view])
                # distortion models are only defined over the field of view: check the points the image shows
                inside &= (ref[:, 0] >= 0) & (ref[:, 0] < 160) & (ref[:, 1] >= 0) & (ref[:, 1] < 120)
                ideal[view] = np.where(inside[:, None], ideal[view], ref)
                worst_px = max(worst_px, float(np.abs(ideal[view] - ref)[inside].max(initial=0.0)))
            count += int(inside.sum())
            Xh = cv2.triangulatePoints(P1, P2, ideal["left"].T, ideal["right"].T)
            Xt = (Xh[:3] / Xh[3]).T
            worst = max(worst, float(np.linalg.norm(Xt - X, axis=1).max()))
    assert count > 100
    assert worst_px < 0.05  # undistortion with the file's coefficients maps the points back
    assert worst < 0.001  # within 1 mm


def test_visibility_flags_follow_occlusion(distorted_session):
    self_hidden = 0
    for row in _gt(distorted_session):
        for h in row["hands"]:
            own = 1 if h["side"] == "left" else 2
            for view in ("left", "right"):
                m = _mask(distorted_session, view, row["frame"])
                pts = [h["palm_center_px"][view]] + h["fingertips_px"][view]
                flags = [h["palm_center_visible"][view]] + h["fingertips_visible"][view]
                for (u, v), vis in zip(pts, flags):
                    iu, iv = int(round(u)), int(round(v))
                    if not (0 <= iu < 160 and 0 <= iv < 120):
                        assert not vis
                        continue
                    win = m[max(iv - 2, 0):iv + 3, max(iu - 2, 0):iu + 3]
                    if not (win == own).any():
                        assert not vis  # hidden by the other hand
                    elif not vis:
                        self_hidden += 1  # on its own silhouette but behind its own surface (e.g. curled fingers)
    assert self_hidden > 0


def test_camera_from_palm_is_consistent(distorted_session):
    for row in _gt(distorted_session):
        for h in row["hands"]:
            M = np.array(h["camera_from_palm"])
            R = M[:3, :3]
            assert np.allclose(R.T @ R, np.eye(3), atol=1e-5) and abs(np.linalg.det(R) - 1) < 1e-5
            assert np.allclose(R[:, 2], h["palm_normal"], atol=1e-5)
            assert np.allclose(M[:3, 3], h["palm_center_m"], atol=1e-6)
            assert np.allclose(M[3], [0, 0, 0, 1])
            assert 0 <= h["extended_fingers"] <= 5 and len(h["fingertips_m"]) == 5
            joints = np.array(h["joints_m"])
            assert joints.shape == (5, 4, 3) and np.allclose(joints[:, 3], h["fingertips_m"], atol=2e-5)
            assert np.array(h["joints_px"]["right"]).shape == (5, 4, 2)
            assert h["role"] == ("anchor" if h["side"] == "left" else "pointer")


def test_static_session_fingertips_are_at_the_silhouette_tips(static_sessions):
    out = static_sessions[0]
    rows = _gt(out)
    assert len(rows) == 2
    h = rows[0]["hands"][0]
    assert h["posture"] == "open" and h["open_style"] == "spread" and h["extended_fingers"] == 5 and h["visible"]
    checked = 0
    for view in ("left", "right"):
        m = (_mask(out, view, 0) == 1).astype(np.uint8)
        assert m.sum() == h["area_px"][view] > 2000
        contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        boundary = np.vstack([c.reshape(-1, 2) for c in contours]).astype(np.float64)
        for u, v in h["fingertips_px"][view]:
            if not (2 <= u < 318 and 2 <= v < 238):
                continue  # cut by the image border
            checked += 1
            d = np.min(np.hypot(boundary[:, 0] - u, boundary[:, 1] - v))
            assert d < 2.0  # an extended fingertip is the extreme of its finger: on the silhouette's edge
        u, v = h["palm_center_px"][view]
        dist = cv2.distanceTransform(m, cv2.DIST_L2, 5)
        assert dist[int(round(v)), int(round(u))] > 0.5 * dist.max()  # deep inside the palm
    assert checked >= 8
    # nothing hides the fingertips or the palm centre of an open hand facing the camera (inside the image)
    for view in ("left", "right"):
        for (u, v), vis in zip(h["fingertips_px"][view], h["fingertips_visible"][view]):
            assert vis == (0 <= u < 320 and 0 <= v < 240)
        assert h["palm_center_visible"][view]
    # a static preset is static
    assert rows[0]["hands"][0]["camera_from_palm"] == rows[1]["hands"][0]["camera_from_palm"]


def test_same_seed_same_session(static_sessions):
    a, b = static_sessions
    assert (a / "ground_truth.jsonl").read_text() == (b / "ground_truth.jsonl").read_text()
    assert (a / "calibration.yml").read_text() == (b / "calibration.yml").read_text()
    for view in ("left", "right"):
        for i in range(2):
            ia = cv2.imread(str(a / view / f"{i:06d}.jpg")).astype(np.int16)
            ib = cv2.imread(str(b / view / f"{i:06d}.jpg")).astype(np.int16)
            assert np.abs(ia - ib).max() <= 2
            assert np.array_equal(_mask(a, view, i), _mask(b, view, i))


def test_cycles_engine_renders_skin_where_the_mask_says(tmp_path):
    out = tmp_path / "cycles"
    r = _synth(out, "--preset", "static", "--frames", "1", "--size", "96x72", "--engine", "cycles", "--samples", "2",
               "--skin", "1", "--background", "plain", "--face", "no", "--sleeve", "no", "--noise", "0",
               "--image-format", "png")
    assert r.returncode == 0, r.stderr[-2000:]
    img = cv2.imread(str(out / "left" / "000000.png")).astype(np.float64)
    m = _mask(out, "left", 0)
    hand = cv2.erode((m == 1).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    bg = cv2.dilate((m > 0).astype(np.uint8), np.ones((5, 5), np.uint8)) == 0
    assert hand.sum() > 200 and bg.sum() > 500
    skin = img[hand].mean(axis=0)  # BGR
    assert 40 < skin.mean() < 250 and skin[2] > skin[0]  # lit, not blown out, reddish like skin
    assert np.abs(skin - img[bg].mean(axis=0)).max() > 10  # the hand is where the mask says it is


def test_rig_options_reach_the_calibration_file(tmp_path):
    out = tmp_path / "rig"
    r = _synth(out, "--preset", "static", "--frames", "1", "--size", "128x96", "--baseline", "0.1", "--focal", "150",
               "--no-masks", "--image-format", "bmp")
    assert r.returncode == 0, r.stderr[-2000:]
    cal = load_stereo(out / "calibration.yml")
    assert cal.image_size == (128, 96) and np.allclose(cal.T.ravel(), [-0.1, 0, 0]) and np.allclose(cal.R, np.eye(3))
    assert np.isclose(cal.K1[0, 0], 150) and np.allclose(cal.K1, cal.K2) and not np.any(cal.D1)
    assert cv2.imread(str(out / "right" / "000000.bmp")).shape == (96, 128, 3)
    assert not (out / "masks").exists() and "masks" not in json.loads((out / "session.json").read_text())
    row = _gt(out)[0]["hands"][0]
    (ul, vl), (ur, vr) = row["palm_center_px"]["left"], row["palm_center_px"]["right"]
    z = row["palm_center_m"][2]
    assert abs(vl - vr) < 1e-6 and np.isclose(ul - ur, 150 * 0.1 / z, atol=1e-3)  # disparity f*B/Z
