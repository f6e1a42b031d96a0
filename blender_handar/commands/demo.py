"""``handar demo``: the main job, end to end on data kept in the repository.

Step 1 calibrates the stereo chessboard pairs in ``tests/data/opencv_stereo`` (OpenCV's real sample pairs) and
prints the result. Later steps use the synthetic sample session when it is there.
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


def run(args) -> int:
    from ..calibrate import BoardSpec, expand_images, run_calibration

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"[1] stereo calibration of the sample chessboard pairs in {args.pairs}", file=sys.stderr)
    left, right = expand_images(str(Path(args.pairs) / "left*.jpg"), str(Path(args.pairs) / "right*.jpg"))
    result = run_calibration(BoardSpec("chessboard", 9, 6, 0.025), left, right,
                             progress=lambda m: print("    " + m, file=sys.stderr))
    path = out / "stereo.yml"
    result.save(path)
    print(result.report())
    print(f"calibration written to {path}")
    return 0
