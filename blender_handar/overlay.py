"""Debug overlays for tracking results: what a user looks at to see what the tracker found.

:func:`draw_tracking` draws one ``tracking.jsonl`` row on the left camera image it came from: the palm frame's
axes (X red, Y green, Z blue, 4 cm) projected with the left camera's K and distortion, the palm centre, the
fingertips, and each hand's role, posture and state.
"""

from __future__ import annotations

import cv2
import numpy as np

ROLE_COLOURS = {"anchor": (60, 200, 60), "pointer": (40, 160, 255)}
AXIS_LENGTH_M = 0.04


def _project(points_m, K, D):
    pts = np.asarray(points_m, np.float64).reshape(-1, 1, 3)
    if not len(pts) or np.any(pts[:, 0, 2] <= 1e-6):
        return None
    uv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), np.asarray(K, np.float64),
                              None if D is None else np.asarray(D, np.float64))
    return uv.reshape(-1, 2)


def draw_tracking(left_bgr: np.ndarray, row: dict, K, D=None) -> np.ndarray:
    """A copy of ``left_bgr`` (BGR or grey) with the hands of one tracking row drawn on it."""
    img = cv2.cvtColor(left_bgr, cv2.COLOR_GRAY2BGR) if left_bgr.ndim == 2 else left_bgr.copy()
    for hand in row.get("hands", []):
        colour = ROLE_COLOURS.get(hand.get("role"), (200, 200, 200))
        pose = hand.get("camera_from_palm")
        label_at = hand.get("palm_center_px") or [10, 20]
        if pose is not None:
            T = np.asarray(pose, float)
            o = T[:3, 3]
            ends = [o + AXIS_LENGTH_M * T[:3, k] for k in range(3)]
            uv = _project([o, *ends], K, D)
            if uv is not None and np.all(np.isfinite(uv)):
                p0 = tuple(int(round(v)) for v in uv[0])
                for k, c in enumerate(((0, 0, 255), (0, 200, 0), (255, 80, 0))):
                    cv2.line(img, p0, tuple(int(round(v)) for v in uv[k + 1]), c, 2, cv2.LINE_AA)
                label_at = uv[0]
        tips = _project(hand.get("fingertips_m") or [], K, D)
        if tips is not None:
            for u, v in tips:
                if np.isfinite(u) and np.isfinite(v):
                    cv2.circle(img, (int(round(u)), int(round(v))), 4, colour, -1, cv2.LINE_AA)
        text = f"{hand.get('role', '?')} {hand.get('posture', '?')} {hand.get('extended_fingers', '?')}"
        if hand.get("state") != "tracking":
            text += f" ({hand.get('state')})"
        x, y = int(label_at[0]) + 8, int(label_at[1]) - 8
        cv2.putText(img, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(img, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1, cv2.LINE_AA)
    cv2.putText(img, f"frame {row.get('frame', '?')}", (8, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1,
                cv2.LINE_AA)
    return img
