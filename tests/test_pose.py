"""Palm frame and rotation helpers on exact geometry."""

import numpy as np
import pytest

from blender_handar import pose


def _rand_rot(rng):
    q = rng.normal(size=4)
    return pose.matrix_from_quat(q / np.linalg.norm(q))


def test_palm_frame_axes_follow_definition():
    o = np.array([0.01, -0.02, 0.5])
    n = np.array([0.0, 0.0, -1.0])              # out of the palm, towards the camera
    y_hint = np.array([0.1, -1.0, 0.3])          # roughly up in the image, not orthogonal to n
    T = pose.palm_frame(o, n, y_hint)
    R = T[:3, :3]
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(R), 1.0)
    assert np.allclose(T[:3, 2], n)
    assert np.allclose(T[:3, 0], np.cross(T[:3, 1], T[:3, 2]))   # +X = Y x Z
    assert np.allclose(T[:3, 3], o)
    assert T[1, 1] < -0.9 and abs(T[2, 1]) < 1e-12                # Y: the hint made orthogonal to Z


def test_orient_normal_faces_camera_or_away():
    o = np.array([0.0, 0.0, 0.5])
    assert pose.orient_normal([0, 0, 1], o, palm_faces_camera=True)[2] == -1
    assert pose.orient_normal([0, 0, -1], o, palm_faces_camera=True)[2] == -1
    assert pose.orient_normal([0, 0, -1], o, palm_faces_camera=False)[2] == 1


def test_ransac_plane_rejects_outliers():
    rng = np.random.default_rng(3)
    n_true = np.array([0.2, -0.3, -0.93])
    n_true /= np.linalg.norm(n_true)
    u = np.cross(n_true, [1, 0, 0]); u /= np.linalg.norm(u)
    v = np.cross(n_true, u)
    pts = np.array([0, 0, 0.5]) + rng.uniform(-0.04, 0.04, (200, 1)) * u + rng.uniform(-0.04, 0.04, (200, 1)) * v
    pts += rng.normal(0, 0.0003, pts.shape)
    pts[:40] += rng.uniform(-0.05, 0.05, (40, 3))                 # 20 % gross outliers
    c, n, inl = pose.ransac_plane(pts, threshold=0.002)
    assert pose.angle_deg(n, n_true) < 1.0 or pose.angle_deg(-n, n_true) < 1.0
    assert inl[40:].mean() > 0.95 and inl[:40].mean() < 0.3


def test_quaternion_round_trip_and_slerp():
    rng = np.random.default_rng(0)
    for _ in range(50):
        R = _rand_rot(rng)
        assert np.allclose(pose.matrix_from_quat(pose.quat_from_matrix(R)), R, atol=1e-10)
    a, b = pose.quat_from_matrix(_rand_rot(rng)), pose.quat_from_matrix(_rand_rot(rng))
    mid = pose.slerp(a, b, 0.5)
    assert abs(pose.quat_angle(a, mid) - pose.quat_angle(mid, b)) < 1e-9
    assert pose.quat_angle(a, -a) < 1e-7  # q and -q: the same rotation


def test_unrectify_pose_undoes_R1():
    rng = np.random.default_rng(1)
    R1 = _rand_rot(rng)
    T_left = np.eye(4)
    T_left[:3, :3] = _rand_rot(rng)
    T_left[:3, 3] = [0.05, -0.02, 0.4]
    T_rect = np.eye(4)
    T_rect[:3, :3] = R1
    T_rect = T_rect @ T_left                                    # x_rect = R1 x_left
    assert np.allclose(pose.unrectify_pose(T_rect, R1), T_left)
    p = rng.normal(size=(5, 3))
    assert np.allclose(pose.unrectify_points(p @ R1.T, R1), p)


def test_ray_plane():
    X = pose.ray_plane([0.1, 0.0, 1.0], [0, 0, 0.5], [0, 0, 1])
    assert np.allclose(X, [0.05, 0, 0.5])
    assert pose.ray_plane([0, 0, 1.0], [0, 0, -0.5], [0, 0, 1]) is None   # behind the camera
    with pytest.raises(ValueError):
        pose.palm_frame([0, 0, 1], [0, 0, 0], [0, 1, 0])
