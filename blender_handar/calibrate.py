"""Camera calibration from chessboard or ChArUco views: one camera or a stereo pair.

The command ``handar calibrate`` and the Blender operator both call :func:`run_calibration`::

    from .calibrate import BoardSpec, expand_images, run_calibration
    left, right = expand_images("shots/left*.jpg", "shots/right*.jpg")
    result = run_calibration(BoardSpec("chessboard", 9, 6, 0.025), left, right, fix_aspect=True,
                             drop_outliers=True, progress=print)
    result.save("stereo.yml")          # OpenCV FileStorage YAML (see calibration.py for the keys)
    result.to_json()                   # the dict ``handar calibrate --json`` prints

Board counts follow OpenCV: ``cols x rows`` inner corners for a chessboard, ``cols x rows`` squares for a ChArUco
board (``cv2.aruco.CharucoBoard((cols, rows), square, marker, dictionary)``). Lengths in metres.

Method: chessboard corners from ``cv2.findChessboardCorners`` refined with ``cv2.cornerSubPix`` (falling back to
``cv2.findChessboardCornersSB`` where the classic detector fails); ChArUco corners from ``cv2.aruco.CharucoDetector``
refined with ``cv2.cornerSubPix``. Each camera is calibrated with ``cv2.calibrateCameraExtended``; a pair then with
``cv2.stereoCalibrateExtended`` (``CALIB_FIX_INTRINSIC`` unless ``refine_stereo``), and rectified with
``cv2.stereoRectify``. Views whose reprojection error exceeds ``max(outlier_factor * median, outlier_min_px)`` are
flagged as outliers and, with ``drop_outliers``, removed before calibrating once more.
"""

from __future__ import annotations

import dataclasses
import glob
import math
import os
import re
from pathlib import Path
from typing import Callable, Iterable, Sequence

import cv2
import numpy as np

from .calibration import CameraCalibration, StereoCalibration
from .errors import HandARError

IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp", ".pgm", ".ppm", ".pnm")
MIN_VIEWS = 3          # Zhang's method needs three views of a plane for all intrinsics
MIN_CHARUCO_CORNERS = 6
MAX_RMS_PX = 25.0      # above this a calibration has failed (wrong pairing, wrong board): refuse to write it
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 1e-4)
_CALIB_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-7)
_DETECT_MAX_SIDE = 1600  # larger images are searched downscaled, then refined at full resolution

Progress = Callable[[str], None]


# --------------------------------------------------------------------------------------------------------- board
@dataclasses.dataclass
class BoardSpec:
    """A calibration board. ``kind`` is ``"chessboard"`` (cols x rows INNER corners) or ``"charuco"`` (cols x rows
    SQUARES, markers of side ``marker`` from ``dictionary``). ``legacy`` selects the pre-4.6 OpenCV ChArUco layout
    (only differs for an even number of rows)."""

    kind: str
    cols: int
    rows: int
    square: float
    marker: float | None = None
    dictionary: str = "DICT_6X6_250"
    legacy: bool = False

    def __post_init__(self):
        self.kind = str(self.kind).lower()
        if self.kind not in ("chessboard", "charuco"):
            raise HandARError(f"unknown board {self.kind!r}: use chessboard or charuco")
        if not (isinstance(self.cols, (int, np.integer)) and isinstance(self.rows, (int, np.integer))):
            raise HandARError("--cols and --rows must be whole numbers")
        low = 2 if self.kind == "chessboard" else 3
        what = "inner corners" if self.kind == "chessboard" else "squares"
        if self.cols < low or self.rows < low:
            raise HandARError(f"a {self.kind} needs at least {low}x{low} {what} (got {self.cols}x{self.rows})")
        if not (self.square > 0 and math.isfinite(self.square)):
            raise HandARError(f"--square must be a positive length in metres (got {self.square})")
        if self.kind == "charuco":
            if self.marker is None:
                raise HandARError("a ChArUco board needs --marker (marker side in metres, smaller than --square)")
            if not (self.marker > 0 and math.isfinite(self.marker)):
                raise HandARError(f"--marker must be a positive length in metres (got {self.marker})")
            if self.marker >= self.square:
                raise HandARError(f"--marker ({self.marker}) must be smaller than --square ({self.square})")
            self._dictionary_id()  # validates the name

    # -- description
    def describe(self) -> str:
        if self.kind == "chessboard":
            return f"chessboard {self.cols}x{self.rows} inner corners, square {self.square:g} m"
        return (f"ChArUco {self.cols}x{self.rows} squares, square {self.square:g} m, marker {self.marker:g} m, "
                f"{self.dictionary}{' (legacy layout)' if self.legacy else ''}")

    def to_json(self) -> dict:
        d = {"board": self.kind, "cols": int(self.cols), "rows": int(self.rows), "square": float(self.square)}
        if self.kind == "charuco":
            d.update(marker=float(self.marker), dictionary=self.dictionary, legacy=bool(self.legacy))
        return d

    # -- OpenCV objects
    def _dictionary_id(self) -> int:
        name = str(self.dictionary).strip().upper()
        if not name.startswith("DICT_"):
            name = "DICT_" + name
        value = getattr(cv2.aruco, name, None)
        if not isinstance(value, int):
            raise HandARError(f"unknown ArUco dictionary {self.dictionary!r}; choose one of: "
                              + ", ".join(dictionary_names()))
        self.dictionary = name
        return value

    def charuco_board(self):
        if self.kind != "charuco":
            raise HandARError("not a ChArUco board")
        d = cv2.aruco.getPredefinedDictionary(self._dictionary_id())
        n_markers = (self.cols * self.rows) // 2
        if n_markers > d.bytesList.shape[0]:
            raise HandARError(f"{self.dictionary} has {d.bytesList.shape[0]} markers, a {self.cols}x{self.rows} "
                              f"ChArUco board needs {n_markers}")
        board = cv2.aruco.CharucoBoard((int(self.cols), int(self.rows)), float(self.square), float(self.marker), d)
        if self.legacy:
            board.setLegacyPattern(True)
        return board

    def object_points(self) -> np.ndarray:
        """All corner positions on the board (N x 3, metres, z = 0), in detection-id order."""
        if self.kind == "chessboard":
            obj = np.zeros((self.cols * self.rows, 3), np.float32)
            obj[:, :2] = np.mgrid[0:self.cols, 0:self.rows].T.reshape(-1, 2) * self.square
            return obj
        return np.asarray(self.charuco_board().getChessboardCorners(), np.float32).reshape(-1, 3)

    @property
    def n_corners(self) -> int:
        return self.cols * self.rows if self.kind == "chessboard" else (self.cols - 1) * (self.rows - 1)

    def board_image(self, px_per_square: int = 100, margin_squares: float = 0.5) -> tuple[np.ndarray, int]:
        """A printable picture of the board (uint8 gray) and its margin in pixels; the board's origin (the
        object points' (0, 0)) is at pixel (margin, margin), one square is ``px_per_square`` pixels."""
        margin = int(round(margin_squares * px_per_square))
        if self.kind == "charuco":
            w, h = self.cols * px_per_square, self.rows * px_per_square
            img = self.charuco_board().generateImage((w + 2 * margin, h + 2 * margin), marginSize=margin,
                                                     borderBits=1)
            return img, margin
        nx, ny = self.cols + 1, self.rows + 1  # squares
        yy, xx = np.mgrid[0:ny * px_per_square, 0:nx * px_per_square] // px_per_square
        squares = np.where((xx + yy) % 2 == 0, 0, 255).astype(np.uint8)
        img = np.full((ny * px_per_square + 2 * margin, nx * px_per_square + 2 * margin), 255, np.uint8)
        img[margin:margin + squares.shape[0], margin:margin + squares.shape[1]] = squares
        # chessboard object points start at the first INNER corner, one square in from the outer edge
        return img, margin + px_per_square


