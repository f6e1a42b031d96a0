#!/usr/bin/env python
"""Calibration accuracy benchmark: prints tables.

1. OpenCV's real stereo pairs (tests/data/opencv_stereo): our one-camera result against OpenCV's own reference
   (left_intrinsics.yml), and the stereo pair's baseline and rectified row error (two ways: undistortPoints on the
   detected corners, and corners found again in images rectified with initUndistortRectifyMap + remap).
2. Synthetic rigs with known intrinsics/extrinsics: ChArUco and chessboard boards drawn by OpenCV, photographed by
   ``render_board_view`` from random poses, with image noise and blur; errors against the truth.

    .venv/bin/python tools/bench_calibration.py [--seeds 3] [--views 12]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from blender_handar.calibrate import (BoardSpec, board_pose, expand_images, render_board_view,  # noqa: E402
                                      run_calibration)
from blender_handar.calibration import load_calibration  # noqa: E402

STEREO = ROOT / "tests" / "data" / "opencv_stereo"


def table(title, header, rows):
    print(f"\n{title}")
    widths = [max(len(str(h)), *(len(str(r[i])) for r in rows)) for i, h in enumerate(header)]
    print("  ".join(str(h).rjust(w) for h, w in zip(header, widths)))
    print("  ".join("-" * w for w in widths))
    for r in rows:
        print("  ".join(str(c).rjust(w) for c, w in zip(r, widths)))


def real_pairs():
    spec = BoardSpec("chessboard", 9, 6, 0.025)
    left, right = expand_images(str(STEREO / "left*.jpg"), str(STEREO / "right*.jpg"))
    ref = load_calibration(STEREO / "left_intrinsics.yml")
    rows = [["OpenCV reference (calibration.cpp)", f"{ref.K[0, 0]:.2f}", f"{ref.K[1, 1]:.2f}", f"{ref.K[0, 2]:.2f}",
             f"{ref.K[1, 2]:.2f}", f"{ref.rms:.3f}", "13", "-"]]
    for name, kw in (("handar --fix-aspect", dict(fix_aspect=True)),
                     ("handar --fix-aspect --drop-outliers", dict(fix_aspect=True, drop_outliers=True)),
                     ("handar (fx, fy free)", dict())):
        t = time.perf_counter()
        r = run_calibration(spec, left, **kw)
        dt = time.perf_counter() - t
        K = r.calibration.K
        rows.append([name, f"{K[0, 0]:.2f}", f"{K[1, 1]:.2f}", f"{K[0, 2]:.2f}", f"{K[1, 2]:.2f}", f"{r.rms:.3f}",
                     str(r.images_used), f"{dt:.2f}"])
    table("OpenCV left01..14 (13 views, 640x480): one camera; target fx within 1 % of 535.9, cx/cy within 3 px, "
          "RMS < 0.45", ["run", "fx", "fy", "cx", "cy", "rms px", "views", "time s"], rows)

    rows = []
    for name, kw in (("handar (CALIB_FIX_INTRINSIC)", dict()), ("handar --fix-aspect", dict(fix_aspect=True)),
                     ("handar --refine-stereo", dict(refine_stereo=True)),
                     ("handar --drop-outliers", dict(drop_outliers=True))):
        t = time.perf_counter()
        r = run_calibration(spec, left, right, **kw)
        dt = time.perf_counter() - t
        cal = r.calibration
        rows.append([name, f"{cal.baseline_m * 1000:.2f}", f"{r.rms:.3f}", f"{r.rectified_y_error_px:.3f}",
                     f"{remap_row_error(cal, left, right):.3f}", str(r.images_used), f"{dt:.2f}"])
    table("OpenCV pairs: stereo; target baseline 84 +- 3 mm, mean |y_l - y_r| after rectification < 0.5 px",
          ["run", "baseline mm", "rms px", "dy points px", "dy remap px", "pairs", "time s"], rows)


def _corners(gray):
    ok, c = cv2.findChessboardCorners(gray, (9, 6), cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not ok:
        return None
    return cv2.cornerSubPix(gray, c, (5, 5), (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 1e-4))


def remap_row_error(cal, left, right) -> float:
    (m1x, m1y), (m2x, m2y) = cal.rectify_maps(cv2.CV_32FC1)
    dys = []
    for lp, rp in zip(left, right):
        a = _corners(cv2.remap(cv2.imread(lp, 0), m1x, m1y, cv2.INTER_LINEAR))
        b = _corners(cv2.remap(cv2.imread(rp, 0), m2x, m2y, cv2.INTER_LINEAR))
        if a is None or b is None:
            continue
        if (a[-1] - a[0]).ravel() @ (b[-1] - b[0]).ravel() < 0:
            b = b[::-1]
        dys.append(np.abs(a[:, 0, 1] - b[:, 0, 1]))
    return float(np.concatenate(dys).mean())


def synthetic(seeds: int, n_views: int):
    size = (640, 480)
    K1 = np.array([[612.0, 0, 324.5], [0, 606.0, 238.0], [0, 0, 1]])
    D1 = np.array([-0.12, 0.05, 0.0005, -0.0004, 0.0])
    K2 = np.array([[598.0, 0, 315.0], [0, 596.0, 244.0], [0, 0, 1]])
    D2 = np.array([-0.10, 0.03, 0.0, 0.0, 0.0])
    R_lr = cv2.Rodrigues(np.array([0.01, -0.04, 0.005]))[0]
    T_lr = -R_lr @ np.array([0.09, 0.002, 0.001])
    boards = {"ChArUco 5x7 DICT_6X6_250": BoardSpec("charuco", 5, 7, 0.04, 0.02, "DICT_6X6_250"),
              "chessboard 9x6": BoardSpec("chessboard", 9, 6, 0.025)}
    rows = []
    for bname, spec in boards.items():
        scale = 1.0  # both boards are about 0.2 x 0.28 m
        for noise, blur in ((0.0, 0.5), (2.0, 0.7), (5.0, 1.2)):
            errs = []
            for seed in range(seeds):
                rng = np.random.default_rng(seed)
                with tempfile.TemporaryDirectory() as tmp:
                    for i in range(n_views):
                        rvec, tvec = board_pose(spec, rng.uniform(0.4, 0.6) / scale, *rng.uniform(-30, 30, 2),
                                                rng.uniform(-40, 40), (rng.uniform(0, 0.09) / scale,
                                                                       rng.uniform(-0.04, 0.04) / scale))
                        R = cv2.Rodrigues(rvec)[0]
                        for K, D, rv, tv, side in ((K1, D1, rvec, tvec, "left"),
                                                   (K2, D2, cv2.Rodrigues(R_lr @ R)[0], R_lr @ tvec + T_lr,
                                                    "right")):
                            img = render_board_view(spec, K, D, rv, tv, size, noise_sigma=noise, blur_sigma=blur,
                                                    seed=seed * 100 + i)
                            cv2.imwrite(f"{tmp}/{side}{i:02d}.png", img)
                    left, right = expand_images(tmp)
                    t = time.perf_counter()
                    r = run_calibration(spec, left, right)
                    dt = time.perf_counter() - t
                cal = r.calibration
                errs.append([abs(cal.K1[0, 0] / K1[0, 0] - 1) * 100, abs(cal.K1[1, 1] / K1[1, 1] - 1) * 100,
                             abs(cal.K1[0, 2] - K1[0, 2]), abs(cal.K1[1, 2] - K1[1, 2]),
                             abs(cal.K2[0, 0] / K2[0, 0] - 1) * 100,
                             abs(cal.baseline_m - np.linalg.norm(T_lr)) * 1000,
                             np.degrees(np.linalg.norm(cv2.Rodrigues(cal.R @ R_lr.T)[0])),
                             r.rms, r.rectified_y_error_px, r.images_used, dt])
            e = np.mean(errs, axis=0)
            rows.append([bname, f"{noise:g}/{blur:g}", f"{e[0]:.2f}", f"{e[1]:.2f}", f"{e[2]:.2f}", f"{e[3]:.2f}",
                         f"{e[4]:.2f}", f"{e[5]:.2f}", f"{e[6]:.3f}", f"{e[7]:.3f}", f"{e[8]:.3f}", f"{e[9]:.1f}",
                         f"{e[10]:.2f}"])
    table(f"Synthetic stereo rigs (truth known), {n_views} random views, mean over {seeds} seed(s); errors are "
          f"absolute", ["board", "noise/blur", "fx %", "fy %", "cx px", "cy px", "fx2 %", "baseline mm", "R deg",
                        "rms px", "dy px", "pairs", "time s"], rows)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--views", type=int, default=12)
    ap.add_argument("--real-only", action="store_true")
    a = ap.parse_args()
    real_pairs()
    if not a.real_only:
        synthetic(a.seeds, a.views)


if __name__ == "__main__":
    main()
