"""Hand posture presets as joint angles, and smooth transitions between them (no bpy; plain numpy).

A posture is a vector of 20 angles in degrees (:data:`ANGLE_NAMES`): for each long finger (index, middle, ring,
little) ``mcp`` flexion, ``pip`` flexion, ``dip`` flexion and ``abd`` abduction (positive towards the thumb side);
for the thumb ``spread`` (angle of the metacarpal in the palm plane away from the palm's long axis, towards the
thumb side), ``lift`` (palmar abduction: angle of the metacarpal out of the palm plane, towards the palm front),
``mcp`` and ``ip`` flexion. Flexion bends a finger towards the palm's front (+Z of the palm frame).

Posture names used in ground truth (the contract of issue 3): ``open`` (with ``open_style`` "spread" or "together"),
``point``, ``grab``, ``two``, ``three``, ``four``, ``thumb``, ``relaxed``. Internally the two open variants are
the keys ``open_spread`` and ``open_together``.
"""

from __future__ import annotations

import numpy as np

FINGERS = ("thumb", "index", "middle", "ring", "little")
LONG_FINGERS = FINGERS[1:]
ANGLE_NAMES = tuple(f"{f}_{j}" for f in LONG_FINGERS for j in ("mcp", "pip", "dip", "abd")) + (
    "thumb_spread", "thumb_lift", "thumb_mcp", "thumb_ip")

_EXT = (0.0, 4.0, 2.0)          # an extended long finger: mcp, pip, dip flexion
_CURL = (82.0, 100.0, 62.0)     # a finger curled into a fist
_HALF = (28.0, 38.0, 20.0)      # relaxed, half curled


def _pose(index, middle, ring, little, thumb, abd=(8.0, 1.0, -6.0, -14.0)):
    out = []
    for flex, a in zip((index, middle, ring, little), abd):
        out += [*flex, a]
    return np.array(out + list(thumb), np.float64)


# thumb: spread, lift, mcp, ip
_THUMB_OUT = (52.0, 22.0, 4.0, 6.0)
_THUMB_TOGETHER = (24.0, 12.0, 6.0, 6.0)
_THUMB_TUCK = (-4.0, 42.0, 22.0, 18.0)       # folded over the curled fingers
_THUMB_ACROSS = (-6.0, 40.0, 42.0, 28.0)     # folded across the palm (for "four")
_THUMB_UP = (48.0, 36.0, 0.0, 0.0)

POSTURES: dict[str, np.ndarray] = {
    "open_spread": _pose(_EXT, _EXT, _EXT, _EXT, _THUMB_OUT, abd=(9.0, 1.0, -7.0, -16.0)),
    "open_together": _pose(_EXT, _EXT, _EXT, _EXT, _THUMB_TOGETHER, abd=(-3.0, 0.0, 3.0, 6.0)),
    "point": _pose(_EXT, _CURL, _CURL, _CURL, _THUMB_TUCK, abd=(3.0, 0.0, -2.0, -4.0)),
    "grab": _pose(_CURL, _CURL, _CURL, _CURL, _THUMB_TUCK, abd=(0.0, 0.0, -2.0, -4.0)),
    "two": _pose(_EXT, _EXT, _CURL, _CURL, _THUMB_TUCK, abd=(9.0, -3.0, -2.0, -4.0)),
    "three": _pose(_EXT, _EXT, _EXT, _CURL, _THUMB_TUCK, abd=(8.0, 1.0, -6.0, -4.0)),
    "four": _pose(_EXT, _EXT, _EXT, _EXT, _THUMB_ACROSS, abd=(7.0, 1.0, -5.0, -12.0)),
    "thumb": _pose(_CURL, _CURL, _CURL, _CURL, _THUMB_UP, abd=(0.0, 0.0, -2.0, -4.0)),
    "relaxed": _pose(_HALF, (32.0, 42.0, 22.0), (36.0, 46.0, 24.0), (40.0, 48.0, 26.0), (34.0, 26.0, 14.0, 16.0),
                     abd=(4.0, 0.0, -4.0, -9.0)),
}
"""Preset joint angles (degrees) by internal key."""

