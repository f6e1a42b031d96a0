"""The one place where OpenCV camera conventions meet Blender's.

Core convention (everything in :mod:`blender_handar` except this module's outputs): OpenCV camera axes, x right,
y down, z forward, metres. ``camera_from_palm`` (4x4) maps palm-frame points into the left camera frame.

Blender's camera looks down its local -Z with +Y up and +X right, so

    blender_camera_from_opencv_camera = diag(1, -1, -1)

The AR world in Blender *is* the palm frame (palm centre at the origin, +Z out of the palm, +Y towards the middle
finger), so content authored around the world origin sits on the palm, and the Blender camera's ``matrix_world``
is ``inverse(camera_from_palm) @ diag(1, -1, -1, 1)``.

Intrinsics map to a Blender camera with ``sensor_fit = 'HORIZONTAL'``: ``lens / sensor_width = fx / width``,
``shift_x = (width / 2 - cx) / width``, ``shift_y = (cy - height / 2) / width`` (Blender measures both shifts in
units of the fitted, horizontal, sensor size), and ``pixel_aspect_y / pixel_aspect_x = fx / fy``.
"""

from __future__ import annotations

import numpy as np

CV_TO_BLENDER_CAMERA = np.diag([1.0, -1.0, -1.0, 1.0])
"""4x4 change of basis between an OpenCV camera frame and a Blender camera's local frame (its own inverse)."""


def blender_camera_matrix_world(camera_from_world: np.ndarray) -> np.ndarray:
    """Blender camera ``matrix_world`` (4x4) for an OpenCV pose ``camera_from_world`` (4x4, e.g.
    ``camera_from_palm``)."""
    return np.linalg.inv(np.asarray(camera_from_world, np.float64)) @ CV_TO_BLENDER_CAMERA


def camera_from_world_from_blender(matrix_world: np.ndarray) -> np.ndarray:
    """Inverse of :func:`blender_camera_matrix_world`: OpenCV ``camera_from_world`` from a Blender camera's
    ``matrix_world``."""
    return np.linalg.inv(np.asarray(matrix_world, np.float64) @ CV_TO_BLENDER_CAMERA)


def blender_camera_intrinsics(K: np.ndarray, image_size: tuple[int, int], sensor_width_mm: float = 36.0) -> dict:
    """Blender camera data settings that reproduce the pinhole ``K`` at ``image_size`` (width, height)."""
    K = np.asarray(K, np.float64)
    w, h = image_size
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    return {
        "sensor_fit": "HORIZONTAL",
        "sensor_width": sensor_width_mm,
        "lens": fx * sensor_width_mm / w,
        "shift_x": (w / 2.0 - cx) / w,
        "shift_y": (cy - h / 2.0) / w,
        "resolution_x": int(w),
        "resolution_y": int(h),
        "pixel_aspect_x": 1.0 if fx >= fy else fy / fx,
        "pixel_aspect_y": fx / fy if fx >= fy else 1.0,
    }


def K_from_blender_intrinsics(lens: float, sensor_width: float, shift_x: float, shift_y: float,
                              image_size: tuple[int, int]) -> np.ndarray:
    """Inverse of :func:`blender_camera_intrinsics` for square pixels and a horizontal sensor fit."""
    w, h = image_size
    f = lens / sensor_width * w
    return np.array([[f, 0.0, w / 2.0 - shift_x * w], [0.0, f, h / 2.0 + shift_y * w], [0.0, 0.0, 1.0]])
