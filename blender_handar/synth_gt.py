"""The synthetic hand's geometry and ground truth, in plain numpy (no bpy): skeleton forward kinematics, the smooth
surface mesh that Blender renders, the palm frame, rig projections and the per-hand ground-truth record.

Everything is expressed first in the **palm frame** of the hand (the frame of issue 3, used by every later issue):
origin at the palm centre on the palm's front surface (centre of the largest circle inside the palm), +Z out of the
palm's front, +Y along the palm towards the middle finger's base (the middle finger's MCP joint lies on the +Y axis),
+X = Y x Z. For a right hand +X points to the thumb side, for a left hand to the little-finger side. A hand is
placed in the left camera's frame (OpenCV axes, metres) by ``camera_from_palm`` (4x4).

The mesh is built here too (vertices + faces as numpy arrays with a fixed topology for every posture), so the
rendered surface and the ground truth come from the same numbers: fingertips are the extreme points of the
fingertip caps, the palm centre is a vertex of the palm's front surface.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .postures import FINGERS

RING = 18          # vertices per finger cross-section
ARM_RING = 24      # vertices per forearm cross-section


def rot(axis, deg: float) -> np.ndarray:
    """3x3 rotation about ``axis`` by ``deg`` degrees (Rodrigues)."""
    a = np.asarray(axis, np.float64)
    a = a / np.linalg.norm(a)
    th = math.radians(deg)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * K @ K


def euler_xyz(rx: float, ry: float, rz: float) -> np.ndarray:
    return rot((1, 0, 0), rx) @ rot((0, 1, 0), ry) @ rot((0, 0, 1), rz)


def make_pose(R: np.ndarray, t) -> np.ndarray:
    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = np.asarray(t, np.float64).ravel()
    return M


def transform(M: np.ndarray, pts: np.ndarray) -> np.ndarray:
    pts = np.asarray(pts, np.float64)
    return pts @ M[:3, :3].T + M[:3, 3]


@dataclasses.dataclass
class HandShape:
    """Adult proportions in metres for ``size`` = 1.0 (palm width across the knuckles ~ 85 mm)."""

    size: float = 1.0
    palm_width: float = 0.085
    palm_thickness: float = 0.029
    palm_top: float = 0.060        # palm body top edge (y), just past the knuckles
    palm_bottom: float = -0.050    # palm body bottom edge (y), the wrist crease

    # per long finger: MCP (x, y), base splay (deg, + towards thumb), phalanx lengths, radii at MCP/PIP/DIP/tip
    mcp_xy = {"index": (0.0215, 0.050), "middle": (0.0, 0.054), "ring": (-0.0195, 0.051), "little": (-0.0335, 0.043)}
    splay = {"index": 3.0, "middle": 0.0, "ring": -3.0, "little": -7.0}
    lengths = {"index": (0.041, 0.024, 0.020), "middle": (0.046, 0.028, 0.021), "ring": (0.043, 0.027, 0.021),
               "little": (0.034, 0.020, 0.019), "thumb": (0.046, 0.032, 0.027)}
    radii = {"index": (0.0098, 0.0087, 0.0078, 0.0071), "middle": (0.0100, 0.0090, 0.0080, 0.0072),
             "ring": (0.0094, 0.0084, 0.0076, 0.0069), "little": (0.0084, 0.0074, 0.0067, 0.0061),
             "thumb": (0.0145, 0.0108, 0.0098, 0.0086)}
    cmc: tuple = (0.025, -0.027)   # thumb carpometacarpal joint (x, y)
    # The model is laid out in construction coordinates; the palm frame origin is the centre of the largest circle
    # inside the palm body's outline, which lies at (0, origin_y) there (measured by a distance transform of the
    # outline: see tests/test_synth.py). Every point is shifted by -origin_y along y into the palm frame.
    origin_y: float = 0.016

    def offset(self) -> np.ndarray:
        return np.array([0.0, self.origin_y * self.size, 0.0])

    @property
    def palm_width_m(self) -> float:
        return self.palm_width * self.size


def _flex(d, p, deg):
    """Bend direction ``d`` towards ``p`` (both unit, orthogonal) by ``deg``; returns the new (d, p)."""
    th = math.radians(deg)
    c, s = math.cos(th), math.sin(th)
    return c * d + s * p, -s * d + c * p


def skeleton(angles: np.ndarray, shape: HandShape | None = None) -> dict:
    """Joint positions of a RIGHT hand in its palm frame. Returns {finger: (points 5x3, palmar dirs 4x3,
    radii 4)} where points are base, MCP(CMC for the thumb), PIP(MCP), DIP(IP), tip, and ``palmar`` holds, per
    segment, the unit vector towards the finger's palmar side."""
    shape = shape or HandShape()
    s = shape.size
    a = np.asarray(angles, np.float64)
    zc = -0.5 * shape.palm_thickness * s
    out = {}
    for i, f in enumerate(FINGERS[1:]):
        mcp_f, pip_f, dip_f, abd = a[4 * i: 4 * i + 4]
        x, y = shape.mcp_xy[f]
        mcp = np.array([x * s, y * s, zc])
        d = rot((0, 0, 1), -(shape.splay[f] + abd)) @ np.array([0.0, 1.0, 0.0])  # + towards +X (thumb)
        p = np.array([0.0, 0.0, 1.0])
        base = mcp - np.array([0.0, 0.030 * s, 0.0])  # inside the palm, along the metacarpal
        pts, pal = [base, mcp], [p]
        cur = mcp
        for L, ang in zip(shape.lengths[f], (mcp_f, pip_f, dip_f)):
            d, p = _flex(d, p, ang)
            cur = cur + d * L * s
            pts.append(cur)
            pal.append(p)
        out[f] = (np.array(pts) - shape.offset(), np.array(pal), np.array(shape.radii[f]) * s)
    spread, lift, th_mcp, th_ip = a[16:20]
    sr, lr = math.radians(spread), math.radians(lift)
    d = np.array([math.sin(sr) * math.cos(lr), math.cos(sr) * math.cos(lr), math.sin(lr)])
    q = np.array([-0.55, 0.0, 0.85])  # thumb flexes across the palm and towards its front
    q = q - d * (q @ d)
    q /= np.linalg.norm(q)
    cmc = np.array([shape.cmc[0] * s, shape.cmc[1] * s, zc * 1.15])
    base = cmc - d * 0.012 * s
    pts, pal = [base, cmc], [q]
    cur = cmc
    for L, ang in zip(shape.lengths["thumb"], (0.0, th_mcp, th_ip)):
        d, q = _flex(d, q, ang)
        cur = cur + d * L * s
        pts.append(cur)
        pal.append(q)
    out["thumb"] = (np.array(pts) - shape.offset(), np.array(pal), np.array(shape.radii["thumb"]) * s)
    return out


