"""``handar sources``: open a frame source, read its pairs and print what it yields (size, fps, pairs, time stamps).

::

    handar sources --left 'DIR/left*.jpg' --right 'DIR/right*.jpg'      # image globs
    handar sources --left left.mp4 --right right.mp4 [--live] [--pace]   # two videos
    handar sources --sbs stereo.avi                                      # one side-by-side video
    handar sources --session DIR                                         # a recorded session
    handar sources --cameras 0 1 --frames 300 --save rec/ --calib stereo.yml
    handar sources --sbs-camera 0 --seconds 10 --json

``--calib FILE`` rectifies the pairs; ``--save DIR`` writes what was read as a session folder (with the matching
calibration: the rectified one when ``--calib`` rectified the pairs, the file's own with ``--save-raw``).
"""

from __future__ import annotations

import json
import sys
import time

from ..errors import HandARError
from ..sources import add_source_arguments

HELP = "probe a frame source (cameras, videos, image globs, a session) and show what it yields"
LIVE_DEFAULT_FRAMES = 100


EXAMPLES = """examples:
  handar sources --left 'DIR/left*.jpg' --right 'DIR/right*.jpg'
  handar sources --left left.mp4 --right right.mp4 --live --pace
  handar sources --sbs stereo.avi --calib stereo.yml --snapshot check.png
  handar sources --cameras 0 1 --calib stereo.yml --seconds 30 --save rec/   (Ctrl-C stops and keeps it)
  handar sources --session rec/ --json"""