def dictionary_names() -> list[str]:
    return sorted(n for n in dir(cv2.aruco) if n.startswith("DICT_") and isinstance(getattr(cv2.aruco, n), int))


# -------------------------------------------------------------------------------------------------- image lists
def _natural_key(path: str):
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", str(path))]


def _expand_one(entry) -> list[str]:
    entry = os.fspath(entry)
    p = Path(entry).expanduser()
    if p.is_dir():
        files = [str(f) for f in p.iterdir() if f.is_file() and f.suffix.lower() in IMAGE_EXTENSIONS]
        if not files:
            raise HandARError(f"no images ({', '.join(IMAGE_EXTENSIONS[:3])}, ...) in folder {entry}")
        return files
    if glob.has_magic(entry):
        files = [f for f in glob.glob(str(p)) if os.path.isfile(f)]
        if not files:
            raise HandARError(f"no file matches {entry!r}")
        return files
    if not p.is_file():
        raise HandARError(f"no such image file: {entry}")
    return [str(p)]


def _expand(spec) -> list[str]:
    entries = [spec] if isinstance(spec, (str, os.PathLike)) else list(spec)
    if not entries:
        raise HandARError("no images given")
    files: list[str] = []
    for e in entries:
        files.extend(_expand_one(e))
    return sorted(dict.fromkeys(files), key=_natural_key)


def expand_images(left, right=None, split_pairs: bool = True) -> tuple[list[str], list[str] | None]:
    """Expand globs, folders and file names into sorted (natural order: 2 before 10) image lists.

    ``left``/``right``: a glob, a folder, a file, or a list of those. With ``right=None`` and ``split_pairs``,
    a folder (or glob) holding files named ``left*`` and ``right*`` is split into a stereo pair. Returns
    ``(left_paths, right_paths or None)``; pairs are matched by sorted position. Raises :class:`HandARError`
    if nothing matches or the left and right counts differ."""
    lefts = _expand(left)
    rights = _expand(right) if right is not None else None
    if rights is None and split_pairs:
        name = lambda f: Path(f).name.lower()  # noqa: E731
        ls = [f for f in lefts if name(f).startswith("left")]
        rs = [f for f in lefts if name(f).startswith("right")]
        if ls and rs:
            lefts, rights = ls, rs
    if rights is not None and len(lefts) != len(rights):
        raise HandARError(f"left/right counts differ: {len(lefts)} left images, {len(rights)} right images "
                          f"(pairs are matched by sorted order)")
    return lefts, rights


# ------------------------------------------------------------------------------------------------------ detection
@dataclasses.dataclass
class Detection:
    """Board corners found in one image: ``image_points`` (N x 1 x 2 float32), ``ids`` (N,) into the board's
    object points."""

    image_points: np.ndarray
    ids: np.ndarray
    method: str


