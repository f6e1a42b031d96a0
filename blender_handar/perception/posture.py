"""Posture rules: explainable mapping from the finger analysis to open / point / grab / other with a confidence."""

from __future__ import annotations

import math

from .features import TIP_MIN, Hand

POSTURES = ("open", "point", "grab", "other")


def classify(hand: Hand) -> tuple[str, float]:
    """Rules: 0 fingers -> grab (fist); exactly one finger that is not the thumb -> point; 4 or 5 -> open;
    anything else -> other. Confidence falls when a finger's length or width is near a decision threshold."""
    n = hand.extended_fingers
    fingers = hand.details.get("fingers", [])
    if n == 0:
        posture = "grab"
    elif n == 1 and not (hand.thumb_index == 0 and hand.fingertip_names[:1] == ["thumb"]):
        posture = "point"
    elif n >= 4:
        posture = "open"
    else:
        posture = "other"
    # margins: how clearly each finger is beyond the tip threshold (in palm radii)
    margins = [max(0.0, d - TIP_MIN) for (_, d, _) in fingers]
    conf = 0.9
    if margins:
        m = min(margins)
        conf *= 0.6 + 0.4 * (1 - math.exp(-m / 0.4))
    ar = hand.details.get("area_ratio", 2.0)
    if posture == "grab":
        conf *= 1.0 if ar < 2.6 else 0.7
    return posture, float(max(0.05, min(0.99, conf * (0.5 + 0.5 * min(1.0, hand.score or 1.0)))))


def apply(hand: Hand) -> Hand:
    hand.posture, hand.confidence = classify(hand)
    return hand
