"""``handar calibrate``: calibrate one camera or a stereo pair from chessboard or ChArUco images.

Examples::

    handar calibrate --board chessboard --cols 9 --rows 6 --square 0.025 \\
        --left 'DIR/left*.jpg' --right 'DIR/right*.jpg' --out stereo.yml [--json]
    handar calibrate --board charuco --cols 5 --rows 7 --square 0.04 --marker 0.02 \\
        --dictionary DICT_6X6_250 --left 'DIR/*.jpg' --out cam.yml [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys

HELP = "calibrate one camera or a stereo pair from chessboard or ChArUco images"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.epilog = ("--cols/--rows count as OpenCV does: INNER corners for a chessboard (OpenCV's 9x6 sample board has\n"
                "10x7 squares), SQUARES for a ChArUco board. Quote globs ('DIR/left*.jpg'); a folder means all its\n"
                "images. Stereo pairs are matched by sorted (natural) order. Progress goes to stderr; the report\n"
                "(or with --json one JSON object) to stdout.\n"
                "Output keys: one camera K, D, image_size; a pair K1 D1 K2 D2 R T E F R1 R2 P1 P2 Q image_size\n"
                "(image_size = [width, height]); plus rms.")
    g = p.add_argument_group("board")
    g.add_argument("--board", choices=("chessboard", "charuco"), required=True, help="board type")
    g.add_argument("--cols", type=int, required=True,
                   help="chessboard: inner corners across; ChArUco: squares across")
    g.add_argument("--rows", type=int, required=True, help="chessboard: inner corners down; ChArUco: squares down")
    g.add_argument("--square", type=float, required=True, metavar="M", help="square side in metres")
    g.add_argument("--marker", type=float, metavar="M", help="ChArUco: marker side in metres (< --square)")
    g.add_argument("--dictionary", default="DICT_6X6_250", metavar="NAME",
                   help="ChArUco: ArUco dictionary, e.g. DICT_4X4_50, DICT_5X5_100, DICT_6X6_250 (default)")
    g.add_argument("--legacy", action="store_true",
                   help="ChArUco: board made by OpenCV < 4.6 (different layout when --rows is even)")
    g = p.add_argument_group("images")
    g.add_argument("--left", nargs="+", required=True, metavar="GLOB",
                   help="left (or the only) camera's images: glob(s), folder or files")
    g.add_argument("--right", nargs="+", metavar="GLOB", help="right camera's images for a stereo pair")
    g = p.add_argument_group("calibration")
    g.add_argument("--fix-aspect", action="store_true", help="fix fx/fy = 1 (CALIB_FIX_ASPECT_RATIO)")
    g.add_argument("--rational", action="store_true", help="8-coefficient distortion (CALIB_RATIONAL_MODEL), "
                   "for wide-angle lenses")
    g.add_argument("--zero-tangent", action="store_true", help="no tangential distortion (CALIB_ZERO_TANGENT_DIST)")
    g.add_argument("--drop-outliers", action="store_true",
                   help="recalibrate without the views flagged as outliers")
    g.add_argument("--outlier-factor", type=float, default=2.0, metavar="X",
                   help="a view is an outlier above X times the median view error ... (default 2)")
    g.add_argument("--outlier-min-px", type=float, default=0.5, metavar="PX",
                   help="... and above PX pixels (default 0.5)")
    g.add_argument("--refine-stereo", action="store_true",
                   help="stereo: refine both cameras' intrinsics in stereoCalibrate (default: CALIB_FIX_INTRINSIC)")
    g.add_argument("--intrinsics", nargs="+", metavar="YML",
                   help="keep known intrinsics fixed: a calibration file for one camera, a stereo file, or two "
                        "camera files (left right)")
    g.add_argument("--alpha", type=float, default=0.0,
                   help="stereo rectification: 0 = only valid pixels (default), 1 = keep all source pixels")
    g = p.add_argument_group("output")
    g.add_argument("--out", required=True, metavar="FILE", help="calibration file to write (.yml, .yaml, .xml)")
    g.add_argument("--json", action="store_true", help="print one JSON object on stdout instead of the report")
    g.add_argument("--debug-dir", metavar="DIR",
                   help="write images with the detected corners (and rectified pairs) into DIR")
    g.add_argument("-q", "--quiet", action="store_true", help="no progress lines on stderr")


def run(args) -> int:
    from pathlib import Path

    from ..calibrate import BoardSpec, expand_images, run_calibration
    from ..calibration import CameraCalibration, StereoCalibration, load_calibration
    from ..errors import HandARError

    out = Path(args.out)
    if out.suffix.lower() not in (".yml", ".yaml", ".xml", ".json"):
        raise HandARError(f"--out {out}: calibration files must end in .yml, .yaml, .xml or .json")
    if out.is_dir():
        raise HandARError(f"--out {out} is a folder")
    parent = next((p for p in out.absolute().parents if p.exists()), None)
    if parent is None or not parent.is_dir() or not os.access(parent, os.W_OK):
        raise HandARError(f"--out {out}: cannot write into {parent}")  # say so now, not after the detection
    spec = BoardSpec(args.board, args.cols, args.rows, args.square,
                     args.marker if args.board == "charuco" else None, args.dictionary, args.legacy)
    left, right = expand_images(args.left, args.right, split_pairs=False)
    stereo = right is not None
    if not stereo:
        names = [Path(f).name.lower() for f in left]
        if any(n.startswith("left") for n in names) and any(n.startswith("right") for n in names):
            print("handar calibrate: note: --left matches both left* and right* images; they are calibrated as ONE "
                  "camera (give --right for a stereo pair)", file=sys.stderr)

    intrinsics = None
    if args.intrinsics:
        cals = [load_calibration(p) for p in args.intrinsics]
        if len(cals) == 1 and isinstance(cals[0], StereoCalibration):
            intrinsics = cals[0] if stereo else cals[0].left
        elif all(isinstance(c, CameraCalibration) for c in cals) and len(cals) == (2 if stereo else 1):
            intrinsics = cals
        else:
            raise HandARError("--intrinsics: give one stereo file or "
                              + ("two camera files (left right)" if stereo else "one camera file"))

    def progress(msg: str) -> None:
        if not args.quiet:
            print(msg, file=sys.stderr, flush=True)

    if not args.quiet:
        print(f"calibrating {'a stereo pair' if stereo else 'one camera'}: {spec.describe()}, "
              f"{len(left)} {'pairs' if stereo else 'images'}", file=sys.stderr)
    result = run_calibration(spec, left, right, fix_aspect=args.fix_aspect, drop_outliers=args.drop_outliers,
                             progress=progress, outlier_factor=args.outlier_factor,
                             outlier_min_px=args.outlier_min_px, rational=args.rational,
                             zero_tangent=args.zero_tangent, refine_stereo=args.refine_stereo, alpha=args.alpha,
                             intrinsics=intrinsics, intrinsics_from=args.intrinsics, debug_dir=args.debug_dir)
    for name, reason in result.rejected:
        print(f"skipped {name}: {reason}", file=sys.stderr)
    try:
        result.save(out)
    except OSError as exc:
        raise HandARError(f"cannot write {out}: {exc.strerror or exc}") from None
    if args.json:
        if not args.quiet:  # the readable report (per-view errors, outliers) for a human watching stderr
            print(result.report(), file=sys.stderr)
        data = result.to_json()
        data["out"] = str(out)
        print(json.dumps(data))
    else:
        print(result.report())
        print(f"written: {out}")
    return 0
