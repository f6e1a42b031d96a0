"""One Euro filter (position and quaternion) and posture hysteresis."""

import numpy as np

from blender_handar.filters import (OneEuroFilter, OneEuroParams, OneEuroQuaternion, PoseFilter,
                                    PostureHysteresis)
from blender_handar.pose import matrix_from_quat, quat_angle, quat_from_matrix, quat_mul


def test_one_euro_reduces_jitter_at_rest():
    rng = np.random.default_rng(0)
    f = OneEuroFilter(OneEuroParams(min_cutoff=0.5, beta=8.0, d_cutoff=1.0))
    x0 = np.array([0.02, -0.01, 0.5])
    raw = x0 + rng.normal(0, 0.002, (300, 3))   # 2 mm noise per axis at 30 fps
    out = np.array([f(x, i / 30.0) for i, x in enumerate(raw)])
    raw_rms = np.sqrt(np.mean(np.sum((raw[60:] - x0) ** 2, axis=1)))
    out_rms = np.sqrt(np.mean(np.sum((out[60:] - x0) ** 2, axis=1)))
    assert out_rms < raw_rms / 3


def test_one_euro_follows_motion_with_less_lag_than_a_fixed_low_pass():
    t = np.arange(120) / 30.0
    x = np.column_stack([0.3 * t, np.zeros_like(t), np.full_like(t, 0.5)])   # 0.3 m/s ramp
    fast = OneEuroFilter(min_cutoff=0.5, beta=8.0)
    slow = OneEuroFilter(min_cutoff=0.5, beta=0.0)                           # beta 0: plain low-pass
    lag_fast = x[-1, 0] - [fast(p, s) for p, s in zip(x, t)][-1][0]
    lag_slow = x[-1, 0] - [slow(p, s) for p, s in zip(x, t)][-1][0]
    assert 0 <= lag_fast < lag_slow / 3
    assert lag_fast < 0.01                                                   # < 1 cm behind at 0.3 m/s


def test_quaternion_filter_smooths_and_ignores_the_sign():
    rng = np.random.default_rng(1)
    q0 = np.array([0.9, 0.1, -0.3, 0.2]); q0 /= np.linalg.norm(q0)
    f = OneEuroQuaternion(min_cutoff=0.5, beta=1.0)
    raw_err, out_err = [], []
    for i in range(300):
        w = rng.normal(0, np.radians(1.0), 3)                                # ~1.7 deg noise
        dq = np.concatenate([[1.0], 0.5 * w]); dq /= np.linalg.norm(dq)
        q = quat_mul(q0, dq) * (-1 if i % 2 else 1)                           # sign flips every frame
        out = f(q, i / 30.0)
        if i >= 60:
            raw_err.append(quat_angle(q, q0))
            out_err.append(quat_angle(out, q0))
    assert np.sqrt(np.mean(np.square(out_err))) < np.sqrt(np.mean(np.square(raw_err))) / 2.5


def test_pose_filter_keeps_a_rigid_pose():
    f = PoseFilter()
    T = np.eye(4)
    T[:3, :3] = matrix_from_quat([0.8, 0.2, 0.1, -0.4])
    T[:3, 3] = [0.1, 0.0, 0.4]
    for i in range(5):
        out = f(T, i / 30)
    assert np.allclose(out, T, atol=1e-9)
    assert np.allclose(out[:3, :3].T @ out[:3, :3], np.eye(3), atol=1e-12)
    assert quat_from_matrix(out[:3, :3]).shape == (4,)


def test_posture_hysteresis_needs_consecutive_frames():
    h = PostureHysteresis(enter_frames=3, enter_confidence=0.5, stay_confidence=0.3)
    seq = ["open"] * 4 + ["grab"] * 2 + ["open"] + ["grab"] * 2 + ["grab"] + ["open"] * 2
    out = [h.update(p, 0.9) for p in seq]
    assert out == ["open"] * 4 + ["open"] * 2 + ["open"] + ["open"] * 2 + ["grab"] + ["grab"] * 2
    # weak observations of another posture never switch
    h.reset()
    h.update("point", 0.9)
    assert [h.update("grab", 0.4) for _ in range(10)][-1] == "point"


