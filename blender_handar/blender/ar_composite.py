"""Render AR content on the tracked palm with Blender and composite it over the camera frames.

The Blender world is the palm frame: a camera whose ``matrix_world`` comes from the tracked ``camera_from_palm``
(through :mod:`blender_handar.axes`, the one place that converts axes) sees whatever sits around the world origin
exactly where the palm is in the left camera image. Content is rendered with a transparent film (Workbench by
default, fast and deterministic) and alpha-composited over the left frame.

This is the offline-render path in its simplest form; the same camera conversion drives the live preview.
"""

from __future__ import annotations

import os
import tempfile

import numpy as np

from . import scene as S
from .synth import _quiet_stdout


def build_content(scene, size_m: float = 0.04):
    """Default AR content around the world origin (the palm centre): a small cube standing on the palm and a thin
    ring lying on it, coloured so they read clearly over skin."""
    import bpy

    mat = bpy.data.materials.new("HandAR cube")
    mat.diffuse_color = (0.10, 0.45, 0.95, 1.0)
    bpy.ops.mesh.primitive_cube_add(size=size_m, location=(0.0, 0.0, size_m / 2 + 0.002))
    cube = bpy.context.active_object
    cube.rotation_euler = (0.0, 0.0, 0.5)
    cube.data.materials.append(mat)
    ring_mat = bpy.data.materials.new("HandAR ring")
    ring_mat.diffuse_color = (0.95, 0.75, 0.10, 1.0)
    bpy.ops.mesh.primitive_torus_add(major_radius=size_m * 0.9, minor_radius=size_m * 0.08, location=(0, 0, 0.001))
    ring = bpy.context.active_object
    ring.data.materials.append(ring_mat)
    return [cube, ring]


def composite(background_bgr: np.ndarray, overlay_bgra: np.ndarray) -> np.ndarray:
    """Alpha-composite a BGRA render over a BGR frame of the same size."""
    alpha = overlay_bgra[:, :, 3:4].astype(np.float32) / 255.0
    out = background_bgr.astype(np.float32) * (1.0 - alpha) + overlay_bgra[:, :, :3].astype(np.float32) * alpha
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)


def render_ar_frames(calibration, frames, progress=None) -> list[np.ndarray]:
    """``frames``: iterable of ``(left_bgr, camera_from_palm or None)``. Returns the composited left frames (the
    frame itself where there is no pose). ``calibration`` gives the left camera's K and image size."""
    import bpy
    from mathutils import Matrix

    from .. import axes

    scene = S.reset()
    size = tuple(int(v) for v in calibration.image_size)
    S.configure_render(scene, "workbench", size)
    S.set_workbench_beauty(scene)
    scene.display.shading.color_type = "MATERIAL"
    camera = S.add_camera(scene, "HandAR camera", np.asarray(calibration.K1), size, np.eye(4))
    build_content(scene)
    out = []
    with tempfile.TemporaryDirectory(prefix="handar_ar_") as tmp:
        for i, (left, pose) in enumerate(frames):
            if pose is None:
                out.append(left.copy())
                continue
            camera.matrix_world = Matrix(axes.blender_camera_matrix_world(np.asarray(pose, float)).tolist())
            with _quiet_stdout():
                render = S.render_to(scene, camera, os.path.join(tmp, f"ar_{i:06d}.png"))
            out.append(composite(left, render))
            if progress:
                progress(i)
    return out


