"""The palm frame and the 6DOF palm pose, from 3D points. Pure numpy (no cv2, no bpy).

Palm frame (defined in the synthetic-sessions issue, used everywhere): origin at the palm centre on the palm's
front surface; +Z out of the palm's front; +Y along the palm towards the middle finger's base; +X = Y x Z
(a right-handed frame). ``camera_from_palm`` (4x4) maps palm-frame points into the LEFT camera frame with OpenCV
axes (x right, y down, z forward), metres, in the UNRECTIFIED left camera: stereo triangulates in the rectified
left frame ``x_rect = R1 @ x_left``; :func:`unrectify_pose` / :func:`unrectify_points` undo that rotation.
"""

from __future__ import annotations

import math

import numpy as np


def vnorm(v):
    """``vnorm(v)`` (the 2-norm of the flattened array) bit for bit: for float64 it is sqrt(v.v) with
    numpy's own dot, as np.linalg.norm computes it, without its ~4 us of checks (other dtypes: np.linalg.norm)."""
    x = np.asarray(v)
    if x.dtype != np.float64:
        return np.linalg.norm(x)
    x = x.ravel()
    return math.sqrt(x.dot(x))


def cross3(a, b) -> np.ndarray:
    """``np.cross`` of two 3-vectors bit for bit (the same products and differences, in float64), without its
    ~15 us of axis handling."""
    a0, a1, a2 = (float(v) for v in np.asarray(a, np.float64).reshape(3))
    b0, b1, b2 = (float(v) for v in np.asarray(b, np.float64).reshape(3))
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def _unit(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    n = vnorm(v)
    if not np.isfinite(n) or n < 1e-12:
        raise ValueError("zero-length vector")
    return v / n


def orient_normal(normal, origin, palm_faces_camera: bool = True) -> np.ndarray:
    """Flip ``normal`` so that it points out of the palm's front: towards the camera (at the frame's origin) when
    the palm faces the camera (the default, as when you look at your own palm), away from it otherwise."""
    n = _unit(normal)
    towards_camera = -np.asarray(origin, np.float64)
    if (np.dot(n, towards_camera) < 0) == palm_faces_camera:
        n = -n
    return n


def palm_frame(origin, normal, towards_middle) -> np.ndarray:
    """4x4 ``camera_from_palm`` from the palm centre, the (already oriented) palm normal (+Z) and a point or
    direction hint towards the middle finger's base (+Y, made orthogonal to +Z). ``towards_middle`` is a
    DIRECTION (not a point)."""
    o = np.asarray(origin, np.float64).reshape(3)
    z = _unit(normal)
    y = np.asarray(towards_middle, np.float64).reshape(3)
    y = _unit(y - np.dot(y, z) * z)
    x = cross3(y, z)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, o
    return T


def fit_plane(points) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares plane through N >= 3 points: (centroid, unit normal), normal sign arbitrary."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    if len(p) < 3:
        raise ValueError("a plane needs at least 3 points")
    c = p.mean(axis=0)
    _, s, vt = np.linalg.svd(p - c, full_matrices=False)
    return c, vt[-1]


def ransac_plane(points, threshold: float, iterations: int = 64, rng=None, min_inliers: int = 3):
    """Robust plane: RANSAC on 3-point samples, then a least-squares refit on the inliers.
    Returns (centroid, normal, inlier mask) or None if fewer than ``min_inliers`` agree."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    n = len(p)
    if n < 3:
        return None
    rng = np.random.default_rng(0) if rng is None else rng
    idx = rng.integers(0, n, size=(iterations, 3))
    a, b, c = p[idx[:, 0]], p[idx[:, 1]], p[idx[:, 2]]
    normals = np.cross(b - a, c - a)
    norms = np.linalg.norm(normals, axis=1)
    ok = norms > 1e-12
    if not np.any(ok):
        return None
    normals = normals[ok] / norms[ok, None]
    offsets = np.einsum("ij,ij->i", normals, a[ok])
    dist = np.abs(p @ normals.T - offsets)  # (n, k)
    counts = (dist < threshold).sum(axis=0)
    best = int(np.argmax(counts))
    inliers = dist[:, best] < threshold
    if inliers.sum() < max(3, min_inliers):
        return None
    c0, nrm = fit_plane(p[inliers])
    inliers = np.abs((p - c0) @ nrm) < threshold
    if inliers.sum() >= 3:
        c0, nrm = fit_plane(p[inliers])
    return c0, nrm, inliers


def ray_plane(ray_dir, plane_point, plane_normal) -> np.ndarray | None:
    """Intersection of the ray from the camera centre (origin) along ``ray_dir`` with a plane, or None when
    parallel or behind the camera."""
    d = np.asarray(ray_dir, np.float64).reshape(3)
    nrm = np.asarray(plane_normal, np.float64).reshape(3)
    denom = float(np.dot(nrm, d))
    if abs(denom) < 1e-12:
        return None
    s = float(np.dot(nrm, np.asarray(plane_point, np.float64))) / denom
    if s <= 0:
        return None
    return s * d


def unrectify_points(points, R1) -> np.ndarray:
    """Points in the rectified left frame -> the unrectified left camera frame (x_left = R1^T x_rect)."""
    p = np.asarray(points, np.float64)
    return p @ np.asarray(R1, np.float64)  # row vectors: (R1^T p^T)^T = p R1


def unrectify_pose(T_rect, R1) -> np.ndarray:
    """4x4 pose in the rectified left frame -> the unrectified left camera frame."""
    M = np.eye(4)
    M[:3, :3] = np.asarray(R1, np.float64).T
    return M @ np.asarray(T_rect, np.float64)


# --- rotations (quaternions are w, x, y, z) -------------------------------------------------------------------

def quat_from_matrix(R) -> np.ndarray:
    R = np.asarray(R, np.float64)[:3, :3]
    t = np.trace(R)
    if t > 0:
        s = 2.0 * np.sqrt(t + 1.0)
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s])
    else:
        i = int(np.argmax(np.diag(R)))
        if i == 0:
            s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
            q = np.array([(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s])
        elif i == 1:
            s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
            q = np.array([(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s])
        else:
            s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
            q = np.array([(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s])
    q /= vnorm(q)
    return q if q[0] >= 0 else -q


def matrix_from_quat(q) -> np.ndarray:
    w, x, y, z = _unit(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def quat_mul(a, b) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def quat_angle(a, b) -> float:
    """Angle (radians) of the rotation between two unit quaternions."""
    d = abs(float(np.dot(_unit(a), _unit(b))))
    return 2.0 * np.arccos(min(1.0, d))


def slerp(a, b, t: float) -> np.ndarray:
    a, b = _unit(a), _unit(b)
    d = float(np.dot(a, b))
    if d < 0:
        b, d = -b, -d
    if d > 0.9995:
        q = a + t * (b - a)
        return q / vnorm(q)
    th = np.arccos(d)
    return (np.sin((1 - t) * th) * a + np.sin(t * th) * b) / np.sin(th)


def rotation_angle_deg(Ra, Rb) -> float:
    """Angle (degrees) of the relative rotation between two rotation matrices."""
    R = np.asarray(Ra, np.float64)[:3, :3].T @ np.asarray(Rb, np.float64)[:3, :3]
    c = (np.trace(R) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def angle_deg(u, v) -> float:
    return float(np.degrees(np.arccos(np.clip(np.dot(_unit(u), _unit(v)), -1.0, 1.0))))
