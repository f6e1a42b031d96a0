"""Temporal filters for the tracker: the One Euro filter (Casiez, Roussel, Vogel, CHI 2012) on positions and on
rotations (quaternions, by slerp with the adaptive smoothing factor), and posture hysteresis. Pure numpy.

One Euro: a first-order low-pass whose cutoff rises with speed, ``fc = min_cutoff + beta * |dx/dt|`` (the speed
itself low-passed at ``d_cutoff``), so a still hand is heavily smoothed (no jitter) and a moving one lightly
(little lag). ``min_cutoff`` (Hz) sets the jitter at rest, ``beta`` (s/m, or s/rad for rotation) the lag when
moving. Defaults were chosen on the synthetic ``static`` and ``demo`` sessions (``tools/bench_tracking.py``,
tables in the README (Stereo 3D hand tracking)).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .pose import quat_mul, slerp, vnorm


def _alpha(cutoff: float, dt: float) -> float:
    tau = 1.0 / (2.0 * math.pi * cutoff)
    return 1.0 / (1.0 + tau / dt)


@dataclasses.dataclass
class OneEuroParams:
    min_cutoff: float = 1.0   # Hz
    beta: float = 0.5         # per unit of speed (s/m for positions, s/rad for rotations)
    d_cutoff: float = 1.0     # Hz, for the speed estimate
    speed_floor: float = 0.0  # speed (units/s) below which the cutoff stays at min_cutoff: the measurement noise
    #                           of a still hand reads as a small speed that would otherwise open the filter
    warmup: int = 0           # for the first ``warmup`` samples the smoothing factor is at least 1/n (n = samples
    #                           so far): the output is then no further from the running mean than the One Euro
    #                           step, so it does not stay stuck near the first (noisy) measurement for seconds


def _warm(a: float, f) -> float:
    """The smoothing factor ``a`` of filter ``f`` raised to 1/n during its warm-up (``f.n`` counts the samples)."""
    f.n += 1
    return max(a, 1.0 / f.n) if f.n <= f.p.warmup else a


class OneEuroFilter:
    """One Euro filter on a vector (any shape); ``__call__(x, t) -> filtered x``."""

    def __init__(self, params: OneEuroParams | None = None, **kw):
        self.p = params or OneEuroParams(**kw)
        self.reset()

    def reset(self):
        self.x = None
        self.dx = None
        self.t = None
        self.n = 0

    def __call__(self, x, t: float):
        x = np.asarray(x, np.float64)
        if self.x is None:
            self.x, self.dx, self.t, self.n = x.copy(), np.zeros_like(x), float(t), 1
            return self.x.copy()
        dt = float(t) - self.t
        if dt <= 0:
            dt = 1e-3  # repeated or out-of-order timestamps: treat as a tiny step
        self.t = float(t)
        dx = (x - self.x) / dt
        a_d = _alpha(self.p.d_cutoff, dt)
        self.dx = a_d * dx + (1 - a_d) * self.dx
        speed = max(0.0, float(vnorm(self.dx)) - self.p.speed_floor)
        a = _warm(_alpha(self.p.min_cutoff + self.p.beta * speed, dt), self)
        self.x = a * x + (1 - a) * self.x
        return self.x.copy()


class OneEuroQuaternion:
    """One Euro filter on a unit quaternion (w, x, y, z). The speed is the norm of the low-passed angular velocity
    VECTOR (rad/s, from the relative rotation between consecutive inputs), so noise at rest averages out as it does
    for positions; the update is ``slerp(previous, new, alpha)``; q and -q are the same rotation."""

    def __init__(self, params: OneEuroParams | None = None, **kw):
        self.p = params or OneEuroParams(**kw)
        self.reset()

    def reset(self):
        self.q = None
        self.raw = None
        self.w = np.zeros(3)
        self.t = None
        self.n = 0

    def __call__(self, q, t: float):
        q = np.asarray(q, np.float64)
        q = q / vnorm(q)
        if self.q is None:
            self.q, self.raw, self.t, self.n = q.copy(), q.copy(), float(t), 1
            return self.q.copy()
        if np.dot(q, self.q) < 0:
            q = -q
        dt = float(t) - self.t
        if dt <= 0:
            dt = 1e-3
        self.t = float(t)
        rel = quat_mul(np.array([self.raw[0], -self.raw[1], -self.raw[2], -self.raw[3]]), q)  # raw^-1 * q
        if rel[0] < 0:
            rel = -rel
        sin_half = float(vnorm(rel[1:]))
        angle = 2.0 * math.atan2(sin_half, rel[0])
        w = (rel[1:] / sin_half * angle / dt) if sin_half > 1e-12 else np.zeros(3)
        self.raw = q
        a_d = _alpha(self.p.d_cutoff, dt)
        self.w = a_d * w + (1 - a_d) * self.w
        a = _warm(_alpha(self.p.min_cutoff + self.p.beta * max(0.0, float(vnorm(self.w)) - self.p.speed_floor), dt),
                  self)
        self.q = slerp(self.q, q, a)
        return self.q.copy()


@dataclasses.dataclass
class PoseFilterParams:
    # chosen on the synthetic sessions (tools/bench_tracking.py, the README (Stereo 3D hand tracking)): on `static` they leave
    # ~0.2 mm / 0.2 deg RMS jitter (unfiltered ~0.9 mm / 1 deg), on `demo` they add ~50 ms of lag and keep the
    # rotation error within 1 deg of the unfiltered one; position opens up fast with speed (high beta), rotation
    # is held more firmly at rest (lower min_cutoff) because its per-frame noise is what shows on the palm
    # warm-up 10 samples (a third of a second at 30 fps): over the 19 evaluation sessions the filtered rotation
    # jitter on the statics 0.73 -> 0.69 deg RMS and the palm centre error 11.10 -> 11.05 mm mean, lag unchanged;
    # 5 and 60 give the same (the One Euro factor exceeds 1/n after a few samples)
    position: OneEuroParams = dataclasses.field(default_factory=lambda: OneEuroParams(0.3, 40.0, 0.5, warmup=10))
    rotation: OneEuroParams = dataclasses.field(default_factory=lambda: OneEuroParams(0.2, 4.0, 0.5, warmup=10))
    # prediction (0: off): the filtered pose moved ahead by this many seconds along the filters' own low-passed
    # velocities (position: dx; rotation: the angular velocity vector), to take back part of the lag the low-pass
    # adds on a moving hand; the velocities' part below each filter's speed_floor is not extrapolated (a still
    # hand's noise)
    predict_s: float = 0.0
    # rest (None: off): the parameters used while the caller says the hand is still by image evidence (the
    # tracker: its fingertips have stayed within 0.05 palm radii in the picture). The pose measured from a
    # still hand is not still: the far end jumps between two fingertips of equal height, the palm plane between
    # outlines a pixel apart, by a few mm and degrees from frame to frame, and One Euro reads those jumps as
    # speed and opens up. Image stillness does not: a hand that starts to move leaves rest within a few pixels.
    # Chosen on the 19 evaluation sessions (tools/bench_tracking.py) with the tracker's rest test (fingertips within
    # 0.05 palm radii, radius within 3 %): static jitter 0.87 / 0.69 -> 0.60 / 0.56 mm / deg mean, sessions meeting
    # both targets 1 -> 6 of 10; the held-out 4 s statics (render_eval_sessions.py --set long) 1.95 / 3.21 / 0.31 ->
    # 1.01 / 2.28 / 0.05 mm; moving sessions: lag 33 -> 36 ms, rotation medians +0.0-0.14 deg. Without speed term
    # for position (beta 0: the jumps are not motion); rotation keeps a little (beta 2), a tilt moves the
    # fingertips by less than the rest test sees.
    rest_position: OneEuroParams | None = dataclasses.field(
        default_factory=lambda: OneEuroParams(0.05, 0.0, 0.5, warmup=10))
    rest_rotation: OneEuroParams | None = dataclasses.field(
        default_factory=lambda: OneEuroParams(0.05, 2.0, 0.5, warmup=10))


class PoseFilter:
    """One Euro on a 4x4 rigid pose: position and rotation filtered separately."""

    def __init__(self, params: PoseFilterParams | None = None):
        self.params = params or PoseFilterParams()
        self.pos = OneEuroFilter(self.params.position)
        self.rot = OneEuroQuaternion(self.params.rotation)

    def reset(self):
        self.pos.reset()
        self.rot.reset()

    def __call__(self, T, t: float, still: bool = False) -> np.ndarray:
        from .pose import matrix_from_quat, quat_from_matrix

        T = np.asarray(T, np.float64)
        out = np.eye(4)
        pr = self.params
        self.pos.p = pr.rest_position if still and pr.rest_position is not None else pr.position
        self.rot.p = pr.rest_rotation if still and pr.rest_rotation is not None else pr.rotation
        out[:3, 3] = self.pos(T[:3, 3], t)
        q = self.rot(quat_from_matrix(T[:3, :3]), t)
        lead = float(self.params.predict_s)
        if lead > 0:
            out[:3, 3] += lead * _beyond(self.pos.dx, self.pos.p.speed_floor)
            q = quat_mul(q, _rotvec_quat(lead * _beyond(self.rot.w, self.rot.p.speed_floor)))
        out[:3, :3] = matrix_from_quat(q)
        return out


def _beyond(v, floor: float) -> np.ndarray:
    """The vector ``v`` shortened by ``floor`` (zero when shorter)."""
    n = float(vnorm(v))
    return np.zeros_like(v) if n <= floor or n == 0.0 else v * ((n - floor) / n)


def _rotvec_quat(r) -> np.ndarray:
    """The unit quaternion (w, x, y, z) of the rotation vector ``r`` (rad)."""
    a = float(vnorm(r))
    if a < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.concatenate([[math.cos(0.5 * a)], np.asarray(r, np.float64) / a * math.sin(0.5 * a)])


class PostureHysteresis:
    """Debounced posture: a new posture replaces the current one only after it was seen in ``enter_frames``
    consecutive frames with confidence >= ``enter_confidence``; the current posture stays while it is seen with
    confidence >= ``stay_confidence`` (a lower threshold: enter/leave hysteresis). The first observation is taken
    at once (no delay when a hand appears)."""

    def __init__(self, enter_frames: int = 3, enter_confidence: float = 0.5, stay_confidence: float = 0.3):
        self.enter_frames = int(enter_frames)
        self.enter_confidence = float(enter_confidence)
        self.stay_confidence = float(stay_confidence)
        self.reset()

    def reset(self):
        self.state = None
        self.candidate = None
        self.count = 0

    def update(self, posture: str, confidence: float = 1.0) -> str:
        if self.state is None:
            self.state = posture
            return self.state
        if posture == self.state:
            if confidence >= self.stay_confidence:
                self.candidate, self.count = None, 0
            return self.state
        if confidence < self.enter_confidence:
            return self.state  # a weak observation of another posture neither switches nor counts
        if posture == self.candidate:
            self.count += 1
        else:
            self.candidate, self.count = posture, 1
        if self.count >= self.enter_frames:
            self.state, self.candidate, self.count = posture, None, 0
        return self.state


__all__ = ["OneEuroParams", "OneEuroFilter", "OneEuroQuaternion", "PoseFilterParams", "PoseFilter",
           "PostureHysteresis", "quat_mul"]
