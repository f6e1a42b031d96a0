"""``handar detect``: find hands in single images and print posture, finger count, palm and fingertips.

::

    handar detect photo.jpg other.png                      # one readable line per image
    handar detect *.jpg --json                             # one JSON object per image and line
    handar detect *.jpg --debug-dir dbg/ --mask-dir masks/  # overlay pictures / binary masks of the reported hands
    handar detect masks/*.png --input-is-mask              # skip segmentation: count fingers on binary masks

Every image is treated on its own (the skin model is re-initialised per image) unless ``--sequence`` is given, in
which case the person's skin colour is learnt across the images as in live tracking.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

HELP = "find hands in images: posture, extended fingers, palm centre and fingertips (JSON with --json)"


def add_arguments(parser) -> None:
    parser.add_argument("images", nargs="+", metavar="IMAGE", help="image files (colour or gray, 8/16-bit)")
    parser.add_argument("--json", action="store_true", help="print one JSON object per image and line")
    parser.add_argument("--debug-dir", metavar="DIR", help="write an overlay picture per image (<stem>_debug.png)")
    parser.add_argument("--mask-dir", metavar="DIR", help="write <stem>_mask.png: 255 on the reported hands")
    parser.add_argument("--input-is-mask", action="store_true",
                        help="the images are binary hand masks (non-zero = hand): skip segmentation")
    parser.add_argument("--sequence", action="store_true",
                        help="keep adapting the skin model from one image to the next (a video's frames)")
    parser.add_argument("--max-hands", type=int, default=2, metavar="N", help="report at most N hands (default 2)")
    parser.add_argument("--no-faces", action="store_true", help="do not run the face detector")


def read_image(path: str):
    """The image at ``path`` (any depth/channels) or raises HandARError with a one-line reason."""
    import cv2
    import numpy as np

    from ..errors import HandARError

    p = Path(path)
    if not p.is_file():
        raise HandARError(f"{path}: no such file")
    if p.stat().st_size == 0:
        raise HandARError(f"{path}: empty file")
    data = np.fromfile(str(p), dtype=np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        raise HandARError(f"{path}: not a readable image")
    return img


def overlay(image_bgr, mask, hands, faces=(), rejected=()):
    """Debug picture of one image: see :func:`blender_handar.overlay.draw_hands`."""
    from ..overlay import draw_hands

    return draw_hands(image_bgr, mask, hands, faces, rejected)


def run(args) -> int:
    import cv2
    import numpy as np

    from ..errors import HandARError
    from ..fileio import atomic_path
    from ..perception import HandDetector, hand_mask, to_bgr8

    if args.max_hands < 1:
        raise HandARError("--max-hands must be at least 1")
    det = HandDetector(max_hands=args.max_hands, use_faces=not args.no_faces)
    failures = 0
    for path in args.images:
        try:
            img = read_image(path)
        except HandARError as exc:
            print(f"handar detect: error: {exc}", file=sys.stderr)
            failures += 1
            continue
        h, w = img.shape[:2]
        if not args.sequence:
            det.reset()
        faces = []
        seg = None
        if args.input_is_mask:
            m = img if img.ndim == 2 else img.max(axis=2)
            seg = (m > 0).astype(np.uint8) * 255
            hands = det.hands_from_mask(seg)
        else:
            hands = det.detect(img)
            faces = det.last_faces
        rec = {"image": path, "width": int(w), "height": int(h), "hands": [hd.to_json() for hd in hands]}
        if args.json:
            print(json.dumps(rec), flush=True)
        else:
            desc = ", ".join(f"{hd.posture} ({hd.extended_fingers} fingers, {hd.confidence:.2f}, {hd.handedness}) "
                             f"at ({hd.palm_center[0]:.0f}, {hd.palm_center[1]:.0f})" for hd in hands)
            print(f"{path}: {w}x{h}, {len(hands)} hand(s){': ' + desc if desc else ''}", flush=True)
        stem = Path(path).stem
        if args.mask_dir:
            with atomic_path(Path(args.mask_dir) / f"{stem}_mask.png") as tmp:
                if not cv2.imwrite(str(tmp), hand_mask(hands, (w, h))):
                    raise HandARError(f"cannot write a mask into {args.mask_dir}")
        if args.debug_dir:
            bgr = to_bgr8(img)
            if seg is None and min(h, w) >= 8:
                seg = det.segment(bgr) if not args.sequence else None
            vis = overlay(bgr, seg, hands, faces, det.rejected_candidates() if not args.input_is_mask else ())
            with atomic_path(Path(args.debug_dir) / f"{stem}_debug.png") as tmp:
                if not cv2.imwrite(str(tmp), vis):
                    raise HandARError(f"cannot write a picture into {args.debug_dir}")
    if failures:
        print(f"handar detect: {failures} of {len(args.images)} image(s) could not be read", file=sys.stderr)
        return 2
    return 0
