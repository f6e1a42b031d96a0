"""What a synthetic session shows, frame by frame, decided in plain numpy (no bpy): the rig, the presets
(``demo``, ``postures``, ``static``, ``interaction``), hand trajectories and postures, skin tones, backgrounds,
virtual objects and ground-truth interaction events. :mod:`blender_handar.blender.synth` only renders a plan.

Everything is deterministic for a seed (numpy ``default_rng(seed)``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from . import postures as P
from . import synth_gt as G
from .errors import HandARError
from .synth_backgrounds import KINDS as BACKGROUND_KINDS

PRESETS = ("demo", "postures", "static", "interaction")
ENGINES = ("workbench", "cycles", "eevee")

SKIN_TONES = (
    ("I very light", (241, 207, 188)),
    ("II light", (229, 184, 155)),
    ("III light-medium", (214, 160, 122)),
    ("IV medium", (190, 132, 94)),
    ("V tan-brown", (160, 105, 70)),
    ("VI brown", (128, 80, 52)),
    ("VII dark brown", (92, 58, 38)),
    ("VIII very dark", (62, 40, 28)),
)
"""(name, sRGB) skin base colours from very light to very dark (Fitzpatrick-like steps; the rendered colour also
depends on lighting)."""

DISTORTION_PRESETS = {"none": (0.0, 0.0, 0.0, 0.0, 0.0), "mild": (-0.12, 0.03, 0.0004, -0.0003, 0.0),
                      "strong": (-0.28, 0.09, 0.0008, -0.0005, -0.012)}


@dataclasses.dataclass
class SynthOptions:
    out: str
    frames: int | None = None
    seed: int = 0
    preset: str = "demo"
    skin: int | None = None
    background: str = "mixed"
    engine: str = "workbench"
    baseline: float = 0.060
    size: tuple[int, int] = (640, 480)
    focal: float | None = None  # default 600 px at 640 wide (same field of view at other sizes)
    fps: float = 30.0
    distortion: tuple = (0.0, 0.0, 0.0, 0.0, 0.0)
    hand_size: float | None = None
    sleeve: str = "random"       # yes | no | random
    face: str = "random"         # yes | no | random (face-like distractor)
    face_distance: float | None = None  # the face's distance (m); default 0.9-1.4 (behind the hands, head-mounted);
    #                                     0.5-0.8: a desk stereo camera facing the user (the face within reach)
    image_format: str = "jpg"
    jpeg_quality: int = 92
    masks: bool = True
    samples: int = 16
    subdiv: int = 0
    noise: float = 1.5


DEFAULT_FRAMES = {"demo": 120, "postures": 60, "static": 30, "interaction": 120}


def parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise HandARError(f"--size must be WIDTHxHEIGHT, e.g. 640x480, not {text!r}") from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise HandARError(f"--size {w}x{h} is out of range (16..8192 pixels per side)")
    return w, h


def parse_distortion(text: str) -> tuple:
    if text in DISTORTION_PRESETS:
        return DISTORTION_PRESETS[text]
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise HandARError(f"--distortion must be none, mild, strong or k1[,k2,p1,p2,k3], not {text!r}") from None
    if not 1 <= len(vals) <= 5 or not all(math.isfinite(v) for v in vals):
        raise HandARError("--distortion takes 1 to 5 finite numbers: k1[,k2,p1,p2,k3]")
    return tuple(vals + [0.0] * (5 - len(vals)))


def validate(o: SynthOptions) -> SynthOptions:
    if o.preset not in PRESETS:
        raise HandARError(f"unknown preset {o.preset!r}; choose one of {', '.join(PRESETS)}")
    if o.engine not in ENGINES:
        raise HandARError(f"unknown engine {o.engine!r}; choose one of {', '.join(ENGINES)}")
    if o.background not in BACKGROUND_KINDS + ("mixed", "none"):
        raise HandARError(f"unknown background {o.background!r}; choose one of {', '.join(BACKGROUND_KINDS)}, "
                          "mixed, none")
    if o.skin is not None and not 0 <= o.skin < len(SKIN_TONES):
        raise HandARError(f"--skin must be 0..{len(SKIN_TONES) - 1} (light to dark), not {o.skin}")
    if o.frames is None:
        o.frames = DEFAULT_FRAMES[o.preset]
    if not 1 <= o.frames <= 100000:
        raise HandARError(f"--frames must be 1..100000, not {o.frames}")
    if not 0.001 <= o.baseline <= 2.0:
        raise HandARError(f"--baseline must be 0.001..2 metres, not {o.baseline}")
    if o.focal is None:
        o.focal = 600.0 * o.size[0] / 640.0
    if not 10 <= o.focal <= 20000:
        raise HandARError(f"--focal must be 10..20000 pixels, not {o.focal}")
    if o.hand_size is not None and not 0.6 <= o.hand_size <= 1.5:
        raise HandARError(f"--hand-size must be 0.6..1.5 (1.0 = palm 85 mm wide), not {o.hand_size}")
    if o.face_distance is not None and not 0.3 <= o.face_distance <= 3.0:
        raise HandARError(f"--face-distance must be 0.3..3.0 m, not {o.face_distance}")
    if not o.fps > 0:
        raise HandARError("--fps must be positive")
    for name in ("sleeve", "face"):
        if getattr(o, name) not in ("yes", "no", "random"):
            raise HandARError(f"--{name} must be yes, no or random")
    if o.image_format not in ("jpg", "png", "bmp"):
        raise HandARError("--image-format must be jpg, png or bmp")
    if not 0 <= o.subdiv <= 3:
        raise HandARError("--subdiv must be 0..3")
    return o


# ------------------------------------------------------------------------------------------------------- the rig
def rig(o: SynthOptions):
    """(StereoCalibration of the rig as written to the session, render-canvas margin in pixels). The right camera
    is the left one moved by ``baseline`` along +x: x_right = x_left + T with T = (-baseline, 0, 0), R = I."""
    from .calibration import StereoCalibration

    w, h = o.size
    K = np.array([[o.focal, 0.0, (w - 1) / 2.0], [0.0, o.focal, (h - 1) / 2.0], [0.0, 0.0, 1.0]])
    D = np.array([list(o.distortion)], np.float64)
    cal = StereoCalibration(K, D, K.copy(), D.copy(), np.eye(3), np.array([[-o.baseline], [0.0], [0.0]]), (w, h))
    return cal


def canvas_for(cal) -> tuple[np.ndarray, tuple[int, int], int]:
    """The ideal pinhole canvas Blender renders into: (K_canvas, (W, H), margin). With distortion the canvas is
    larger than the image by ``margin`` pixels on each side so the post-warp never samples outside it."""
    w, h = cal.image_size
    D = np.asarray(cal.D1, np.float64).ravel()
    if not np.any(D):
        return cal.K1.copy(), (w, h), 0
    ideal = ideal_coords(cal.K1, D, (w, h))
    need = max(float(-ideal[..., 0].min()), float(ideal[..., 0].max() - (w - 1)),
               float(-ideal[..., 1].min()), float(ideal[..., 1].max() - (h - 1)), 0.0)
    margin = int(math.ceil(need)) + 4
    Kc = cal.K1.copy()
    Kc[0, 2] += margin
    Kc[1, 2] += margin
    return Kc, (w + 2 * margin, h + 2 * margin), margin


def ideal_coords(K, D, size):
    """For every pixel (u, v) of the distorted image, the ideal (pinhole, same K) pixel it sees: an (H, W, 2)
    float32 map built with cv2.undistortPointsIter (so that cv2.undistortPoints with D inverts the warp)."""
    import cv2

    w, h = size
    uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    pts = np.stack([uu.ravel(), vv.ravel()], axis=1).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-9)
    und = cv2.undistortPointsIter(pts, K, np.asarray(D, np.float64).ravel(), None, K, crit)
    return und.reshape(h, w, 2).astype(np.float32)


# ----------------------------------------------------------------------------------------------------- the plan
@dataclasses.dataclass
class HandState:
    side: str
    role: str
    angles: np.ndarray
    posture_key: str
    posture_info: dict
    camera_from_palm: np.ndarray
    skin: int
    size: float
    present: bool = True


@dataclasses.dataclass
class FramePlan:
    hands: list
    background: int          # index into SessionPlan.backgrounds
    face_visible: bool
    light: dict
    objects: dict = dataclasses.field(default_factory=dict)   # name -> camera_from_object 4x4 (interaction)
    objects_in_palm: dict = dataclasses.field(default_factory=dict)


@dataclasses.dataclass
class SessionPlan:
    options: SynthOptions
    frames: list
    backgrounds: list        # list of (kind, seed, depth_m)
    sleeves: dict            # side -> bool
    face: dict | None        # {"center_m": [..], "scale": s}
    scene: dict | None = None  # interaction: objects and events (scene.json)
    objects: list | None = None  # interaction: object descriptions (name, shape, size_m, position in palm)


def _smooth_noise(rng, n, amp, n_terms=3, base_period=(90, 220)):
    """A smooth random signal of n samples: a sum of sines with random periods and phases, |x| <= amp."""
    t = np.arange(n, dtype=np.float64)
    out = np.zeros(n)
    weights = rng.uniform(0.5, 1.0, n_terms)
    weights /= weights.sum()
    for k in range(n_terms):
        period = rng.uniform(*base_period) / (k + 1)
        out += weights[k] * np.sin(2 * np.pi * t / period + rng.uniform(0, 2 * np.pi))
    return amp * out


R_FACING = np.diag([1.0, -1.0, -1.0])
"""camera_from_palm rotation of a palm facing the camera, fingers up (palm +Y = image up, +Z = towards camera)."""


def _anchor_rotation(rx, ry, rz):
    return G.euler_xyz(rx, ry, rz) @ R_FACING


def _light(rng, engine):
    return {"studio": str(rng.choice(["studio.sl", "basic.sl", "outdoor.sl", "rim.sl", "paint.sl"],
                                     p=[0.4, 0.25, 0.2, 0.1, 0.05])),
            "rotate_z": float(rng.uniform(-math.pi, math.pi)), "gain": float(rng.uniform(0.85, 1.15)),
            "wb": [float(v) for v in rng.uniform(0.93, 1.07, 3)], "strength": float(rng.uniform(0.7, 1.3)),
            "target_y": float(rng.uniform(125.0, 175.0))}


def _pick_bg(o, rng):
    if o.background in ("mixed",):
        return str(rng.choice(BACKGROUND_KINDS))
    return o.background


def _skin(o, rng):
    return int(o.skin) if o.skin is not None else int(rng.integers(len(SKIN_TONES)))


def _yesno(v, rng, p=0.5):
    return bool(rng.random() < p) if v == "random" else v == "yes"


def make_plan(o: SynthOptions) -> SessionPlan:
    rng = np.random.default_rng(o.seed)
    builder = {"demo": _plan_demo, "postures": _plan_postures, "static": _plan_static,
               "interaction": _plan_interaction}[o.preset]
    return builder(o, rng)


def _face(o, rng, wanted):
    if not _yesno(o.face, rng, 0.5 if wanted else 0.0) and not (o.face == "yes"):
        return None
    x = float(rng.choice([-1, 1]) * rng.uniform(0.15, 0.35))
    y = float(rng.uniform(-0.15, 0.05))
    z = float(rng.uniform(0.9, 1.4))   # (drawn in this order whatever the options: seeds keep their sessions)
    if o.face_distance is not None:
        k = float(o.face_distance) / 1.15   # the same place in the picture as at the default distances
        x, y, z = x * k, y * k, float(o.face_distance)
    return {"center_m": [x, y, z], "scale": float(rng.uniform(0.9, 1.1))}


def _plan_static(o, rng):
    n = o.frames
    size = o.hand_size or float(rng.uniform(0.92, 1.08))
    skin = _skin(o, rng)
    side = "left"
    R = _anchor_rotation(*rng.uniform(-20, 20, 3))
    t = [float(rng.uniform(-0.05, 0.05)), float(rng.uniform(-0.03, 0.03)), float(rng.uniform(0.35, 0.55))]
    M = G.make_pose(R, t)
    key = "open_spread"
    info = P.PostureTrack([(0, key)]).at(0)
    light = _light(rng, o.engine)
    bgs = [(_pick_bg(o, rng), int(rng.integers(1 << 30)), float(rng.uniform(1.2, 3.0)))]
    face = _face(o, rng, True)
    frames = [FramePlan([HandState(side, "anchor", info["angles"], key, info, M, skin, size)], 0,
                        face is not None, light) for _ in range(n)]
    return SessionPlan(o, frames, bgs, {"left": _yesno(o.sleeve, rng), "right": False}, face)


def _plan_postures(o, rng):
    n = o.frames
    block = 5
    keys = list(P.POSTURE_KEYS)
    frames, bgs = [], []
    order = []
    face = _face(o, rng, True)
    sleeves = {"left": _yesno(o.sleeve, rng), "right": _yesno(o.sleeve, rng)}
    nb = (n + block - 1) // block
    skins = [(_skin(o, rng) if o.skin is not None else int(b % len(SKIN_TONES))) for b in range(nb)]
    rng.shuffle(skins) if o.skin is None else None
    for b in range(nb):
        if not order:
            order = list(rng.permutation(keys))
        key = str(order.pop())
        side = "left" if b % 2 == 0 else "right"
        size = o.hand_size or float(rng.uniform(0.9, 1.1))
        tilt0 = rng.uniform(-40, 40, 3)
        dtilt = rng.uniform(-5, 5, 3)
        z = float(rng.uniform(0.3, 0.7))
        half = z * 0.22
        xy0 = rng.uniform(-half, half, 2) * np.array([1.0, 0.6])
        dxy = rng.uniform(-0.01, 0.01, 2)
        bgs.append((_pick_bg(o, rng), int(rng.integers(1 << 30)), float(rng.uniform(1.2, 3.0))))
        light = _light(rng, o.engine)
        face_vis = face is not None and bool(rng.random() < 0.6)
        info = P.PostureTrack([(0, key)]).at(0)
        for j in range(block):
            if len(frames) >= n:
                break
            u = j / max(block - 1, 1) - 0.5
            R = _anchor_rotation(*(tilt0 + u * dtilt))
            t = [xy0[0] + u * dxy[0], xy0[1] + u * dxy[1], z + u * 0.01]
            hs = HandState(side, "anchor", info["angles"], key, info, G.make_pose(R, t), skins[b], size)
            frames.append(FramePlan([hs], b, face_vis, light))
    return SessionPlan(o, frames, bgs, sleeves, face)


# --------------------------------------------------------------------------------------------- two-hand scripts
POINTER_R = None


def _pointer_rotation(wobble=(0.0, 0.0, 0.0)):
    y = np.array([-1.0, 0.22, 0.32])
    y /= np.linalg.norm(y)
    z = np.array([0.0, 0.55, -0.85])
    z = z - y * (z @ y)
    z /= np.linalg.norm(z)
    x = np.cross(y, z)
    return G.euler_xyz(*wobble) @ np.stack([x, y, z], axis=1)


def _anchor_track(o, rng, n, amp_deg=25.0, amp_xy=0.05):
    z0 = float(rng.uniform(0.40, 0.50))
    rx = _smooth_noise(rng, n, amp_deg * 0.8)
    ry = _smooth_noise(rng, n, amp_deg)
    rz = _smooth_noise(rng, n, amp_deg * 0.6)
    px = -0.04 + _smooth_noise(rng, n, amp_xy)
    py = 0.01 + _smooth_noise(rng, n, amp_xy * 0.6)
    pz = z0 + _smooth_noise(rng, n, 0.06)
    return [G.make_pose(_anchor_rotation(rx[i], ry[i], rz[i]), (px[i], py[i], pz[i])) for i in range(n)]


HOVER_MARGIN_M = 0.012
GRAB_MARGIN_M = 0.020


def _nearest(objects, positions, point, margin):
    """Name of the object nearest to ``point`` whose centre is within size/2 + margin of it, else None."""
    best, best_d = None, None
    for ob in objects:
        d = float(np.linalg.norm(np.asarray(positions[ob["name"]]) - point))
        if d < ob["size_m"] / 2 + margin and (best_d is None or d < best_d):
            best, best_d = ob["name"], d
    return best


OBJECTS = (
    {"name": "cube", "shape": "cube", "size_m": 0.030, "position": (0.022, 0.012, 0.035)},
    {"name": "ball", "shape": "sphere", "size_m": 0.030, "position": (-0.022, 0.030, 0.035)},
    {"name": "cone", "shape": "cone", "size_m": 0.030, "position": (0.0, -0.020, 0.030)},
)


def _pointer_script(n, objects, gentle):
    """Key list [(frame, target kind, object index or None, posture key)] over n frames: enter, hover the first
    object, hover the second, grab it, move it, release (open), leave."""
    f = lambda x: int(round(x * (n - 1)))  # noqa: E731
    return [
        (0, "out", None, "point"),
        (f(0.14), "approach", 0, "point"),
        (f(0.22), "hover", 0, "point"),
        (f(0.32), "hover", 0, "point"),
        (f(0.40), "hover", 1, "point"),
        (f(0.48), "hover", 1, "point"),
        (f(0.55), "grab", 1, "grab"),
        (f(0.60), "grab", 1, "grab"),
        (f(0.74), "move", 1, "grab"),
        (f(0.80), "move", 1, "open_spread"),
        (f(0.88), "retreat", None, "open_spread"),
        (n - 1, "out", None, "open_spread"),
    ]


def _plan_two_hands(o, rng, gentle: bool):
    n = o.frames
    size_a = o.hand_size or float(rng.uniform(0.95, 1.05))
    size_p = o.hand_size or float(rng.uniform(0.95, 1.05))
    skin = _skin(o, rng)
    anchors = _anchor_track(o, rng, n, amp_deg=18.0 if gentle else 30.0, amp_xy=0.03 if gentle else 0.05)
    a_track = P.PostureTrack([(0, "open_spread"), (int(0.62 * n), "open_spread"), (int(0.66 * n), "open_together"),
                              (int(0.72 * n), "open_together"), (int(0.76 * n), "open_spread")],
                             transition=max(3, n // 30))
    objects = [dict(ob, position=tuple(float(v) for v in np.array(ob["position"]) + rng.uniform(-0.006, 0.006, 3)))
               for ob in OBJECTS]
    order = [int(k) for k in rng.permutation(len(objects))]  # which object is hovered first, which is grabbed
    objects = [objects[k] for k in order]
    script = _pointer_script(n, objects, gentle)
    p_track = P.PostureTrack([(fr, key) for fr, _, _, key in script], transition=max(3, n // 24))
    shape_p = G.HandShape(size=size_p)
    release_pos = np.array([0.075, -0.030, 0.055]) + rng.uniform(-0.01, 0.01, 3)
    # pointer effector targets in the anchor palm frame, per key
    key_pos = []
    for fr, kind, obj, key in script:
        if kind == "out":
            tgt = np.array([0.32, 0.10, 0.10])
        elif kind == "approach":
            tgt = np.array(objects[obj]["position"]) + np.array([0.08, 0.02, 0.05])
        elif kind in ("hover", "grab"):
            tgt = np.array(objects[obj]["position"], np.float64)
        elif kind == "move":
            tgt = release_pos
        else:
            tgt = release_pos + np.array([0.10, 0.02, 0.06])
        key_pos.append(tgt)
    frames_keys = [s[0] for s in script]
    light = _light(rng, o.engine)
    bgs = [(_pick_bg(o, rng), int(rng.integers(1 << 30)), float(rng.uniform(1.2, 3.0)))]
    face = _face(o, rng, True)
    wob = [_smooth_noise(rng, n, 6.0) for _ in range(3)]
    frames = []
    obj_pose = {ob["name"]: np.array(ob["position"], np.float64) for ob in objects}
    held = None
    held_offset = np.zeros(3)
    for i in range(n):
        A = anchors[i]
        ainfo = a_track.at(i)
        pinfo = p_track.at(i)
        # effector target (anchor palm frame): smooth interpolation between script keys
        k = int(np.searchsorted(frames_keys, i, side="right") - 1)
        k = min(max(k, 0), len(script) - 1)
        if k + 1 < len(script):
            f0, f1 = frames_keys[k], frames_keys[k + 1]
            s = P.smoothstep((i - f0) / max(f1 - f0, 1))
            tgt = (1 - s) * key_pos[k] + s * key_pos[k + 1]
        else:
            tgt = key_pos[-1]
        Rp = _pointer_rotation((wob[0][i], wob[1][i], wob[2][i]))
        pts = G.palm_points(pinfo["angles"], shape_p, "right")
        grab_w = float(np.clip(pinfo["angles"][0] / P.POSTURES["grab"][0], 0.0, 1.0))  # index MCP flexion
        eff_local = (1 - grab_w) * pts["fingertips"][1] + grab_w * pts["grab_point"]
        tgt_cam = G.transform(A, tgt[None])[0]
        Mp = G.make_pose(Rp, tgt_cam - Rp @ eff_local)
        hands = [HandState("left", "anchor", ainfo["angles"], ainfo["key"], ainfo, A, skin, size_a),
                 HandState("right", "pointer", pinfo["angles"], pinfo["key"], pinfo, Mp, skin, size_p)]
        # object bookkeeping (grab when the pointer closes to a fist at an object, release when it opens)
        grab_pt_palm = G.transform(np.linalg.inv(A), G.transform(Mp, pts["grab_point"][None]))[0]
        if held is None and pinfo["key"] == "grab":
            held = _nearest(objects, {k: v for k, v in obj_pose.items()}, grab_pt_palm, GRAB_MARGIN_M)
            if held is not None:
                held_offset = obj_pose[held] - grab_pt_palm
        elif held is not None and pinfo["key"] != "grab":
            held = None
        if held is not None:
            obj_pose[held] = grab_pt_palm + held_offset
        objs_palm = {}
        objs_cam = {}
        for ob in objects:
            Mo = G.make_pose(np.eye(3), obj_pose[ob["name"]])
            objs_palm[ob["name"]] = Mo
            objs_cam[ob["name"]] = A @ Mo
        frames.append(FramePlan(hands, 0, face is not None, light, objs_cam, objs_palm))
    plan = SessionPlan(o, frames, bgs, {"left": _yesno(o.sleeve, rng), "right": _yesno(o.sleeve, rng)}, face)
    plan.objects = objects
    plan.scene = interaction_scene(plan)
    return plan


def _plan_demo(o, rng):
    return _plan_two_hands(o, rng, gentle=True)


def _plan_interaction(o, rng):
    return _plan_two_hands(o, rng, gentle=False)




def interaction_scene(plan: SessionPlan) -> dict:
    """scene.json: the virtual objects (pose in the anchor palm frame at the start) and ground-truth events
    computed from the geometry of every frame: ``hover`` (pointer posture ``point`` and its index fingertip within
    the object's half size + HOVER_MARGIN_M of its centre), ``grab`` (pointer closes to ``grab`` with its grab point
    within half size + GRAB_MARGIN_M), ``release`` (the fist opens), with the object's final pose."""
    objs = []
    for ob in plan.objects:
        objs.append({"name": ob["name"], "shape": ob["shape"], "size_m": ob["size_m"],
                     "pose_in_palm": G.r6(plan.frames[0].objects_in_palm[ob["name"]])})
    events = []
    hovering: dict = {}
    held = None
    for i, fp in enumerate(plan.frames):
        A = fp.hands[0].camera_from_palm
        p = fp.hands[1]
        pts = G.palm_points(p.angles, G.HandShape(size=p.size), "right")
        tip = G.transform(np.linalg.inv(A) @ p.camera_from_palm, pts["fingertips"][1][None])[0]
        for ob in plan.objects:
            name = ob["name"]
            c = fp.objects_in_palm[name][:3, 3]
            on = p.posture_key == "point" and np.linalg.norm(tip - c) < ob["size_m"] / 2 + HOVER_MARGIN_M
            if on and name not in hovering:
                hovering[name] = i
            elif not on and name in hovering:
                events.append({"type": "hover", "object": name, "start_frame": hovering.pop(name),
                               "end_frame": i - 1})
        moved = [ob["name"] for ob in plan.objects if i > 0 and not np.allclose(
            fp.objects_in_palm[ob["name"]], plan.frames[i - 1].objects_in_palm[ob["name"]], atol=1e-9)]
        if held is None and p.posture_key == "grab" and i > 0 and plan.frames[i - 1].hands[1].posture_key != "grab":
            grab_pt = G.transform(np.linalg.inv(A) @ p.camera_from_palm, pts["grab_point"][None])[0]
            held = _nearest(plan.objects, {k: v[:3, 3] for k, v in fp.objects_in_palm.items()}, grab_pt,
                            GRAB_MARGIN_M)
            if held is not None:
                events.append({"type": "grab", "object": held, "frame": i})
        elif held is not None and p.posture_key != "grab":
            events.append({"type": "release", "object": held, "frame": i,
                           "pose_in_palm": G.r6(fp.objects_in_palm[held])})
            held = None
        del moved
    n = len(plan.frames)
    for name, start in hovering.items():
        events.append({"type": "hover", "object": name, "start_frame": start, "end_frame": n - 1})
    events.sort(key=lambda e: e.get("frame", e.get("start_frame", 0)))
    final = {ob["name"]: G.r6(plan.frames[-1].objects_in_palm[ob["name"]]) for ob in plan.objects}
    return {"format": "handar-scene", "version": 1, "frame_of_reference": "palm frame of the anchor hand (left)",
            "objects": objs, "events": events, "final_pose_in_palm": final,
            "rules": {"hover": f"pointer posture point and index fingertip within size/2 + {HOVER_MARGIN_M} m of "
                               "the object centre",
                      "grab": f"pointer closes to grab with its grab point within size/2 + {GRAB_MARGIN_M} m",
                      "release": "the grabbing hand leaves the grab posture; the object keeps its pose"}}