def fingertips(angles: np.ndarray, shape: HandShape | None = None, side: str = "right") -> np.ndarray:
    """5x3 fingertip points (thumb first) in the palm frame of a ``side`` hand."""
    sk = skeleton(angles, shape)
    tips = np.array([sk[f][0][-1] for f in FINGERS])
    return mirror_points(tips) if side == "left" else tips


def mirror_points(p: np.ndarray) -> np.ndarray:
    p = np.array(p, np.float64, copy=True)
    p[..., 0] *= -1.0
    return p


# ----------------------------------------------------------------------------------------------------------- mesh
class MeshBuilder:
    def __init__(self):
        self.verts: list[np.ndarray] = []
        self.faces: list[list[int]] = []
        self.mat: list[int] = []
        self.n = 0

    def add_verts(self, v: np.ndarray) -> int:
        v = np.asarray(v, np.float64).reshape(-1, 3)
        start = self.n
        self.verts.append(v)
        self.n += len(v)
        return start

    def add_faces(self, faces, mat: int = 0):
        for f in faces:
            self.faces.append(list(f))
            self.mat.append(mat)

    def ring_strip(self, a: int, b: int, m: int, mat: int = 0):
        self.add_faces([[a + j, a + (j + 1) % m, b + (j + 1) % m, b + j] for j in range(m)], mat)

    def fan(self, ring: int, centre: int, m: int, mat: int = 0, flip: bool = False):
        for j in range(m):
            f = [ring + j, ring + (j + 1) % m, centre]
            self.add_faces([f[::-1] if flip else f], mat)

    def result(self):
        return np.concatenate(self.verts), self.faces, self.mat