def add_arguments(parser) -> None:
    import argparse

    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = EXAMPLES
    add_source_arguments(parser)
    parser.add_argument("--calib", metavar="FILE", help="stereo calibration (OpenCV YAML): rectify every pair")
    parser.add_argument("--frames", type=int, metavar="N",
                        help=f"read at most N pairs (default: all of a file source, {LIVE_DEFAULT_FRAMES} of a live "
                             f"one)")
    parser.add_argument("--seconds", type=float, metavar="S", help="stop after S seconds")
    parser.add_argument("--save", metavar="DIR", help="write the pairs read as a session folder")
    parser.add_argument("--save-raw", action="store_true",
                        help="with --save and --calib: store the unrectified pairs and the calibration file itself")
    parser.add_argument("--format", choices=("jpg", "png", "bmp"), default="jpg", help="image format for --save")
    parser.add_argument("--overwrite", action="store_true", help="allow --save into a folder holding a session")
    parser.add_argument("--snapshot", metavar="IMAGE",
                        help="save the first pair read side by side with horizontal lines every 32 px (a visual "
                             "check of rectification: matching points lie on the same line)")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def run(args) -> int:
    from ..calibration import load_stereo
    from ..session import SessionWriter
    from ..sources import Rectifier, open_source, spec_from_args

    if args.frames is not None and args.frames < 1:
        raise HandARError(f"--frames must be at least 1, not {args.frames}")
    if args.seconds is not None and args.seconds <= 0:
        raise HandARError(f"--seconds must be positive, not {args.seconds:g}")
    if args.save_raw and not (args.save and args.calib):
        raise HandARError("--save-raw goes with --save DIR and --calib FILE")
    spec = spec_from_args(args)
    calibration = load_stereo(args.calib) if args.calib else None
    rectify = calibration is not None and not args.save_raw
    src = open_source(spec, calibration=calibration if rectify else None)
    with src:
        if calibration is not None and not rectify:
            Rectifier(calibration).check_size(src.image_size, f"{src.description}: frame")
        limit = args.frames or (LIVE_DEFAULT_FRAMES if src.is_live and args.seconds is None else None)
        w, h = src.image_size
        info = {"source": src.description, "kind": src.kind, "live": src.is_live, "image_size": [w, h],
                "fps": round(src.fps, 6), "frame_count": src.frame_count, "rectified": rectify}
        if not args.json:
            count = "unknown (live)" if src.frame_count is None else str(src.frame_count)
            print(f"source:      {src.description}")
            print(f"kind:        {src.kind}{' (live)' if src.is_live else ''}")
            print(f"image size:  {w}x{h} per camera")
            print(f"fps:         {src.fps:g}")
            print(f"pairs:       {count}")
            sys.stdout.flush()

        writer = None
        if args.save:
            save_cal = calibration if calibration is not None else src.calibration
            if rectify:
                save_cal = src.calibration  # the rectified pairs' own calibration
            if save_cal is None:
                raise HandARError("--save needs --calib FILE (a session stores its rig's calibration)")
            writer = SessionWriter(args.save, save_cal, fps=src.fps, image_format=args.format,
                                   overwrite=args.overwrite, extra={"source": src.description})

        indices, times = [], []
        interrupted = False
        t_start = time.monotonic()
        last_progress = t_start
        try:
            while limit is None or len(indices) < limit:
                if args.seconds is not None and time.monotonic() - t_start >= args.seconds:
                    break
                frame = src.read()
                if frame is None:
                    break
                if args.snapshot and not indices:
                    write_snapshot(args.snapshot, frame)
                indices.append(frame.index)
                times.append(frame.time)
                if writer is not None:
                    writer.add(frame.left, frame.right, t=frame.time)
                now = time.monotonic()
                if now - last_progress >= 1.0:
                    last_progress = now
                    print(f"  {len(indices)} pairs, t = {frame.time:.3f} s", file=sys.stderr, flush=True)
        except KeyboardInterrupt:
            interrupted = True  # a live recording is stopped with Ctrl-C: keep what was read
        except BaseException:
            if writer is not None:
                writer.__exit__(*sys.exc_info())
            raise
        elapsed = time.monotonic() - t_start
        if writer is not None:
            writer.close()
        stats = src.stats

    intervals = [b - a for a, b in zip(times, times[1:])]
    measured_fps = (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 and times[-1] > times[0] else None
    result = dict(info)
    result.update({
        "pairs_read": len(indices), "seconds": round(elapsed, 4),
        "read_pairs_per_s": round(len(indices) / elapsed, 2) if elapsed > 0 else None,
        "fps_from_time_stamps": None if measured_fps is None else round(measured_fps, 3),
        "index_gaps": sum(1 for a, b in zip(indices, indices[1:]) if b != a + 1),
        "stats": stats, "indices": indices, "times": [round(t, 6) for t in times],
        "saved": args.save, "snapshot": args.snapshot if indices else None, "interrupted": interrupted,
    })
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"read:        {len(indices)} pairs in {elapsed:.3f} s"
          + (f" ({len(indices) / elapsed:.1f} pairs/s)" if elapsed > 0 else "") + (" (interrupted)" if interrupted
                                                                                     else ""))
    if times:
        shown = ", ".join(f"{t:.3f}" for t in times[:5]) + (", ..., " + f"{times[-1]:.3f}" if len(times) > 5 else "")
        print(f"time stamps: {shown} s")
    if intervals:
        print(f"interval:    mean {sum(intervals) / len(intervals) * 1e3:.2f} ms, min {min(intervals) * 1e3:.2f} ms,"
              f" max {max(intervals) * 1e3:.2f} ms"
              + (f" ({measured_fps:.2f} fps)" if measured_fps else ""))
    if src.is_live:
        print(f"dropped:     {stats.get('dropped', 0)} pairs (index gaps {result['index_gaps']}); grab skew max "
              f"{stats.get('grab_skew_ms_max', 0):.2f} ms")
    if args.save:
        print(f"saved:       {len(indices)} pairs to {args.save}")
    if args.snapshot and indices:
        print(f"snapshot:    {args.snapshot}")
    return 0


def write_snapshot(path, frame, step: int = 32) -> None:
    """The pair side by side, horizontal lines every ``step`` px, index and time written on it."""
    import cv2
    import numpy as np

    from ..fileio import atomic_path

    image = np.hstack([frame.left, frame.right]).copy()
    for y in range(step, image.shape[0], step):
        cv2.line(image, (0, y), (image.shape[1] - 1, y), (0, 255, 0), 1)
    cv2.line(image, (frame.left.shape[1], 0), (frame.left.shape[1], image.shape[0] - 1), (0, 0, 255), 1)
    label = f"pair {frame.index}  t = {frame.time:.3f} s"
    cv2.putText(image, label, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(image, label, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    try:
        with atomic_path(path) as tmp:
            if not cv2.imwrite(str(tmp), image):
                raise HandARError(f"cannot write snapshot {path} (use .png or .jpg)")
    except cv2.error:
        raise HandARError(f"cannot write snapshot {path} (use .png or .jpg)") from None
