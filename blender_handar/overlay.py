"""Debug overlays for tracking results: what a user looks at to see what the tracker found.

:func:`draw_tracking` draws one ``tracking.jsonl`` row on the left camera image it came from: the palm frame's
axes (X red, Y green, Z blue, 4 cm) projected with the left camera's K and distortion, the palm centre, the
fingertips, and each hand's role, posture and state. :func:`draw_hands` draws single-image perception (``handar
detect --debug-dir``); :func:`draw_tracking_debug` a whole stereo pair as the tracker saw it (``handar track
--debug-dir``).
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
        _outlined(img, text, (x, y), colour)
    cv2.putText(img, f"frame {row.get('frame', '?')}", (8, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1,
                cv2.LINE_AA)
    return img


def draw_hands(image_bgr, mask, hands, faces=(), rejected=()):
    """Debug picture: skin mask (any resolution) tinted, hand contours, palm circle (and the finger-search rings), wrist direction,
    fingertips, label; rejected candidate blobs are outlined in red with the reason."""
    from .perception.features import RING, TIP_MIN

    out = _tint(image_bgr.copy(), mask)
    sc = max(1, int(round(out.shape[1] / 640)))
    for (x, y, w, h) in faces:
        cv2.rectangle(out, (x, y), (x + w, y + h), (255, 0, 255), 2 * sc)
        cv2.putText(out, "face", (x, max(12, y - 4)), cv2.FONT_HERSHEY_SIMPLEX, 0.6 * sc, (255, 0, 255), sc)
    for hd, why in rejected:
        cv2.drawContours(out, [hd.contour.reshape(-1, 1, 2)], -1, (0, 0, 255), sc)
        x, y, w, h = hd.bbox
        cv2.putText(out, f"rejected: {why}", (x, y + h + 14 * sc), cv2.FONT_HERSHEY_SIMPLEX, 0.45 * sc, (0, 0, 255), sc)
    for i, hd in enumerate(hands):
        cv2.drawContours(out, [hd.contour.reshape(-1, 1, 2)], -1, (0, 255, 255), 2 * sc)
        c = (int(hd.palm_center[0]), int(hd.palm_center[1]))
        cv2.circle(out, c, int(hd.palm_radius), (255, 128, 0), 2 * sc)
        cv2.circle(out, c, int(hd.palm_radius * RING), (255, 200, 0), 1)
        cv2.circle(out, c, int(hd.palm_radius * TIP_MIN), (200, 200, 200), 1)
        cv2.circle(out, c, 3 * sc, (255, 128, 0), -1)
        e = (int(c[0] + hd.direction[0] * hd.palm_radius * 1.5), int(c[1] + hd.direction[1] * hd.palm_radius * 1.5))
        cv2.arrowedLine(out, c, e, (255, 0, 0), sc)
        for k, t in enumerate(hd.fingertips):
            col = (0, 128, 255) if k == hd.thumb_index else (0, 0, 255)
            cv2.circle(out, (int(t[0]), int(t[1])), 6 * sc, col, -1)
        for v in hd.valleys:
            cv2.circle(out, (int(v[0]), int(v[1])), 4 * sc, (255, 255, 0), -1)
        x, y, w, h = hd.bbox
        label = f"{i}: {hd.posture} {hd.extended_fingers}f {hd.confidence:.2f} {hd.handedness}"
        _outlined(out, label, (x, max(16 * sc, y - 6)), (255, 255, 255), 0.6 * sc, sc, cv2.LINE_8)
    return out


def _outlined(img, text, org, colour, scale: float = 0.5, thickness: int = 1, line=cv2.LINE_AA):
    """``text`` at ``org`` in ``colour`` over a black outline three times as thick (readable on any image)."""
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 3 * thickness, line)
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, colour, thickness, line)


def _tint(img, mask, colour=(0, 255, 0), alpha=0.4):
    """``img`` with the pixels under ``mask`` (any resolution: resized to the image's) blended towards
    ``colour``, in place."""
    if mask is None:
        return img
    h, w = img.shape[:2]
    m = mask if mask.shape[:2] == (h, w) else cv2.resize(mask, (w, h), interpolation=cv2.INTER_NEAREST)
    sel = m > 0
    if sel.any():
        img[sel] = ((1.0 - alpha) * img[sel] + alpha * np.asarray(colour, np.float64)).astype(np.uint8)
    return img


def draw_tracking_debug(left_bgr, right_bgr, row: dict, debug: dict | None, K, D=None,
                        timings: dict | None = None) -> np.ndarray:
    """One stereo pair as the tracker saw it, left view | right view (what ``handar track --debug-dir`` writes).

    Left: the hand mask perception worked on (tinted green: the depth-gated skin mask, or the skin mask of the
    colour-only path), each left-view hand's contour, palm circle, wrist->fingers arrow and fingertips, candidates
    the detector rejected (red, with the reason), and the tracking row on top (palm axes X red / Y green / Z blue,
    roles, postures, states). Right: the right view's mask and the outlines stereo matched against. Header: the
    frame, whether the depth map was fresh, reused or not used (colour only), and the stage times in ms.
    ``debug``: :attr:`Tracker.last_debug` of that pair (None: the tracking row only)."""
    def bgr(img):
        return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if img.ndim == 2 else img.copy()

    left, right = bgr(left_bgr), bgr(right_bgr)
    if debug is not None:
        left = draw_hands(left, debug.get("mask_left"), debug.get("hands_left") or [], (),
                          debug.get("rejected_left") or [])
        _tint(right, debug.get("mask_right"))
        for hd in debug.get("hands_right") or []:
            cv2.drawContours(right, [np.asarray(hd.contour).reshape(-1, 1, 2).astype(np.int32)], -1, (0, 255, 255), 2)
            c = (int(hd.palm_center[0]), int(hd.palm_center[1]))
            cv2.circle(right, c, int(hd.palm_radius), (255, 128, 0), 2)
            cv2.circle(right, c, 3, (255, 128, 0), -1)
    left = draw_tracking(left, row, K, D)
    if right.shape[0] != left.shape[0]:
        right = cv2.resize(right, (int(round(right.shape[1] * left.shape[0] / right.shape[0])), left.shape[0]))
    out = np.hstack([left, right])
    if debug is None:
        mode = "tracking row only"
    elif not debug.get("depth"):
        mode = "colour only (nothing near in depth)"
    else:
        mode = "depth map reused" if debug.get("cached") else "depth map fresh"
    text = f"{mode}"
    if timings:
        text += "  " + "  ".join(f"{k} {float(timings[k]):.1f}" for k in ("segment", "features", "stereo", "pose",
                                                                          "filter", "total") if k in timings) + " ms"
    _outlined(out, text, (8, out.shape[0] - 10), (255, 255, 255))
    cv2.putText(out, "right view", (left.shape[1] + 8, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1,
                cv2.LINE_AA)
    return out