def _frames_along(points, palmar_per_point):
    """Tangents and orthonormal (palmar, lateral) vectors for rings along a path."""
    t = np.gradient(points, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    p = palmar_per_point - t * np.sum(palmar_per_point * t, axis=1, keepdims=True)
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    lat = np.cross(t, p)
    return t, p, lat


def _tube(mb: MeshBuilder, pts, pal, radii, flat: float, m: int, cap_tip: bool, mat: int = 0,
          samples=(6, 10, 8, 6), smooth_iter: int = 12):
    """A smooth tube through skeleton ``pts`` (base, j1, j2, j3, tip), ending in a rounded cap whose extreme
    point is exactly ``pts[-1]``."""
    tip_dir = pts[-1] - pts[-2]
    tip_dir /= np.linalg.norm(tip_dir)
    r_tip = radii[-1]
    end = pts[-1] - tip_dir * r_tip  # centre of the fingertip's cap
    ctrl = [pts[0], pts[1], pts[2], pts[3], end]
    rad = [0.8 * radii[0], radii[0], radii[1], radii[2], r_tip]
    palc = [pal[0], pal[0], pal[1], pal[2], pal[3]]
    P, R, N = [], [], []
    for k, ns in enumerate(samples):
        for j in range(ns):
            u = j / ns
            P.append((1 - u) * ctrl[k] + u * ctrl[k + 1])
            R.append((1 - u) * rad[k] + u * rad[k + 1])
            N.append((1 - u) * palc[k] + u * palc[k + 1])
    P.append(ctrl[-1]), R.append(rad[-1]), N.append(palc[-1])
    P, R, N = np.array(P), np.array(R), np.array(N)
    # knuckles: the finger is a little wider at its PIP and DIP joints than between them
    idx = np.arange(len(P), dtype=np.float64)
    for k in (2, 3):
        j = float(sum(samples[:k]))
        R = R * (1.0 + 0.07 * np.exp(-0.5 * ((idx - j) / (0.18 * samples[k])) ** 2))
    for _ in range(smooth_iter):  # round the corners at the joints (endpoints fixed)
        P[1:-1] = 0.25 * P[:-2] + 0.5 * P[1:-1] + 0.25 * P[2:]
    P[-2] = 0.5 * (P[-3] + P[-1]) if len(P) > 3 else P[-2]
    t, p, lat = _frames_along(P, N)
    t[-1] = tip_dir
    th = np.linspace(0, 2 * np.pi, m, endpoint=False)
    rings = []
    for c, r, pv, lv in zip(P, R, p, lat):
        rings.append(c + r * np.cos(th)[:, None] * lv + r * flat * np.sin(th)[:, None] * pv)
    if cap_tip:
        pv, lv, tv = p[-1], lat[-1], tip_dir
        for phi in (15.0, 30.0, 45.0, 60.0, 75.0):
            ph = math.radians(phi)
            c = end + tv * r_tip * math.sin(ph)
            rr = r_tip * math.cos(ph)
            rings.append(c + rr * np.cos(th)[:, None] * lv + rr * flat * np.sin(th)[:, None] * pv)
    starts = [mb.add_verts(r) for r in rings]
    for a, b in zip(starts, starts[1:]):
        mb.ring_strip(a, b, m, mat)
    base_c = mb.add_verts(P[0])
    mb.fan(starts[0], base_c, m, mat, flip=False)
    if cap_tip:
        tip_i = mb.add_verts(pts[-1])
        mb.fan(starts[-1], tip_i, m, mat, flip=True)


def _palm(mb: MeshBuilder, shape: HandShape, mat: int = 0, nu: int = 48, nv: int = 15):
    s = shape.size
    a = 0.5 * shape.palm_width * s
    yc = 0.5 * (shape.palm_top + shape.palm_bottom) * s
    b = 0.5 * (shape.palm_top - shape.palm_bottom) * s
    c = 0.5 * shape.palm_thickness * s
    zc = -c

    def sp(x, e):
        return np.sign(x) * np.abs(x) ** e

    us = np.linspace(-np.pi, np.pi, nu, endpoint=False)
    vs = np.linspace(-np.pi / 2, np.pi / 2, nv + 2)[1:-1]
    starts = []
    for v in vs:
        cu, su = sp(np.cos(us), 0.55), sp(np.sin(us), 0.75)
        cv, svv = sp(np.cos(v), 0.6), sp(np.sin(v), 0.6)
        yy = su * cv
        taper = 0.78 + 0.22 * np.clip((yy + 1) / 2, 0, 1) ** 0.7  # narrower towards the wrist
        x = a * cu * cv * taper
        y = yc + b * yy
        # thicker on the thumb side near the wrist (thenar) and a slightly cupped front
        z = zc + c * svv * np.ones_like(us)
        ring = np.stack([x, y, z], axis=1)
        starts.append(mb.add_verts(ring - shape.offset()))
    for i0, i1 in zip(starts, starts[1:]):
        mb.ring_strip(i0, i1, nu, mat)
    back = mb.add_verts(np.array([0.0, yc, zc - c]) - shape.offset())
    front = mb.add_verts([0.0, 0.0, 0.0])  # the palm centre (palm frame origin) is a vertex of the front surface
    mb.fan(starts[0], back, nu, mat, flip=True)
    mb.fan(starts[-1], front, nu, mat)


def _forearm(mb: MeshBuilder, shape: HandShape, sleeve: bool, mat_skin: int = 0, mat_sleeve: int = 2,
             length: float = 0.24):
    s = shape.size
    zc = -0.5 * shape.palm_thickness * s
    th = np.linspace(0, 2 * np.pi, ARM_RING, endpoint=False)
    ys = np.array([-0.020, -0.045, -0.065, -0.095, -0.14, -0.19, -0.02 - length]) * s - shape.origin_y * s
    rx = np.array([0.029, 0.029, 0.0285, 0.030, 0.0325, 0.034, 0.034]) * s
    rz = np.array([0.0130, 0.0140, 0.0160, 0.0190, 0.022, 0.024, 0.024]) * s
    starts = _elliptic_tube(mb, th, ys, rx, rz, zc, mat_skin)
    top = mb.add_verts([0.0, ys[0], zc])
    end = mb.add_verts([0.0, ys[-1], zc])
    mb.fan(starts[0], top, ARM_RING, mat_skin)
    mb.fan(starts[-1], end, ARM_RING, mat_skin, flip=True)
    if sleeve:
        sy = np.array([-0.11, -0.125, -0.16, -0.20, -0.02 - length - 0.01]) * s - shape.origin_y * s
        grow = 0.009 * s
        srx = np.interp(sy, ys[::-1], rx[::-1]) + grow
        srz = np.interp(sy, ys[::-1], rz[::-1]) + grow
        srx[0] -= grow * 0.6
        srz[0] -= grow * 0.6
        _elliptic_tube(mb, th, sy, srx, srz, zc, mat_sleeve)


def _elliptic_tube(mb: MeshBuilder, th, ys, rx, rz, zc: float, mat: int) -> list:
    """Rings of elliptic cross-section (semi-axes ``rx``, ``rz``) at the heights ``ys`` along the arm, joined by
    quad strips; returns each ring's first vertex index."""
    starts = []
    for y, ax, az in zip(ys, rx, rz):
        ring = np.stack([ax * np.cos(th), np.full_like(th, y), zc + az * np.sin(th)], axis=1)
        starts.append(mb.add_verts(ring))
    for a, b in zip(starts, starts[1:]):
        mb.ring_strip(b, a, ARM_RING, mat)
    return starts


def _ellipsoid(mb: MeshBuilder, centre, axes, radii, mat: int = 0, nu: int = 20, nv: int = 10):
    """An ellipsoid with semi-axes ``radii`` along the columns of ``axes`` (3x3, orthonormal)."""
    c = np.asarray(centre, np.float64)
    A = np.asarray(axes, np.float64) * np.asarray(radii, np.float64)[None, :]
    us = np.linspace(0, 2 * np.pi, nu, endpoint=False)
    starts = []
    for v in np.linspace(-np.pi / 2, np.pi / 2, nv + 2)[1:-1]:
        local = np.stack([np.cos(v) * np.cos(us), np.cos(v) * np.sin(us), np.full_like(us, np.sin(v))], axis=1)
        starts.append(mb.add_verts(c + local @ A.T))
    for a, b in zip(starts, starts[1:]):
        mb.ring_strip(a, b, nu, mat)
    bottom = mb.add_verts(c - A[:, 2])
    top = mb.add_verts(c + A[:, 2])
    mb.fan(starts[0], bottom, nu, mat, flip=True)
    mb.fan(starts[-1], top, nu, mat)


def _muscles(mb: MeshBuilder, sk: dict, shape: HandShape, mat: int = 0):
    """The thenar bulge (the ball of the thumb), following the thumb's metacarpal."""
    s = shape.size
    pts, pal, _ = sk["thumb"]
    cmc, mcp = pts[1], pts[2]
    d = mcp - cmc
    L = np.linalg.norm(d)
    d /= L
    z = np.array([0.0, 0.0, 1.0])
    lat = np.cross(d, z)
    lat /= np.linalg.norm(lat)
    zz = np.cross(lat, d)
    centre = cmc + d * 0.30 * L - zz * 0.002 * s - lat * 0.010 * s
    _ellipsoid(mb, centre, np.stack([lat, zz, d], axis=1), (0.0165 * s, 0.0115 * s, 0.60 * L), mat)


def _nails(mb: MeshBuilder, sk: dict, mat: int = 1):
    """Small flattened nail plates on the back of each fingertip."""
    th = np.linspace(0, 2 * np.pi, 10, endpoint=False)
    for f in FINGERS:
        pts, pal, radii = sk[f]
        d = pts[-1] - pts[-2]
        d /= np.linalg.norm(d)
        p = pal[-1] - d * (pal[-1] @ d)
        p /= np.linalg.norm(p)
        lat = np.cross(d, p)
        r = radii[-1]
        c = pts[-1] - d * (1.25 * r) - p * (0.86 * r)  # on the dorsal side (opposite the palmar direction)
        half_len, half_w = 0.85 * r, 0.62 * r
        ring = c + half_len * np.cos(th)[:, None] * d + half_w * np.sin(th)[:, None] * lat
        ring = ring - p[None, :] * 0.0006
        i0 = mb.add_verts(ring)
        ic = mb.add_verts(c - p * 0.0012)
        mb.fan(i0, ic, len(th), mat, flip=True)


def hand_mesh(angles: np.ndarray, shape: HandShape | None = None, side: str = "right", sleeve: bool = False,
              nails: bool = True):
    """(vertices Nx3 in the palm frame, faces (lists of indices), material index per face: 0 skin, 1 nail,
    2 sleeve). Topology depends only on (sleeve, nails), never on the angles."""
    shape = shape or HandShape()
    sk = skeleton(angles, shape)
    mb = MeshBuilder()
    _palm(mb, shape)
    for f in FINGERS:
        pts, pal, radii = sk[f]
        _tube(mb, pts, pal, radii, flat=0.88, m=RING, cap_tip=True,
              samples=(4, 10, 8, 6) if f == "thumb" else (6, 10, 8, 6))
    _muscles(mb, sk, shape)
    _forearm(mb, shape, sleeve)
    if nails:
        _nails(mb, sk)
    v, faces, mats = mb.result()
    if side == "left":
        v = mirror_points(v)
        faces = [f[::-1] for f in faces]
    return v, faces, mats


# -------------------------------------------------------------------------------------------------- ground truth
def palm_points(angles: np.ndarray, shape: HandShape | None, side: str) -> dict:
    """Named points in the palm frame: palm centre (origin), 5 fingertips, the middle MCP and a grab point."""
    shape = shape or HandShape()
    sk = skeleton(angles, shape)
    tips = np.array([sk[f][0][-1] for f in FINGERS])
    joints = {f: sk[f][0][1:] for f in FINGERS}
    grab = np.array([0.0, 0.040, 0.030]) * shape.size - shape.offset()
    if side == "left":
        tips = mirror_points(tips)
        joints = {f: mirror_points(j) for f, j in joints.items()}
        grab = mirror_points(grab)
    return {"palm_center": np.zeros(3), "fingertips": tips, "joints": joints, "grab_point": grab}


def project(points_cam: np.ndarray, K: np.ndarray, D: np.ndarray, R: np.ndarray | None = None,
            T: np.ndarray | None = None) -> np.ndarray:
    """Pixel coordinates (Nx2) of left-camera-frame points seen by a camera x_c = R x + T with intrinsics K, D
    (OpenCV's model, cv2.projectPoints)."""
    import cv2

    pts = np.asarray(points_cam, np.float64).reshape(-1, 1, 3)
    rvec = np.zeros(3) if R is None else cv2.Rodrigues(np.asarray(R, np.float64))[0]
    tvec = np.zeros(3) if T is None else np.asarray(T, np.float64).ravel()
    uv, _ = cv2.projectPoints(pts, rvec, tvec, np.asarray(K, np.float64), np.asarray(D, np.float64).ravel())
    return uv.reshape(-1, 2)


def orthonormal(R: np.ndarray) -> np.ndarray:
    U, _, Vt = np.linalg.svd(R)
    Rn = U @ Vt
    if np.linalg.det(Rn) < 0:
        U[:, -1] *= -1
        Rn = U @ Vt
    return Rn


def r6(x, nd=6):
    return np.round(np.asarray(x, np.float64), nd).tolist()


# ------------------------------------------------------------------------------------------------ skin colours
def _srgb_lum(c) -> float:
    c = np.asarray(c, np.float64)
    return float(0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2])