def read_gray(path: str) -> np.ndarray:
    """An image as 8-bit gray; :class:`HandARError` if it cannot be read (works with non-ASCII paths too)."""
    try:
        data = np.fromfile(path, np.uint8)
    except OSError as exc:
        raise HandARError(f"cannot read image {path}: {exc.strerror or exc}") from None
    img = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE) if data.size else None
    if img is None:
        raise HandARError(f"cannot read image {path}: not a readable image file")
    return img


def _subpix_window(points: np.ndarray, cap: int = 11, reach: float = 0.5) -> int:
    """Half window for cornerSubPix: OpenCV's usual 11, but never reaching further than ``reach`` x the corner
    spacing (a window that reaches the neighbouring corner, or a ChArUco marker, pulls the estimate)."""
    pts = points.reshape(-1, 2)
    if len(pts) < 2:
        return 3
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    d[d == 0] = np.inf
    spacing = float(np.min(d))
    return int(max(2, min(cap, math.floor(spacing * reach) - 1)))


def _refine(gray, pts, reach: float = 0.5):
    # OpenCV's 11 suits VGA; high-resolution photos have proportionally wider (blurrier) edges
    cap = max(11, int(round(11 * max(gray.shape) / 800)))
    win = _subpix_window(pts, cap, reach)
    return cv2.cornerSubPix(gray, np.ascontiguousarray(pts, np.float32).reshape(-1, 1, 2), (win, win), (-1, -1),
                            _SUBPIX_CRITERIA)