POSTURE_KEYS = tuple(POSTURES)
GT_NAMES = {"open_spread": "open", "open_together": "open"}
EXTENDED = {
    "open_spread": (1, 1, 1, 1, 1), "open_together": (1, 1, 1, 1, 1), "point": (0, 1, 0, 0, 0),
    "grab": (0, 0, 0, 0, 0), "two": (0, 1, 1, 0, 0), "three": (0, 1, 1, 1, 0), "four": (0, 1, 1, 1, 1),
    "thumb": (1, 0, 0, 0, 0), "relaxed": (0, 0, 0, 0, 0),
}
"""Which fingers (thumb first) each preset extends, by design."""


def gt_name(key: str) -> str:
    """Posture name as written in ground truth (``open_spread`` -> ``open``)."""
    return GT_NAMES.get(key, key)


def open_style(key: str) -> str | None:
    return {"open_spread": "spread", "open_together": "together"}.get(key)


def angles(key: str) -> np.ndarray:
    try:
        return POSTURES[key].copy()
    except KeyError:
        raise ValueError(f"unknown posture {key!r}; known: {', '.join(POSTURE_KEYS)}") from None


def smoothstep(t: float) -> float:
    t = min(max(float(t), 0.0), 1.0)
    return t * t * (3.0 - 2.0 * t)


def blend(key_a: str, key_b: str, t: float) -> np.ndarray:
    """Joint angles part-way from posture ``key_a`` to ``key_b`` (t in [0, 1], eased with smoothstep)."""
    s = smoothstep(t)
    return (1.0 - s) * POSTURES[key_a] + s * POSTURES[key_b]


def extended_from_angles(a: np.ndarray) -> tuple[int, ...]:
    """Per finger (thumb first) 1 if extended. A long finger is extended when its total flexion is under 75°; the
    thumb when its joints are nearly straight and it stands away from the palm."""
    a = np.asarray(a, np.float64)
    out = []
    th_spread, th_lift, th_mcp, th_ip = a[16:20]
    out.append(int(th_mcp + th_ip < 30.0 and th_spread > 20.0))
    for i in range(4):
        mcp, pip, dip, _ = a[4 * i: 4 * i + 4]
        out.append(int(mcp + pip + dip < 75.0))
    return tuple(out)


class PostureTrack:
    """A posture timeline: a list of (frame, key) keys; between consecutive keys the angles blend over
    ``transition`` frames that end at the later key's frame; before that the earlier posture holds."""

    def __init__(self, keys: list[tuple[int, str]], transition: int = 8):
        if not keys:
            raise ValueError("a posture track needs at least one key")
        for _, k in keys:
            angles(k)
        self.keys = sorted(keys)
        self.transition = max(int(transition), 1)

    def at(self, frame: int) -> dict:
        """{"angles", "key" (dominant posture), "from", "to", "blend", "transition"} at ``frame``."""
        keys = self.keys
        if frame <= keys[0][0]:
            k = keys[0][1]
            return {"angles": angles(k), "key": k, "from": k, "to": k, "blend": 1.0, "transition": False}
        for (f0, k0), (f1, k1) in zip(keys, keys[1:]):
            if frame < f1:
                start = f1 - self.transition
                if frame <= start or k0 == k1:
                    return {"angles": angles(k0), "key": k0, "from": k0, "to": k0, "blend": 1.0,
                            "transition": False}
                t = (frame - start) / float(f1 - start)
                s = smoothstep(t)
                return {"angles": blend(k0, k1, t), "key": k1 if s >= 0.5 else k0, "from": k0, "to": k1,
                        "blend": round(s, 4), "transition": True}
        k = keys[-1][1]
        return {"angles": angles(k), "key": k, "from": k, "to": k, "blend": 1.0, "transition": False}