def palm_colour(skin_srgb) -> np.ndarray:
    """The lighter, pinker colour of palms and inner forearms: much lighter than the back of the hand for dark
    skin, slightly pinker for light skin (sRGB 0..1)."""
    skin = np.asarray(skin_srgb, np.float64)
    darkness = float(np.clip(1.0 - _srgb_lum(skin) / 0.82, 0.0, 1.0))
    k = 0.12 + 0.38 * darkness
    return skin + (np.array([0.90, 0.70, 0.62]) - skin) * k


def nail_colour(skin_srgb) -> np.ndarray:
    skin = np.asarray(skin_srgb, np.float64)
    return skin + (np.array([0.95, 0.84, 0.84]) - skin) * 0.55


def vertex_colours(verts_rest: np.ndarray, faces, mats, shape: HandShape, skin_srgb, sleeve_srgb,
                   side: str = "right") -> np.ndarray:
    """Per-vertex sRGB colours (N x 3, 0..1) for the hand mesh: back of the hand in the skin colour, palm side
    (from the rest pose: in front of the palm's mid plane) blending to :func:`palm_colour`, nails and sleeve in
    their own colours, plus a faint low-frequency mottling that is fixed per vertex."""
    v = np.asarray(verts_rest, np.float64)
    t = shape.palm_thickness * shape.size
    u = (v[:, 2] + 0.5 * t) / (0.5 * t)
    w = np.clip((u + 0.15) / 0.6, 0.0, 1.0)
    w = w * w * (3 - 2 * w)
    skin = np.asarray(skin_srgb, np.float64)
    col = skin[None, :] * (1 - w[:, None]) + palm_colour(skin)[None, :] * w[:, None]
    phase = np.sin(v[:, 0] * 173.0 + 1.3) * np.sin(v[:, 1] * 131.0 + 0.7) * np.sin(v[:, 2] * 211.0 + 2.1)
    col *= (1.0 + 0.035 * phase)[:, None]
    per_vertex_mat = np.zeros(len(v), np.int32)
    for f, m in zip(faces, mats):
        if m:
            per_vertex_mat[list(f)] = m
    col[per_vertex_mat == 1] = nail_colour(skin)
    col[per_vertex_mat == 2] = np.asarray(sleeve_srgb, np.float64)
    return np.clip(col, 0.0, 1.0)