class BoardDetector:
    """Finds one board in gray images. Reuse it for many images."""

    def __init__(self, spec: BoardSpec):
        self.spec = spec
        self.obj = spec.object_points()
        if spec.kind == "charuco":
            self.board = spec.charuco_board()
            params = cv2.aruco.DetectorParameters()
            cparams = cv2.aruco.CharucoParameters()
            cparams.tryRefineMarkers = True
            self.detector = cv2.aruco.CharucoDetector(self.board, cparams, params)

    def detect(self, gray: np.ndarray) -> Detection | None:
        scale = 1.0
        small = gray
        if max(gray.shape) > _DETECT_MAX_SIDE:
            scale = _DETECT_MAX_SIDE / max(gray.shape)
            small = cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        if self.spec.kind == "chessboard":
            return self._detect_chessboard(gray, small, scale)
        det = self._detect_charuco(gray, small, scale)
        if det is None and scale != 1.0:  # small markers of a far board may need the full resolution
            det = self._detect_charuco(gray, gray, 1.0)
        return det

    def _detect_chessboard(self, gray, small, scale):
        size = (int(self.spec.cols), int(self.spec.rows))
        ok, pts = cv2.findChessboardCorners(small, size, cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
        method = "findChessboardCorners+cornerSubPix"
        if not ok:
            ok, pts = cv2.findChessboardCornersSB(small, size, cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
                                                  | cv2.CALIB_CB_NORMALIZE_IMAGE)
            method = "findChessboardCornersSB+cornerSubPix"
        if not ok or pts is None:
            return None
        pts = (pts.reshape(-1, 1, 2).astype(np.float32) + 0.5) / scale - 0.5 if scale != 1.0 else pts
        pts = _refine(gray, pts)
        return Detection(pts.astype(np.float32), np.arange(len(pts)), method)

    def _detect_charuco(self, gray, small, scale):
        corners, ids, _, _ = self.detector.detectBoard(small)
        if ids is None or len(ids) < MIN_CHARUCO_CORNERS:
            return None
        ids = ids.ravel().astype(int)
        pts = corners.reshape(-1, 1, 2).astype(np.float32)
        if scale != 1.0:
            pts = (pts + 0.5) / scale - 0.5
        # CharucoDetector's own corners are off by ~0.7 px (measured on synthetic views): refine them, with a
        # window that stays inside the white margin around each marker
        margin = (self.spec.square - self.spec.marker) / (2 * self.spec.square)
        pts = _refine(gray, pts, reach=min(0.5, margin))
        if self.board.checkCharucoCornersCollinear(ids.reshape(-1, 1)):
            return None
        return Detection(pts.astype(np.float32), ids, "CharucoDetector+cornerSubPix")


# --------------------------------------------------------------------------------------------------- calibration
@dataclasses.dataclass
class View:
    """One board view (an image, or a stereo pair) and its reprojection error(s) in pixels."""

    left: str
    right: str | None
    obj: np.ndarray            # N x 3 object points used (shared by both images of a pair)
    left_points: np.ndarray    # N x 1 x 2
    right_points: np.ndarray | None
    errors: list[float] = dataclasses.field(default_factory=list)  # [left] or [left, right]
    outlier: bool = False
    dropped: bool = False

    @property
    def error(self) -> float:
        return max(self.errors) if self.errors else float("nan")

    @property
    def name(self) -> str:
        return Path(self.left).name if self.right is None else f"{Path(self.left).name} / {Path(self.right).name}"


@dataclasses.dataclass
class CalibrationResult:
    calibration: CameraCalibration | StereoCalibration
    board: BoardSpec
    cameras: list[CameraCalibration]          # per-camera calibrations (each with its own rms)
    views: list[View]                         # every view where the board was found (dropped ones included)
    rejected: list[tuple[str, str]]           # (image, reason) for every image not used
    rms: float
    flags: list[str]
    rectified_y_error_px: float | None = None  # stereo: mean |y_left - y_right| of matched corners, rectified
    intrinsics_from: list[str] | None = None
    missing_views: int = 0                     # views (images, or pairs) where the board was not found

    @property
    def stereo(self) -> bool:
        return isinstance(self.calibration, StereoCalibration)

    @property
    def images_used(self) -> int:
        """Number of board views used (for a stereo pair: the number of pairs)."""
        return sum(1 for v in self.views if not v.dropped)

    @property
    def images_rejected(self) -> list[str]:
        return [name for name, _ in self.rejected]

    @property
    def outliers(self) -> list[View]:
        return [v for v in self.views if v.outlier]

    def save(self, path) -> None:
        self.calibration.save(path)

    def to_json(self) -> dict:
        def cam(c: CameraCalibration):
            return {"K": np.asarray(c.K).tolist(), "dist": np.asarray(c.D).ravel().tolist(),
                    "image_size": [int(v) for v in c.image_size], "rms": _f(c.rms),
                    "fx": float(c.K[0, 0]), "fy": float(c.K[1, 1]), "cx": float(c.K[0, 2]), "cy": float(c.K[1, 2])}

        out = {"rms": float(self.rms), "cameras": [cam(c) for c in self.cameras]}
        cal = self.calibration
        if self.stereo:
            out.update(R=np.asarray(cal.R).tolist(), T=np.asarray(cal.T).ravel().tolist(),
                       baseline_m=cal.baseline_m)
        out.update(images_used=self.images_used, images_rejected=self.images_rejected)
        out.update(
            image_size=[int(v) for v in cal.image_size],
            board=self.board.to_json(),
            flags=self.flags,
            rejected=[{"image": n, "reason": r} for n, r in self.rejected],
            per_view=[{**({"left": v.left, "right": v.right} if v.right else {"image": v.left, "left": v.left}),
                       "errors": v.errors,
                       "corners": int(len(v.obj)), "outlier": v.outlier, "dropped": v.dropped} for v in self.views],
            outliers=[v.name for v in self.views if v.outlier],
        )
        if self.intrinsics_from:
            out["intrinsics_from"] = self.intrinsics_from
        if self.stereo:
            out["rectification"] = {k: np.asarray(getattr(cal, k)).tolist() for k in ("R1", "R2", "P1", "P2", "Q")}
            out["rectified_baseline_m"] = cal.rectified_baseline_m
            out["rectified_y_error_px"] = _f(self.rectified_y_error_px)
        return out

    def report(self) -> str:
        """A readable multi-line report (what ``handar calibrate`` prints without --json)."""
        cal = self.calibration
        w, h = cal.image_size
        lines = [f"board: {self.board.describe()}",
                 f"images: {w}x{h}, {len(self.views) + self.missing_views} "
                 f"{'pairs' if self.stereo else 'views'}, {self.images_used} used, "
                 f"{len(self.rejected)} image(s) not used"]
        if self.rejected:
            for n, r in self.rejected:
                lines.append(f"  not used: {n} ({r})")
        lines.append("")
        med = float(np.median([v.error for v in self.views])) if self.views else float("nan")
        head = "  reprojection error (px) per view" + ("   left   right" if self.stereo else "")
        lines.append(head + f"   (median {med:.3f})")
        width = max([len(v.name) for v in self.views] + [10])
        for v in self.views:
            errs = "  ".join(f"{e:6.3f}" for e in v.errors)
            tag = "  OUTLIER, dropped" if v.dropped else ("  OUTLIER" if v.outlier else "")
            lines.append(f"  {v.name:<{width}}  {errs}{tag}")
        if any(v.outlier and not v.dropped for v in self.views):
            lines.append("  (outliers kept; --drop-outliers recalibrates without them)")
        lines.append("")
        names = ["left camera", "right camera"] if self.stereo else ["camera"]
        for name, c in zip(names, self.cameras):
            K = c.K
            lines.append(f"{name}: fx {K[0, 0]:.2f}  fy {K[1, 1]:.2f}  cx {K[0, 2]:.2f}  cy {K[1, 2]:.2f}   "
                         f"rms {_fmt(c.rms)} px")
            lines.append("  dist (k1 k2 p1 p2 k3 ...): " + " ".join(f"{d:.5f}" for d in np.ravel(c.D)))
        if self.intrinsics_from:
            lines.append(f"  (intrinsics from {', '.join(self.intrinsics_from)})")
        if self.stereo:
            T = np.ravel(cal.T)
            rvec = cv2.Rodrigues(np.asarray(cal.R))[0].ravel()
            lines.append(f"stereo: rms {self.rms:.3f} px   baseline {cal.baseline_m * 1000:.2f} mm   "
                         f"T [{T[0]:.4f} {T[1]:.4f} {T[2]:.4f}] m   "
                         f"R (axis-angle) {np.degrees(np.linalg.norm(rvec)):.3f} deg")
            lines.append(f"rectified: f {cal.rectified_focal_px:.2f} px   baseline "
                         f"{cal.rectified_baseline_m * 1000:.2f} mm   mean |y_left - y_right| "
                         f"{_fmt(self.rectified_y_error_px)} px")
        else:
            lines.append(f"rms {self.rms:.3f} px")
        lines.append(f"flags: {' '.join(self.flags) if self.flags else '(none)'}")
        return "\n".join(lines)


def _f(x):
    return None if x is None or not np.isfinite(x) else float(x)


def _fmt(x):
    return "n/a" if x is None or not np.isfinite(x) else f"{x:.3f}"


def _outlier_mask(errors: Sequence[float], factor: float, min_px: float) -> np.ndarray:
    e = np.asarray(errors, float)
    if len(e) < 3:
        return np.zeros(len(e), bool)
    return e > max(factor * float(np.median(e)), min_px)


def _calib_flags(fix_aspect: bool, rational: bool, zero_tangent: bool) -> tuple[int, list[str]]:
    flags, names = 0, []
    for on, f, n in ((fix_aspect, cv2.CALIB_FIX_ASPECT_RATIO, "CALIB_FIX_ASPECT_RATIO"),
                     (rational, cv2.CALIB_RATIONAL_MODEL, "CALIB_RATIONAL_MODEL"),
                     (zero_tangent, cv2.CALIB_ZERO_TANGENT_DIST, "CALIB_ZERO_TANGENT_DIST")):
        if on:
            flags |= f
            names.append(n)
    return flags, names


def _model_flags(n_coeffs: int) -> int:
    """The distortion-model flags OpenCV needs to use ``n_coeffs`` coefficients (8: rational, 12: + thin prism,
    14: + tilted sensor)."""
    flags = 0
    if n_coeffs > 5:
        flags |= cv2.CALIB_RATIONAL_MODEL
    if n_coeffs > 8:
        flags |= cv2.CALIB_THIN_PRISM_MODEL
    if n_coeffs > 12:
        flags |= cv2.CALIB_TILTED_MODEL
    return flags


def _calibrate_camera(obj, img, size, flags) -> tuple[CameraCalibration, list[float]]:
    K0 = np.eye(3)  # with FIX_ASPECT_RATIO OpenCV keeps fx/fy of the guess: 1:1
    n_dist = 8 if flags & cv2.CALIB_RATIONAL_MODEL else 5  # with the rational model OpenCV returns 14 (6 zeros)
    D0 = np.zeros((1, n_dist))
    try:
        rms, K, D, _, _, _, _, per_view = cv2.calibrateCameraExtended(obj, img, size, K0, D0, flags=flags,
                                                                     criteria=_CALIB_CRITERIA)
    except cv2.error as exc:
        raise HandARError(f"calibration failed ({_cv_message(exc)}); add views with the board tilted in "
                          f"different directions") from None
    if not (np.all(np.isfinite(K)) and np.all(np.isfinite(D)) and np.isfinite(rms) and rms < MAX_RMS_PX):
        raise HandARError(f"calibration diverged (RMS {rms:.3g} px); check --cols/--rows/--square and add views "
                          f"with the board tilted in different directions")
    D = D.reshape(1, -1)[:, :n_dist]
    return CameraCalibration(K, D, size, float(rms)), [float(e) for e in np.ravel(per_view)]


def _fixed_camera_errors(obj, img, cam: CameraCalibration) -> tuple[float, list[float]]:
    """Per-view RMS of a camera whose intrinsics are known: pose by solvePnP, then reprojection."""
    errs, sq, n = [], 0.0, 0
    for o, p in zip(obj, img):
        ok, rvec, tvec = cv2.solvePnP(o, p, cam.K, cam.D)
        proj = cv2.projectPoints(o, rvec, tvec, cam.K, cam.D)[0]
        d2 = np.sum((proj.reshape(-1, 2) - p.reshape(-1, 2)) ** 2, axis=1)
        errs.append(float(np.sqrt(d2.mean())))
        sq += float(d2.sum())
        n += len(d2)
    return math.sqrt(sq / max(n, 1)), errs


def _cv_message(exc: cv2.error) -> str:
    msg = str(exc).strip().splitlines()
    return (msg[-1] if msg else "OpenCV error").strip()[:200]


def rectified_y_error(cal: StereoCalibration, left_points: Iterable[np.ndarray],
                      right_points: Iterable[np.ndarray]) -> float:
    """Mean |y_left - y_right| (px) of matching points after rectification (undistortPoints with R1/P1, R2/P2)."""
    dys = []
    for a, b in zip(left_points, right_points):
        ua = cv2.undistortPointsIter(a.reshape(-1, 1, 2).astype(np.float64), cal.K1, cal.D1, cal.R1, cal.P1,
                                     (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 40, 1e-9))
        ub = cv2.undistortPointsIter(b.reshape(-1, 1, 2).astype(np.float64), cal.K2, cal.D2, cal.R2, cal.P2,
                                     (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 40, 1e-9))
        dys.append(np.abs(ua[:, 0, 1] - ub[:, 0, 1]))
    return float(np.concatenate(dys).mean()) if dys else float("nan")


def _match_order(a: np.ndarray, b: np.ndarray, cols: int, rows: int) -> np.ndarray:
    """A chessboard's corners may come out rotated (180 degrees; also 90 for a square board) in one image of a
    pair. Both cameras see the board about the same way up, so reorder ``b`` so that its grid axes point like
    ``a``'s. Returns ``b`` reordered (N x 1 x 2)."""
    grid = np.arange(cols * rows).reshape(rows, cols)
    candidates = [grid, grid[::-1, ::-1]]
    if cols == rows:
        candidates += [np.rot90(grid, 1), np.rot90(grid, 3)]

    def axes(pts, g):
        p = pts.reshape(-1, 2)
        u = p[g[0, -1]] - p[g[0, 0]]
        v = p[g[-1, 0]] - p[g[0, 0]]
        return u / (np.linalg.norm(u) + 1e-12), v / (np.linalg.norm(v) + 1e-12)

    ua, va = axes(a, grid)
    best = max(candidates, key=lambda g: float(np.dot(axes(b, g)[0], ua) + np.dot(axes(b, g)[1], va)))
    return b.reshape(-1, 1, 2)[best.ravel()].copy()


def run_calibration(board_spec: BoardSpec, left_paths: Sequence[str], right_paths: Sequence[str] | None = None,
                    fix_aspect: bool = False, drop_outliers: bool = False, progress: Progress | None = None, *,
                    outlier_factor: float = 2.0, outlier_min_px: float = 0.5, rational: bool = False,
                    zero_tangent: bool = False, refine_stereo: bool = False, alpha: float = 0.0,
                    intrinsics: CameraCalibration | StereoCalibration | Sequence[CameraCalibration] | None = None,
                    intrinsics_from: list[str] | None = None, debug_dir: str | os.PathLike | None = None,
                    ) -> CalibrationResult:
    """Calibrate one camera (``right_paths=None``) or a stereo pair (images paired by position).

    ``progress(message)`` receives one line per image and per step. ``intrinsics``: known camera intrinsics to keep
    fixed (one camera: a CameraCalibration; a pair: a StereoCalibration or two CameraCalibrations) — then only
    the pair's extrinsics (or, for one camera, the per-view errors) are computed. Raises :class:`HandARError`
    for bad input (unreadable image, sizes differ, board never found, ...)."""
    say = progress or (lambda msg: None)
    if not isinstance(board_spec, BoardSpec):
        raise HandARError("board_spec must be a BoardSpec")
    left_paths = [os.fspath(p) for p in left_paths]
    right_paths = None if right_paths is None else [os.fspath(p) for p in right_paths]
    stereo = right_paths is not None
    if not left_paths:
        raise HandARError("no images given")
    if stereo and len(left_paths) != len(right_paths):
        raise HandARError(f"left/right counts differ: {len(left_paths)} left images, {len(right_paths)} right "
                          f"images (pairs are matched by sorted order)")
    detector = BoardDetector(board_spec)
    debug = Path(debug_dir) if debug_dir else None
    if debug:
        debug.mkdir(parents=True, exist_ok=True)

    # ---- detect
    size = None
    first = None
    views: list[View] = []
    rejected: list[tuple[str, str]] = []
    missing_pairs = 0
    total = len(left_paths)
    grays_for_debug = {}
    for i in range(total):
        paths = [left_paths[i]] + ([right_paths[i]] if stereo else [])
        dets = []
        for p in paths:
            gray = read_gray(p)
            shape = (gray.shape[1], gray.shape[0])
            if size is None:
                size, first = shape, p
            elif shape != size:
                raise HandARError(f"image sizes differ: {p} is {shape[0]}x{shape[1]}, {first} is "
                                  f"{size[0]}x{size[1]} (calibrate one resolution and orientation at a time)")
            det = detector.detect(gray)
            dets.append(det)
            say(f"[{i + 1}/{total}] {p}: " + (f"{len(det.ids)} corners" if det else "board not found"))
            if debug:
                _debug_corners(debug, p, gray, det, board_spec)
                if stereo:
                    grays_for_debug[p] = gray
        if any(d is None for d in dets):
            missing_pairs += 1
            for p, d in zip(paths, dets):
                rejected.append((p, "board not found" if d is None else "board not found in the other image"))
            continue
        if not stereo:
            d = dets[0]
            views.append(View(paths[0], None, detector.obj[d.ids], d.image_points, None))
            continue
        a, b = dets
        if board_spec.kind == "chessboard":
            pa = a.image_points
            pb = _match_order(pa, b.image_points, board_spec.cols, board_spec.rows)
            views.append(View(paths[0], paths[1], detector.obj, pa, pb))
        else:
            common, ia, ib = np.intersect1d(a.ids, b.ids, return_indices=True)
            if len(common) < MIN_CHARUCO_CORNERS or detector.board.checkCharucoCornersCollinear(
                    common.reshape(-1, 1).astype(np.int32)):
                missing_pairs += 1
                for p in paths:
                    rejected.append((p, f"only {len(common)} corners seen in both images"))
                continue
            views.append(View(paths[0], paths[1], detector.obj[common], a.image_points[ia], b.image_points[ib]))

    n_images = total * (2 if stereo else 1)
    if not views:
        raise HandARError(f"the board ({board_spec.describe()}) was not found in any of the {n_images} images; "
                          f"check --board, --cols and --rows (OpenCV counts: inner corners for a chessboard, "
                          f"squares for ChArUco)")
    if len(views) < MIN_VIEWS:
        raise HandARError(f"the board was found in only {len(views)} {'pairs' if stereo else 'images'}; at least "
                          f"{MIN_VIEWS} views are needed (better 10-20, the board tilted in different directions)")

    flags, flag_names = _calib_flags(fix_aspect, rational, zero_tangent)
    fixed = _normalise_intrinsics(intrinsics, stereo, size)

    def solve(active: list[View]):
        obj = [v.obj for v in active]
        cams, cam_errors = [], []
        sides = [[v.left_points for v in active]] + ([[v.right_points for v in active]] if stereo else [])
        for k, pts in enumerate(sides):
            if fixed is not None:
                rms_k, errs = _fixed_camera_errors(obj, pts, fixed[k])
                cams.append(CameraCalibration(fixed[k].K, fixed[k].D, size, rms_k))
            else:
                say(f"calibrating {'left ' if stereo and k == 0 else 'right ' if stereo else ''}camera "
                    f"from {len(active)} views")
                cam, errs = _calibrate_camera(obj, pts, size, flags)
                cams.append(cam)
            cam_errors.append(errs)
        if not stereo:
            return cams, None, cams[0].rms, [[e] for e in cam_errors[0]]
        say(f"stereo calibration from {len(active)} pairs")
        sflags = (cv2.CALIB_USE_INTRINSIC_GUESS | flags) if refine_stereo and fixed is None else cv2.CALIB_FIX_INTRINSIC
        c1, c2 = cams
        sflags |= _model_flags(max(c1.D.size, c2.D.size))  # else stereoCalibrate uses only 5 coefficients
        try:
            out = cv2.stereoCalibrateExtended(obj, sides[0], sides[1], c1.K.copy(), c1.D.copy(), c2.K.copy(),
                                              c2.D.copy(), size, None, None, flags=sflags, criteria=_CALIB_CRITERIA)
        except cv2.error as exc:
            raise HandARError(f"stereo calibration failed ({_cv_message(exc)})") from None
        rms, K1, D1, K2, D2, R, T, E, F = out[:9]
        D1 = D1.reshape(1, -1)[:, :c1.D.size]  # OpenCV pads to 14 with the rational model
        D2 = D2.reshape(1, -1)[:, :c2.D.size]
        per_view = np.asarray(out[11]).reshape(-1, 2)
        if not (np.all(np.isfinite(T)) and np.linalg.norm(T) > 0 and np.isfinite(rms) and rms < MAX_RMS_PX):
            raise HandARError(f"stereo calibration diverged (RMS {rms:.3g} px); check that the left and right images "
                              f"are paired correctly and were taken at the same moment")
        if refine_stereo and fixed is None:
            cams = [CameraCalibration(K1, D1, size, c1.rms), CameraCalibration(K2, D2, size, c2.rms)]
        cal = StereoCalibration(K1, D1, K2, D2, R, T, size, E=E, F=F, rms=float(rms))
        cal.rectify(alpha=alpha)
        return cams, cal, float(rms), per_view.tolist()

    cams, cal, rms, per_view = solve(views)
    for v, e in zip(views, per_view):
        v.errors = [float(x) for x in e]
    mask = _outlier_mask([v.error for v in views], outlier_factor, outlier_min_px)
    for v, m in zip(views, mask):
        v.outlier = bool(m)
    if drop_outliers and mask.any():
        keep = [v for v in views if not v.outlier]
        if len(keep) < MIN_VIEWS:
            say(f"not dropping {int(mask.sum())} outlier view(s): fewer than {MIN_VIEWS} views would remain")
        else:
            for v in views:
                if v.outlier:
                    v.dropped = True
                    say(f"dropping outlier view {v.name} ({v.error:.3f} px)")
                    rejected.append((v.left, f"outlier ({v.error:.3f} px)"))
                    if v.right:
                        rejected.append((v.right, f"outlier ({v.error:.3f} px)"))
            cams, cal, rms, per_view = solve(keep)
            for v, e in zip(keep, per_view):
                v.errors = [float(x) for x in e]
    used = [v for v in views if not v.dropped]
    if stereo:
        calibration = cal
        ry = rectified_y_error(cal, [v.left_points for v in used], [v.right_points for v in used])
    else:
        calibration = cams[0]
        ry = None
    names = list(flag_names)
    if stereo:
        refined = refine_stereo and fixed is None
        names.append("stereo:CALIB_USE_INTRINSIC_GUESS" if refined else "stereo:CALIB_FIX_INTRINSIC")
    result = CalibrationResult(calibration, board_spec, cams, views, rejected, float(rms), names, ry,
                               intrinsics_from, missing_pairs)
    if debug and stereo:
        _debug_rectified(debug, cal, [(v.left, v.right) for v in used], grays_for_debug)
    say(f"done: rms {rms:.3f} px from {len(used)} {'pairs' if stereo else 'views'}")
    return result


def _normalise_intrinsics(intr, stereo, size):
    if intr is None:
        return None
    if isinstance(intr, StereoCalibration):
        cams = [intr.left, intr.right]
    elif isinstance(intr, CameraCalibration):
        cams = [intr]
    else:
        cams = list(intr)
    if stereo and len(cams) != 2:
        raise HandARError("a stereo pair needs intrinsics for both cameras (a stereo file, or two camera files)")
    if not stereo:
        cams = cams[:1]
    for c in cams:
        if tuple(int(v) for v in c.image_size) != tuple(size):
            raise HandARError(f"the intrinsics are for {c.image_size[0]}x{c.image_size[1]} images, these images "
                              f"are {size[0]}x{size[1]}")
    return cams


# --------------------------------------------------------------------------------------------------- debug output
def _debug_corners(folder: Path, path: str, gray, det: Detection | None, spec: BoardSpec):
    vis = cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)
    if det is not None:
        if spec.kind == "chessboard":
            cv2.drawChessboardCorners(vis, (spec.cols, spec.rows), det.image_points, True)
        else:
            cv2.aruco.drawDetectedCornersCharuco(vis, det.image_points, det.ids.reshape(-1, 1).astype(np.int32))
    else:
        cv2.putText(vis, "board not found", (10, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (0, 0, 255), 2)
    cv2.imwrite(str(folder / f"{Path(path).stem}_corners.jpg"), vis)


def _debug_rectified(folder: Path, cal: StereoCalibration, pairs, grays):
    (m1x, m1y), (m2x, m2y) = cal.rectify_maps()
    for lp, rp in pairs:
        gl, gr = grays.get(lp), grays.get(rp)
        if gl is None or gr is None:
            continue
        rl = cv2.remap(gl, m1x, m1y, cv2.INTER_LINEAR)
        rr = cv2.remap(gr, m2x, m2y, cv2.INTER_LINEAR)
        vis = cv2.cvtColor(np.hstack([rl, rr]), cv2.COLOR_GRAY2BGR)
        for y in range(0, vis.shape[0], 24):
            cv2.line(vis, (0, y), (vis.shape[1] - 1, y), (0, 255, 0), 1)
        cv2.imwrite(str(folder / f"{Path(lp).stem}_rectified.jpg"), vis)


# ------------------------------------------------------------------------------------------ synthetic board views
def render_board_view(spec: BoardSpec, K: np.ndarray, D: np.ndarray | None, rvec, tvec, image_size,
                      px_per_square: int = 100, supersample: int = 2, background: int = 128,
                      noise_sigma: float = 0.0, blur_sigma: float = 0.0, seed: int = 0) -> np.ndarray:
    """Photograph a printed board synthetically: the board image (``spec.board_image``) as a textured plane at
    pose (rvec, tvec) (board frame -> camera frame, metres) seen by a camera with intrinsics K and distortion D.
    Rendered ``supersample`` times larger and area-averaged down (anti-aliasing). Returns uint8 gray. For tests,
    demos and benchmarks: the ground truth is exactly (K, D)."""
    w, h = (int(v) for v in image_size)
    s = int(supersample)
    K = np.asarray(K, np.float64)
    Ks = K.copy()
    Ks[:2] *= s
    Ks[0, 2] = s * K[0, 2] + (s - 1) / 2.0  # pixel centres: u_s = s*u + (s-1)/2
    Ks[1, 2] = s * K[1, 2] + (s - 1) / 2.0
    Dz = np.zeros(5) if D is None else np.asarray(D, np.float64).ravel()
    tex, origin_px = spec.board_image(px_per_square)
    mpp = spec.square / px_per_square  # metres per texture pixel
    norm = _pixel_rays(Ks, Dz, w * s, h * s)
    R = cv2.Rodrigues(np.asarray(rvec, np.float64).reshape(3, 1))[0]
    t = np.asarray(tvec, np.float64).ravel()
    Hn = np.column_stack([R[:, 0], R[:, 1], t])  # board (X, Y, 1) -> normalised camera ray
    Hinv = np.linalg.inv(Hn)
    rays = np.column_stack([norm, np.ones(len(norm))])
    bx = rays @ Hinv.T
    # a ray hits the plane in front of the camera when the depth lambda = 1 / bx[:, 2] > 0
    valid = bx[:, 2] > 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        X = bx[:, 0] / bx[:, 2]
        Y = bx[:, 1] / bx[:, 2]
    mapx = np.where(valid, X / mpp + origin_px - 0.5, -10).astype(np.float32).reshape(h * s, w * s)
    mapy = np.where(valid, Y / mpp + origin_px - 0.5, -10).astype(np.float32).reshape(h * s, w * s)
    big = cv2.remap(tex, mapx, mapy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=background)
    img = cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA) if s > 1 else big
    img = img.astype(np.float32)
    if blur_sigma > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_sigma)
    if noise_sigma > 0:
        img += np.random.default_rng(seed).normal(0, noise_sigma, img.shape).astype(np.float32)
    return np.clip(img + 0.5, 0, 255).astype(np.uint8)


