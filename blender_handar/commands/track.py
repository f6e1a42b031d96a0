"""``handar track``: stereo 3D hand tracking and the 6DOF palm pose, one JSON object per stereo pair and line.

::

    handar track --calib rig.yml --left 'cap/left*.png' --right 'cap/right*.png' --out tracking.jsonl
    handar track --calib rig.yml --sbs stereo.mp4 --out tracking.jsonl
    handar track --session sessions/demo            # writes sessions/demo/tracking.jsonl (--calib: the session's)
    handar track --calib rect.yml --left L --right R --rectified --independent --out t.jsonl

Each line: ``{"frame": i, "time": s, "hands": [{"id", "role": "anchor"|"pointer", "posture", "extended_fingers",
"confidence", "palm_center_px": [u, v], "palm_center_m": [x, y, z], "fingertips_m": [[x, y, z], ...],
"palm_normal": [x, y, z], "camera_from_palm": 4x4 or null, "state": "tracking"|"held"|"lost"}]}`` — left camera
frame (unrectified), OpenCV axes, metres.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

HELP = "track hands in 3D from stereo pairs and write the palm pose per frame (tracking.jsonl)"


def add_arguments(parser) -> None:
    from ..sources import add_source_arguments

    parser.add_argument("--calib", metavar="FILE", help="stereo calibration (OpenCV YAML); with --session it "
                        "defaults to the session's calibration.yml")
    add_source_arguments(parser, kinds=("files", "sbs", "session"))
    parser.add_argument("--out", metavar="FILE", help="tracking JSON Lines to write (with --session also written "
                        "into the session as tracking.jsonl)")
    parser.add_argument("--rectified", action="store_true", help="the inputs are already rectified (the calibration "
                        "holds identical K, zero distortion, R = identity, T = (-baseline, 0, 0))")
    parser.add_argument("--independent", action="store_true", help="process every pair on its own: no smoothing, "
                        "hysteresis or identities carried between frames (still pairs, measurement)")
    parser.add_argument("--anchor-hand", choices=("left", "right", "any"), default="left",
                        help="the user's hand that carries the content when both are open (default left)")
    parser.add_argument("--palm-away", action="store_true", help="the anchor's palm faces away from the camera "
                        "(default: it faces the camera, as when you look at your own palm)")
    parser.add_argument("--hold", type=float, default=0.25, metavar="S",
                        help="hold a lost hand's last pose this long before reporting it lost (default 0.25 s)")
    parser.add_argument("--min-cutoff", type=float, metavar="HZ", help="One Euro min_cutoff for position and "
                        "rotation (default 0.3 Hz position, 0.2 Hz rotation)")
    parser.add_argument("--beta", type=float, metavar="B", help="One Euro beta for position (s/m; rotation gets "
                        "B/10 s/rad; default 40)")
    parser.add_argument("--predict", type=float, default=0.0, metavar="S",
                        help="move the smoothed pose this many seconds ahead along its filtered velocity, taking "
                        "back part of the filter's lag on a moving hand (default 0: off; 0.02 halved the synthetic "
                        "demos' lag, 37 -> 16 ms, for +0.07 mm of still-hand jitter)")
    parser.add_argument("--no-rest", action="store_true", help="do not switch the pose filter to its rest settings "
                        "while the hand stays put in the picture (fingertips within 0.05 palm radii): the rest "
                        "settings hold a still hand firmly (synthetic statics: jitter 0.87 -> 0.60 mm mean) and add "
                        "a few ms of lag when a slow movement begins")
    parser.add_argument("--no-smoothing", action="store_true", help="report the raw per-frame pose")
    parser.add_argument("--debug-dir", metavar="DIR", help="write a picture per pair, DIR/<frame>_debug.jpg: left "
                        "view | right view with the hand masks, contours, palm circles, fingertips, rejected "
                        "candidates, the palm axes and the stage times (why a hand was missed or misread)")
    parser.add_argument("--debug-every", type=int, default=1, metavar="N",
                        help="with --debug-dir: a picture for every Nth pair only (default 1: every pair)")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")


def run(args) -> int:
    from ..calibration import load_stereo
    from ..errors import HandARError
    from ..fileio import JsonLinesWriter
    from ..sources import source_from_args
    from ..tracker import Tracker, TrackerSettings

    if not 0.0 <= float(args.predict) <= 0.2:
        raise HandARError("--predict must be between 0 and 0.2 s")
    session_dir = getattr(args, "session", None)
    if not args.out and not session_dir:
        raise HandARError("--out FILE is required (or give --session DIR to write DIR/tracking.jsonl)")
    calib_path = args.calib
    if calib_path is None:
        if not session_dir:
            raise HandARError("--calib FILE is required (a stereo calibration from handar calibrate)")
        from ..session import Session

        calib_path = Session(session_dir).calibration_path
    calib = load_stereo(calib_path)
    source = source_from_args(args)  # raw pairs: the tracker rectifies detected points, not whole images

    settings = TrackerSettings(anchor_hand=args.anchor_hand, palm_faces_camera=not args.palm_away,
                               hold_s=float(args.hold), smoothing=not args.no_smoothing)
    if args.hold < 0:
        raise HandARError("--hold must not be negative")
    if args.min_cutoff is not None:
        if args.min_cutoff <= 0:
            raise HandARError("--min-cutoff must be positive")
        settings.filter.position.min_cutoff = settings.filter.rotation.min_cutoff = float(args.min_cutoff)
    if args.beta is not None:
        if args.beta < 0:
            raise HandARError("--beta must not be negative")
        settings.filter.position.beta = float(args.beta)
        settings.filter.rotation.beta = float(args.beta) / 10.0
    settings.filter.predict_s = float(args.predict)
    if getattr(args, "no_rest", False):
        settings.filter.rest_position = settings.filter.rest_rotation = None
    debug_every = int(getattr(args, "debug_every", 1))
    if debug_every < 1:
        raise HandARError("--debug-every must be at least 1")
    debug_dir = Path(args.debug_dir) if getattr(args, "debug_dir", None) else None
    if debug_dir is not None:
        if debug_dir.exists() and not debug_dir.is_dir():
            raise HandARError(f"--debug-dir {debug_dir} is a file, not a folder")
        try:
            debug_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise HandARError(f"cannot create {debug_dir}: {exc.strerror or exc}") from None
    tracker = Tracker(calib, settings, rectified_input=args.rectified, independent=args.independent)
    tracker.debug = debug_dir is not None
    outs = []
    targets = []
    if args.out:
        targets.append(Path(args.out))
    if session_dir:
        targets.append(Path(session_dir) / "tracking.jsonl")
    seen = set()
    for p in targets:
        key = str(p.resolve())
        if key in seen:
            continue
        seen.add(key)
        if p.is_dir():
            raise HandARError(f"--out {p} is a folder; give a file name (e.g. {p}/tracking.jsonl)")
        try:
            outs.append(JsonLinesWriter(p))
        except OSError as exc:
            raise HandARError(f"cannot write {p}: {exc.strerror or exc}") from None
    total = getattr(source, "frame_count", None)
    w, h = calib.image_size
    n = with_pose = 0
    t_start = time.perf_counter()
    last_report = t_start
    quiet = args.quiet
    try:
        with source:
            for fr in source:
                fh, fw = fr.left.shape[:2]
                if (fw, fh) != (w, h) or fr.right.shape[:2] != (fh, fw):
                    raise HandARError(f"frame {fr.index} is {fw}x{fh} (right {fr.right.shape[1]}x"
                                      f"{fr.right.shape[0]}), the calibration is {w}x{h}")
                res = tracker.process(fr.left, fr.right, fr.time, frame=fr.index)
                line = res.to_json()
                for o in outs:
                    o.write(line)
                if debug_dir is not None and n % debug_every == 0:
                    _write_debug(debug_dir, fr, line, tracker.last_debug, calib, res.timings)
                n += 1
                a = res.anchor
                with_pose += a is not None and a.camera_from_palm is not None
                now = time.perf_counter()
                if not quiet and now - last_report >= 1.0:
                    last_report = now
                    of = f"/{total}" if total else ""
                    print(f"handar track: frame {n}{of}, {n / (now - t_start):.0f} pairs/s, anchor pose in "
                          f"{100.0 * with_pose / n:.0f} %", file=sys.stderr)
    finally:
        for o in outs:
            o.close()
    if n == 0:
        raise HandARError("the source delivered no stereo pairs")
    el = time.perf_counter() - t_start
    if not quiet:
        print(f"handar track: {n} pairs in {el:.1f} s ({n / max(el, 1e-9):.0f} pairs/s), anchor pose in "
              f"{100.0 * with_pose / n:.1f} % -> {', '.join(str(o.path) for o in outs)}", file=sys.stderr)
    return 0


def _write_debug(folder: Path, fr, row: dict, debug, calib, timings) -> None:
    """DIR/<frame:06d>_debug.jpg: the pair as the tracker saw it (overlay.draw_tracking_debug), written
    atomically (a crash never leaves half a picture)."""
    import cv2

    from ..errors import HandARError
    from ..fileio import atomic_path
    from ..overlay import draw_tracking_debug

    vis = draw_tracking_debug(fr.left, fr.right, row, debug, calib.K1, calib.D1, timings)
    path = folder / f"{int(fr.index):06d}_debug.jpg"
    with atomic_path(path) as tmp:
        ok, buf = cv2.imencode(".jpg", vis, [cv2.IMWRITE_JPEG_QUALITY, 90])
        if not ok:
            raise HandARError(f"cannot encode a debug picture for frame {fr.index}")
        tmp.write_bytes(buf.tobytes())
