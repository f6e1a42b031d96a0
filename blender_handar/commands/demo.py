"""``handar demo``: the main job, end to end on data kept in the repository.

1. Calibrate the stereo chessboard pairs in ``tests/data/opencv_stereo`` (OpenCV's real sample pairs).
2. Track the synthetic sample session ``sample_scenes/demo`` (stereo, 120 frames, with ground truth), drawing the
   tracking on every left frame in the same pass (``tracking_overlay.mp4``), and compare the anchor palm pose with
   the ground truth.
3. Render AR content on the tracked palm with Blender, composited over a few frames (``ar/*.png``,
   ``ar_sheet.png``).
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
    session, calibration, results = _track(args, out)
    if args.ar_frames > 0:
        _ar_frames(session, calibration, results, out, args.ar_frames)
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
    """Track the session pair by pair, writing tracking.jsonl and the overlay video in the same pass."""
    import time

    import cv2

    from ..evaluation import evaluate, format_summary
    from ..fileio import JsonLinesWriter
    from ..overlay import draw_tracking
    from ..session import Session
    from ..tracker import Tracker

    session = Session(args.session)
    calibration = session.calibration()
    _say(f"[2/3] tracking {session.frame_count} stereo pairs of {session.folder}")
    tracker = Tracker(calibration, rectified_input=calibration.is_rectified())
    times = session.times()
    video_path = out / "tracking_overlay.mp4"
    video = cv2.VideoWriter(str(video_path), cv2.VideoWriter_fourcc(*"mp4v"), session.fps, session.image_size)
    if not video.isOpened():
        _say(f"      (OpenCV cannot write {video_path}; overlay video skipped)")
        video = None
    results = []
    t_track = 0.0
    with JsonLinesWriter(out / "tracking.jsonl") as writer:
        for i in range(session.frame_count):
            left, right = session.read_pair(i)
            t0 = time.perf_counter()
            r = tracker.process(left, right, times[i])
            t_track += time.perf_counter() - t0
            results.append(r)
            row = r.to_json()
            writer.write(row)
            if video is not None:
                video.write(draw_tracking(left, row, calibration.K1, calibration.D1))
            if (i + 1) % 30 == 0:
                _say(f"      frame {i + 1}/{session.frame_count}")
    if video is not None:
        video.release()
    print(f"tracked {len(results)} pairs in {t_track:.1f} s of tracking ({len(results) / t_track:.0f} pairs/s) "
          f"-> {out / 'tracking.jsonl'}")
    if video is not None:
        print(f"tracking overlay video -> {video_path}")
    gt = session.ground_truth()
    if gt:
        print(format_summary(evaluate(gt, results)))
    print()
    return session, calibration, results


def _ar_frames(session, calibration, results, out: Path, count: int) -> None:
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
    images = render_ar_frames(calibration, frames, progress=lambda k: _say(f"      frame {picks[k]}"))
    (out / "ar").mkdir(exist_ok=True)
    for i, img in zip(picks, images):
        cv2.imwrite(str(out / "ar" / f"{i:06d}.png"), img)
    thumbs = [cv2.resize(img, (320, 240), interpolation=cv2.INTER_AREA) for img in images]
    while len(thumbs) % 4:
        thumbs.append(np.zeros_like(thumbs[0]))
    sheet = np.vstack([np.hstack(thumbs[k:k + 4]) for k in range(0, len(thumbs), 4)])
    cv2.imwrite(str(out / "ar_sheet.png"), sheet)
    print(f"AR composites -> {out / 'ar'}/, contact sheet -> {out / 'ar_sheet.png'}")