_RAY_CACHE: dict = {}


def _pixel_rays(K, D, w, h) -> np.ndarray:
    """Normalised, undistorted coordinates of every pixel centre (h*w x 2), cached per camera."""
    key = (K.tobytes(), D.tobytes(), w, h)
    if key not in _RAY_CACHE:
        ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
        pix = np.stack([xs.ravel(), ys.ravel()], 1).reshape(-1, 1, 2)
        while len(_RAY_CACHE) >= 2:  # a stereo pair's two cameras
            _RAY_CACHE.pop(next(iter(_RAY_CACHE)))
        _RAY_CACHE[key] = cv2.undistortPointsIter(
            pix, K, D, None, None, (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 30, 1e-10)).reshape(-1, 2)
    return _RAY_CACHE[key]


def board_pose(spec: BoardSpec, distance: float, rx_deg: float, ry_deg: float, rz_deg: float = 0.0,
               offset=(0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """A pose (rvec, tvec) that puts the board's centre at (offset x, offset y, distance) in the camera frame,
    tilted by rx, ry and rolled by rz (degrees)."""
    if spec.kind == "chessboard":
        cx, cy = (spec.cols - 1) * spec.square / 2, (spec.rows - 1) * spec.square / 2
    else:
        cx, cy = spec.cols * spec.square / 2, spec.rows * spec.square / 2
    rx, ry, rz = np.radians([rx_deg, ry_deg, rz_deg])
    Rx = cv2.Rodrigues(np.array([rx, 0, 0]))[0]
    Ry = cv2.Rodrigues(np.array([0, ry, 0]))[0]
    Rz = cv2.Rodrigues(np.array([0, 0, rz]))[0]
    R = Rx @ Ry @ Rz
    t = np.array([offset[0], offset[1], distance]) - R @ np.array([cx, cy, 0.0])
    return cv2.Rodrigues(R)[0].ravel(), t
