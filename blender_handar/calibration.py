"""Camera calibration data: one camera or a stereo pair, read and written as OpenCV FileStorage YAML.

Keys (a file written by any OpenCV program with these keys is read too):

=============  ==========================================================================================
one camera     ``K`` (3x3), ``D`` (1xN distortion, OpenCV order k1 k2 p1 p2 k3 ...), ``image_size`` (1x2 int
               [width, height]), optional ``rms``
stereo pair    ``K1 D1 K2 D2`` (left, right intrinsics), ``R T`` (right camera from left camera:
               x_right = R x_left + T, metres), ``E F``, rectification ``R1 R2 P1 P2 Q``, ``image_size``,
               optional ``rms``
=============  ==========================================================================================

Aliases accepted on read: ``camera_matrix``/``distortion_coefficients`` (OpenCV's calibration sample),
``M1``/``M2`` (OpenCV's stereo sample), ``image_width``/``image_height``.
All lengths are metres, the camera axes are OpenCV's (x right, y down, z forward).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import cv2
import numpy as np

from .errors import HandARError
from .fileio import atomic_path


@dataclasses.dataclass
class CameraCalibration:
    K: np.ndarray
    D: np.ndarray
    image_size: tuple[int, int]  # (width, height)
    rms: float | None = None

    def undistort_maps(self, alpha: float = 0.0):
        w, h = self.image_size
        newK, _ = cv2.getOptimalNewCameraMatrix(self.K, self.D, (w, h), alpha)
        return cv2.initUndistortRectifyMap(self.K, self.D, None, newK, (w, h), cv2.CV_16SC2), newK

    def save(self, path: str | os.PathLike) -> None:
        with _writer(path) as fs:
            fs.write("K", np.asarray(self.K, np.float64))
            fs.write("D", np.asarray(self.D, np.float64).reshape(1, -1))
            fs.write("image_size", np.array([list(self.image_size)], np.int32))
            if self.rms is not None:
                fs.write("rms", float(self.rms))


@dataclasses.dataclass
class StereoCalibration:
    K1: np.ndarray
    D1: np.ndarray
    K2: np.ndarray
    D2: np.ndarray
    R: np.ndarray
    T: np.ndarray
    image_size: tuple[int, int]  # (width, height)
    E: np.ndarray | None = None
    F: np.ndarray | None = None
    R1: np.ndarray | None = None
    R2: np.ndarray | None = None
    P1: np.ndarray | None = None
    P2: np.ndarray | None = None
    Q: np.ndarray | None = None
    rms: float | None = None

    def __post_init__(self):
        self.T = np.asarray(self.T, np.float64).reshape(3, 1)
        self.R = np.asarray(self.R, np.float64).reshape(3, 3)
        if self.E is None or self.F is None:
            tx = np.array([[0, -self.T[2, 0], self.T[1, 0]], [self.T[2, 0], 0, -self.T[0, 0]],
                           [-self.T[1, 0], self.T[0, 0], 0]])
            self.E = tx @ self.R
            self.F = np.linalg.inv(self.K2).T @ self.E @ np.linalg.inv(self.K1)
        if any(m is None for m in (self.R1, self.R2, self.P1, self.P2, self.Q)):
            self.rectify()

    @property
    def baseline_m(self) -> float:
        return float(np.linalg.norm(self.T))

    @property
    def left(self) -> CameraCalibration:
        return CameraCalibration(self.K1, self.D1, self.image_size)

    @property
    def right(self) -> CameraCalibration:
        return CameraCalibration(self.K2, self.D2, self.image_size)

    def rectify(self, alpha: float = 0.0) -> None:
        """(Re)compute R1 R2 P1 P2 Q with ``cv2.stereoRectify`` (zero disparity at infinity)."""
        self.R1, self.R2, self.P1, self.P2, self.Q, _, _ = cv2.stereoRectify(
            self.K1, self.D1, self.K2, self.D2, tuple(int(v) for v in self.image_size), self.R, self.T,
            flags=cv2.CALIB_ZERO_DISPARITY, alpha=alpha)

    def rectify_maps(self, m1type=cv2.CV_16SC2):
        """``((map1x, map1y), (map2x, map2y))`` for ``cv2.remap``; compute once per session."""
        size = tuple(int(v) for v in self.image_size)
        left = cv2.initUndistortRectifyMap(self.K1, self.D1, self.R1, self.P1, size, m1type)
        right = cv2.initUndistortRectifyMap(self.K2, self.D2, self.R2, self.P2, size, m1type)
        return left, right

    @property
    def rectified_focal_px(self) -> float:
        return float(self.P1[0, 0])

    @property
    def rectified_baseline_m(self) -> float:
        """Baseline along the rectified x axis (P2[0,3] = -f * B)."""
        return float(-self.P2[0, 3] / self.P2[0, 0])

    @classmethod
    def rectified_identity(cls, K: np.ndarray, baseline_m: float, image_size: tuple[int, int]) -> "StereoCalibration":
        """A pair that is already rectified: identical K, no distortion, R = I, T = (-baseline, 0, 0)."""
        K = np.asarray(K, np.float64)
        return cls(K, np.zeros((1, 5)), K.copy(), np.zeros((1, 5)), np.eye(3),
                   np.array([[-baseline_m], [0.0], [0.0]]), image_size)

    def is_rectified(self, tol: float = 1e-9) -> bool:
        return (np.allclose(self.K1, self.K2, atol=tol) and not np.any(self.D1) and not np.any(self.D2)
                and np.allclose(self.R, np.eye(3), atol=tol) and abs(self.T[1, 0]) < tol and abs(self.T[2, 0]) < tol)

    def save(self, path: str | os.PathLike) -> None:
        with _writer(path) as fs:
            for key in ("K1", "D1", "K2", "D2", "R", "T", "E", "F", "R1", "R2", "P1", "P2", "Q"):
                value = np.asarray(getattr(self, key), np.float64)
                if key in ("D1", "D2"):
                    value = value.reshape(1, -1)
                fs.write(key, value)
            fs.write("image_size", np.array([list(self.image_size)], np.int32))
            if self.rms is not None:
                fs.write("rms", float(self.rms))


class _writer:
    """cv2.FileStorage for writing, atomically (temporary file + rename)."""

    def __init__(self, path):
        self.path = Path(path)
        if self.path.suffix.lower() not in (".yml", ".yaml", ".xml", ".json"):
            raise HandARError(f"{self.path}: calibration files must end in .yml, .yaml, .xml or .json")

    def __enter__(self):
        self._ctx = atomic_path(self.path)
        tmp = self._ctx.__enter__()
        self.fs = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE)
        if not self.fs.isOpened():
            self._ctx.__exit__(None, None, None)
            raise HandARError(f"cannot write {self.path}")
        self.fs.write("format", "handar-calibration")
        return self.fs

    def __exit__(self, *exc):
        self.fs.release()
        return self._ctx.__exit__(*exc)


def _read_mat(fs, *names):
    """The first present key among ``names`` as a float64 array: an !!opencv-matrix, a plain sequence (``[640, 480]``
    or nested ``[[...], [...]]``) or a number. A value that is none of these reads as a 1x1 NaN, which the shape
    checks reject with a one-line message. None if no key is present."""
    for name in names:
        node = fs.getNode(name)
        if node.empty():
            continue
        if node.isMap():
            try:
                m = node.mat()
            except cv2.error:
                m = None
            return _BAD if m is None else np.asarray(m, np.float64)
        if node.isSeq():
            return _read_seq(node)
        if node.isReal() or node.isInt():
            return np.array([[node.real()]])
        return _BAD
    return None


_BAD = np.full((1, 1), np.nan)


def _read_seq(node) -> np.ndarray:
    items = [node.at(i) for i in range(node.size())]
    if items and all(it.isReal() or it.isInt() for it in items):
        return np.array([[it.real() for it in items]], np.float64)
    if items and all(it.isSeq() for it in items):
        rows = [_read_seq(it) for it in items]
        if all(r.shape == rows[0].shape and r.shape[0] == 1 for r in rows):
            return np.vstack(rows)
    return _BAD


def _read_size(fs, path) -> tuple[int, int]:
    m = _read_mat(fs, "image_size", "imageSize")
    size = None
    if m is not None and m.size >= 2 and np.all(np.isfinite(m.ravel()[:2])):
        size = int(round(m.ravel()[0])), int(round(m.ravel()[1]))
    else:
        w, h = fs.getNode("image_width"), fs.getNode("image_height")
        if not w.empty() and not h.empty():
            size = int(w.real()), int(h.real())
    if size is not None:
        if size[0] <= 0 or size[1] <= 0:
            raise HandARError(f"{path}: image_size must be two positive integers [width, height], got {list(size)}")
        return size
    raise HandARError(f"{path}: calibration file has no image_size (1x2 [width, height])")


def load_calibration(path: str | os.PathLike) -> CameraCalibration | StereoCalibration:
    """Read a calibration file: a :class:`StereoCalibration` if it has a pair's keys, else a
    :class:`CameraCalibration`. Raises :class:`HandARError` with one line for a missing or corrupt file."""
    path = Path(path)
    if not path.is_file():
        raise HandARError(f"calibration file not found: {path}")
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError):  # a parse error surfaces as SystemError in the Python bindings
        raise HandARError(f"{path}: not a readable OpenCV YAML/XML calibration file (corrupt or not "
                          f"FileStorage format)") from None
    if not fs.isOpened():
        raise HandARError(f"{path}: not a readable OpenCV YAML/XML calibration file")
    try:
        K1 = _read_mat(fs, "K1", "M1")
        if K1 is not None:
            mats = {k: _read_mat(fs, k, alias) for k, alias in
                    (("K2", "M2"), ("D1", "D1"), ("D2", "D2"), ("R", "R"), ("T", "T"))}
            missing = [k for k, v in mats.items() if v is None]
            if missing:
                raise HandARError(f"{path}: stereo calibration lacks {', '.join(missing)}")
            extra = {k: _read_mat(fs, k) for k in ("E", "F", "R1", "R2", "P1", "P2", "Q")}
            rms = _read_mat(fs, "rms")
            _check_matrix(path, "K1", K1, (3, 3))
            _check_matrix(path, "K2", mats["K2"], (3, 3))
            _check_matrix(path, "R", mats["R"], (3, 3))
            _check_matrix(path, "T", mats["T"].reshape(-1, 1) if mats["T"].size == 3 else mats["T"], (3, 1))
            mats["D1"] = _check_dist(path, "D1", mats["D1"])
            mats["D2"] = _check_dist(path, "D2", mats["D2"])
            for k, shape in (("E", (3, 3)), ("F", (3, 3)), ("R1", (3, 3)), ("R2", (3, 3)), ("P1", (3, 4)),
                             ("P2", (3, 4)), ("Q", (4, 4))):
                if extra[k] is not None:
                    _check_matrix(path, k, extra[k], shape)
            return StereoCalibration(K1=K1, image_size=_read_size(fs, path),
                                     rms=None if rms is None else float(rms.ravel()[0]), **mats, **extra)
        K = _read_mat(fs, "K", "camera_matrix", "cameraMatrix")
        if K is None:
            raise HandARError(f"{path}: no camera matrix (K, or K1/K2 for a stereo pair) in calibration file")
        _check_matrix(path, "K", K, (3, 3))
        D = _read_mat(fs, "D", "distortion_coefficients", "dist_coeffs", "distCoeffs")
        rms = _read_mat(fs, "rms", "avg_reprojection_error")
        return CameraCalibration(K, np.zeros((1, 5)) if D is None else _check_dist(path, "D", D),
                                 _read_size(fs, path), None if rms is None else float(rms.ravel()[0]))
    finally:
        fs.release()


def load_stereo(path: str | os.PathLike) -> StereoCalibration:
    cal = load_calibration(path)
    if not isinstance(cal, StereoCalibration):
        raise HandARError(f"{path}: a stereo calibration (K1, D1, K2, D2, R, T) is needed, this file has one camera")
    return cal


def _check_matrix(path, name, m, shape):
    if m.shape != shape or not np.all(np.isfinite(m)):
        raise HandARError(f"{path}: {name} must be a finite {shape[0]}x{shape[1]} matrix")


def _check_dist(path, name, d):
    d = np.asarray(d, np.float64).reshape(1, -1)
    if d.size not in (4, 5, 8, 12, 14) or not np.all(np.isfinite(d)):
        raise HandARError(f"{path}: {name} must hold 4, 5, 8, 12 or 14 finite distortion coefficients "
                          f"(has {d.size})")
    return d
