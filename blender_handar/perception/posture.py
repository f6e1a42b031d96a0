"""Posture rules: explainable mapping from the finger analysis to open / point / grab / other with a confidence.

    0 extended fingers            -> grab  (a fist)
    1 extended finger, not thumb  -> point (the index alone; a lone thumb is "other")
    4 or 5 extended fingers       -> open  (spread or held together: the registration posture)
    anything else                 -> other

The confidence falls when a measurement is near a decision threshold of :mod:`.features` (a finger barely long
enough, a fist with a protrusion nearly long enough to be a finger, a finger block barely wide enough).
"""

from __future__ import annotations

import math

from .features import FINGER_LEN, TIP_MIN, Hand

POSTURES = ("open", "point", "grab", "other")


def classify(hand: Hand) -> tuple[str, float]:
    """(posture, confidence in 0..1) from ``hand.extended_fingers``, the thumb and the finger measurements."""
    n = int(hand.extended_fingers)
    fingers = hand.details.get("fingers", [])
    if n == 0:
        posture = "grab"
    elif n == 1 and not (hand.thumb_index == 0 and hand.fingertip_names[:1] == ["thumb"]):
        posture = "point"
    elif n >= 4:
        posture = "open"
    else:
        posture = "other"
    conf = 0.95
    # margins (palm radii) by which each counted finger clears the length and reach thresholds
    for f in fingers:
        _, dtip, length = f[0], f[1], f[2]
        m = min(length - FINGER_LEN, dtip - TIP_MIN)
        conf *= 0.65 + 0.35 * (1.0 - math.exp(-max(0.0, m) / 0.3))
    if posture == "grab":
        # the longest protrusion that did not count as a finger: the nearer to FINGER_LEN, the less sure
        prot = [p[0] for p in hand.details.get("protrusions", [])]
        if prot:
            gap = FINGER_LEN - max(prot)
            conf *= 0.6 + 0.4 * (1.0 - math.exp(-max(0.0, gap) / 0.15))
        if hand.details.get("area_ratio", 2.0) > 2.6:
            conf *= 0.7  # not compact: possibly fingers hidden in a blob
    score = hand.score or 1.0
    return posture, float(max(0.05, min(0.99, conf * (0.5 + 0.5 * min(1.0, score)))))


def apply(hand: Hand) -> Hand:
    """Set ``hand.posture`` and ``hand.confidence`` from :func:`classify`; returns the hand."""
    hand.posture, hand.confidence = classify(hand)
    return hand
