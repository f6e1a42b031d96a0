"""Hand perception on single images: skin segmentation, hand features, posture rules (no bpy).

    from blender_handar.perception import HandDetector, Hand
    det = HandDetector()
    hands = det.detect(image_bgr)          # list[Hand], largest first, at most 2, faces rejected
    mask = det.segment(image_bgr)          # uint8 0/255 skin mask, full resolution
    hands = det.hands_from_mask(mask)      # features + posture from a (depth-gated) mask
"""

from .detector import HandDetector, hand_mask
from .features import Hand, analyse_mask
from .posture import POSTURES, classify
from .skin import SkinModel, to_bgr8

__all__ = ["HandDetector", "Hand", "hand_mask", "analyse_mask", "POSTURES", "classify", "SkinModel", "to_bgr8"]