def test_speed_floor_keeps_a_still_rotation_smoother_and_still_follows_a_turn():
    # measurement noise of a still hand reads as a small angular speed that opens the One Euro cutoff; below
    # speed_floor the cutoff stays at min_cutoff
    def run(floor, rates):
        rng = np.random.default_rng(1)  # the same noise for both settings
        f = OneEuroQuaternion(OneEuroParams(min_cutoff=0.25, beta=6.0, d_cutoff=0.5, speed_floor=floor))
        out, truth = [], []
        for i, w in enumerate(rates):
            ang = np.radians(w) * i / 30.0
            q_true = np.array([np.cos(ang / 2), 0.0, 0.0, np.sin(ang / 2)])
            noise = np.radians(1.5) * rng.normal(size=3) / 2
            q = quat_mul(q_true, np.array([1.0, *noise]) / np.linalg.norm([1.0, *noise]))
            out.append(f(q, i / 30.0))
            truth.append(q_true)
        return np.degrees([quat_angle(a, b) for a, b in zip(out[60:], truth[60:])])

    still = np.zeros(600)
    assert np.sqrt(np.mean(run(0.12, still) ** 2)) < 0.85 * np.sqrt(np.mean(run(0.0, still) ** 2))
    turn = np.full(240, 90.0)                                    # a 90 deg/s turn is followed
    assert np.median(run(0.12, turn)) < 5.0


def test_prediction_takes_back_the_lag_of_a_moving_pose_and_leaves_a_still_one_alone():
    from blender_handar.filters import PoseFilterParams

    def run(lead, speed_mps, turn_dps, n=90):
        f = PoseFilter(PoseFilterParams(predict_s=lead))
        err_p, err_r = [], []
        for i in range(n):
            t = i / 30.0
            ang = np.radians(turn_dps) * t
            T = np.eye(4)
            T[:3, :3] = matrix_from_quat(np.array([np.cos(ang / 2), 0.0, np.sin(ang / 2), 0.0]))
            T[:3, 3] = [speed_mps * t, 0.0, 0.4]
            out = f(T, t)
            if i >= 30:
                err_p.append(np.linalg.norm(out[:3, 3] - T[:3, 3]))
                err_r.append(quat_angle(quat_from_matrix(out[:3, :3]), quat_from_matrix(T[:3, :3])))
        return np.mean(err_p), np.degrees(np.mean(err_r))

    # a steady hand motion as in the synthetic demos (5 cm/s, 20 deg/s): 1.8 mm / 2.0 deg behind without prediction
    p0, r0 = run(0.0, 0.05, 20.0)
    p1, r1 = run(0.02, 0.05, 20.0)
    assert p1 < 0.5 * p0 and r1 < 0.9 * r0
    assert max(run(0.02, 0.0, 0.0)) < 1e-9                 # a still pose: nothing to extrapolate


def test_warm_up_does_not_stay_stuck_on_a_first_outlier():
    """A still hand whose first measurement is 10 mm off: without warm-up the slow filter is still ~6 mm off after
    half a second; with it the output is the running mean, about 1/n of the outlier off, then One Euro as usual."""
    rng = np.random.default_rng(3)
    x0 = np.array([0.0, 0.0, 0.5])
    raw = x0 + rng.normal(0, 0.0005, (60, 3))
    raw[0] += [0.01, 0.0, 0.0]
    t = np.arange(60) / 30.0
    cold = OneEuroFilter(min_cutoff=0.3, beta=0.0)
    warm = OneEuroFilter(min_cutoff=0.3, beta=0.0, warmup=10)
    out_cold = np.array([cold(x, s) for x, s in zip(raw, t)])
    out_warm = np.array([warm(x, s) for x, s in zip(raw, t)])
    assert np.allclose(out_warm[9], raw[:10].mean(0), atol=1e-12)        # the running mean during warm-up
    assert abs(out_cold[15, 0]) > 0.004 and abs(out_warm[15, 0]) < 0.0015
    q_cold, q_warm = OneEuroQuaternion(min_cutoff=0.2, beta=0.0), OneEuroQuaternion(min_cutoff=0.2, beta=0.0,
                                                                                  warmup=10)
    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    first = np.array([np.cos(np.radians(5)), np.sin(np.radians(5)), 0.0, 0.0])   # 10 deg off
    for i in range(16):
        q = first if i == 0 else q0
        a, b = q_cold(q, i / 30.0), q_warm(q, i / 30.0)
    assert np.degrees(quat_angle(a, q0)) > 4.0 and np.degrees(quat_angle(b, q0)) < 1.0


def test_pose_filter_uses_the_rest_parameters_when_told_the_hand_is_still():
    rng = np.random.default_rng(4)
    T0 = np.eye(4)
    T0[:3, 3] = [0.0, 0.0, 0.4]
    outs = {}
    for still in (False, True):
        f = PoseFilter()
        P = []
        for i in range(90):
            T = T0.copy()
            T[:3, 3] += rng.normal(0, 0.002, 3)
            P.append(f(T, i / 30.0, still=still)[:3, 3])
        P = np.array(P[30:])
        outs[still] = np.sqrt(np.mean(np.sum((P - P.mean(0)) ** 2, axis=1)))
    assert outs[True] < 0.5 * outs[False]
