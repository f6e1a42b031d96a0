"""``handar demo``: the main job, end to end on data kept in the repository.

1. Calibrate the stereo chessboard pairs in ``tests/data/opencv_stereo`` (OpenCV's real sample pairs).
2. Track the synthetic sample session ``sample_scenes/demo`` (stereo, 120 frames, with ground truth) and compare the
   anchor palm pose with the ground truth.
3. Draw the tracking on every left frame (``tracking_overlay.mp4``) and render AR content on the tracked palm
   with Blender, composited over a few frames (``ar/*.png``, ``ar_sheet.png``).
"""

from __future__ import annotations

import sys
from pathlib import Path

HELP = "run the end-to-end demo on the sample data kept in the repository"

REPO = Path(__file__).resolve().parents[2]


def add_arguments(parser) -> None:
    parser.add_argument("--out", default="out/demo", help="folder for everything the demo writes (default out/demo)")
    parser.add_argument("--pairs", default=str(REPO / "tests" / "data" / "opencv_stereo"),
                        help="folder with left*.jpg/right*.jpg chessboard pairs (9x6 inner corners, 25 mm)")
    parser.add_argument("--session", default=str(REPO / "sample_scenes" / "demo"),
                        help="stereo session to track (default: the sample session)")
    parser.add_argument("--ar-frames", type=int, default=8,
                        help="how many frames to render AR content on with Blender (default 8; 0 skips it)")


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run(args) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    _calibrate(args, out)
    session, results = _track(args, out)
    _overlay_video(session, results, out / "tracking_overlay.mp4")
    if args.ar_frames > 0:
        _ar_frames(session, results, out, args.ar_frames)
    print(f"\neverything the demo wrote is in {out}/")
    return 0


def _calibrate(args, out: Path) -> None:
    from ..calibrate import BoardSpec, expand_images, run_calibration

    _say(f"[1/3] stereo calibration of the real chessboard pairs in {args.pairs}")
    left, right = expand_images(str(Path(args.pairs) / "left*.jpg"), str(Path(args.pairs) / "right*.jpg"))
    result = run_calibration(BoardSpec("chessboard", 9, 6, 0.025), left, right,
                             progress=lambda m: _say("      " + m))
    result.save(out / "stereo.yml")
    print(result.report())
    print(f"calibration written to {out / 'stereo.yml'}\n")


def _track(args, out: Path):
    import time

    from ..evaluation import evaluate, format_summary
    from ..fileio import JsonLinesWriter
    from ..session import Session
    from ..tracker import Tracker

    session = Session(args.session)
    _say(f"[2/3] tracking {session.frame_count} stereo pairs of {session.folder}")
    tracker = Tracker(session.calibration(), rectified_input=session.calibration().is_rectified())
    times = session.times()
    results = []
    t0 = time.perf_counter()
    with JsonLinesWriter(out / "tracking.jsonl") as writer:
        for i in range(session.frame_count):
            left, right = session.read_pair(i)
            r = tracker.process(left, right, times[i])
            results.append(r)
            writer.write(r.to_json())
            if (i + 1) % 30 == 0:
                _say(f"      frame {i + 1}/{session.frame_count}")
    dt = time.perf_counter() - t0
    print(f"tracked {len(results)} pairs in {dt:.1f} s ({len(results) / dt:.0f} pairs/s incl. JPEG decoding) "
          f"-> {out / 'tracking.jsonl'}")
    gt = session.ground_truth()
    if gt:
        print(format_summary(evaluate(gt, results)))
    print()
    return session, results


def _overlay_video(session, results, path: Path) -> None:
    import cv2

    from ..overlay import draw_tracking

    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), session.fps, session.image_size)
    if not writer.isOpened():
        _say(f"      (OpenCV cannot write {path}; overlay video skipped)")
        return
    cal = session.calibration()
    K, D = cal.K1, cal.D1
    for i, r in enumerate(results):
        left, _ = session.read_pair(i)
        writer.write(draw_tracking(left, r.to_json(), K, D))
    writer.release()
    print(f"tracking overlay video -> {path}")


def _ar_frames(session, results, out: Path, count: int) -> None:
    import cv2
    import numpy as np

    posed = [i for i, r in enumerate(results) if r.anchor is not None and r.anchor.camera_from_palm is not None]
    if not posed:
        print("no anchor pose in the session: nothing to render AR content on")
        return
    picks = [posed[int(k)] for k in np.linspace(0, len(posed) - 1, min(count, len(posed)))]
    _say(f"[3/3] rendering AR content on the tracked palm with Blender for {len(picks)} frames")
    from ..blender.ar_composite import render_ar_frames

    frames = [(session.read_pair(i)[0], results[i].anchor.camera_from_palm) for i in picks]
    images = render_ar_frames(session.calibration(), frames, progress=lambda k: _say(f"      frame {picks[k]}"))
    (out / "ar").mkdir(exist_ok=True)
    for i, img in zip(picks, images):
        cv2.imwrite(str(out / "ar" / f"{i:06d}.png"), img)
    thumbs = [cv2.resize(img, (320, 240), interpolation=cv2.INTER_AREA) for img in images]
    while len(thumbs) % 4:
        thumbs.append(np.zeros_like(thumbs[0]))
    sheet = np.vstack([np.hstack(thumbs[k:k + 4]) for k in range(0, len(thumbs), 4)])
    cv2.imwrite(str(out / "ar_sheet.png"), sheet)
    print(f"AR composites -> {out / 'ar'}/, contact sheet -> {out / 'ar_sheet.png'}")
