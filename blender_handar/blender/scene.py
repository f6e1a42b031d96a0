"""Scene set-up for synthetic stereo renders: render settings, the stereo rig's cameras, lights, distractors.

The Blender world frame IS the left camera's OpenCV frame (x right, y down, z forward, metres): hand meshes are
placed with ``camera_from_palm`` directly, and each camera's ``matrix_world`` comes from
:func:`blender_handar.axes.blender_camera_matrix_world` (the one documented place for the axis change).
"""

from __future__ import annotations

import math
import os

import numpy as np

from .. import axes


def reset():
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    return bpy.context.scene


def engine_id(engine: str) -> str:
    return {"workbench": "BLENDER_WORKBENCH", "cycles": "CYCLES", "eevee": "BLENDER_EEVEE"}[engine]


def configure_render(scene, engine: str, size: tuple[int, int], cycles_samples: int = 16, seed: int = 0):
    scene.render.engine = engine_id(engine)
    scene.render.resolution_x, scene.render.resolution_y = int(size[0]), int(size[1])
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = True
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGBA"
    scene.render.image_settings.color_depth = "8"
    scene.render.image_settings.compression = 0
    scene.render.use_compositing = False
    scene.render.use_sequencer = False
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.display_settings.display_device = "sRGB"
    if engine == "cycles":
        scene.cycles.device = "CPU"
        scene.cycles.samples = int(cycles_samples)
        scene.cycles.use_denoising = False
        scene.cycles.seed = int(seed)
        scene.cycles.max_bounces = 4
        try:
            scene.render.threads_mode = "FIXED"
            scene.render.threads = 2
        except AttributeError:
            pass
    if engine == "eevee":
        try:
            scene.eevee.taa_render_samples = 16
        except AttributeError:
            pass


def set_workbench_beauty(scene, studio_light: str = "studio.sl", rotate_z: float = 0.0, aa: str = "8",
                         shadows: bool = False, cavity: bool = False):
    sh = scene.display.shading
    sh.light = "STUDIO"
    try:
        sh.studio_light = studio_light
    except TypeError:
        pass
    sh.studiolight_rotate_z = rotate_z
    sh.color_type = "VERTEX"
    sh.show_specular_highlight = True
    sh.show_cavity = cavity
    if cavity:
        sh.cavity_type = "WORLD"
        sh.cavity_ridge_factor = 0.3
        sh.cavity_valley_factor = 1.0
    sh.show_shadows = shadows
    if shadows:
        sh.shadow_intensity = 0.35
        scene.display.light_direction = (0.45, 0.55, 0.7)
        scene.display.shadow_shift = 0.05
    sh.show_object_outline = False
    sh.show_backface_culling = False
    scene.display.render_aa = aa


def set_workbench_ids(scene):
    sh = scene.display.shading
    sh.light = "FLAT"
    sh.color_type = "OBJECT"
    sh.show_specular_highlight = False
    sh.show_shadows = False
    sh.show_cavity = False
    scene.display.render_aa = "OFF"


def add_camera(scene, name: str, K: np.ndarray, size: tuple[int, int], camera_from_world: np.ndarray):
    import bpy
    from mathutils import Matrix

    cam = bpy.data.cameras.new(name)
    intr = axes.blender_camera_intrinsics(K, size)
    cam.sensor_fit = intr["sensor_fit"]
    cam.sensor_width = intr["sensor_width"]
    cam.lens = intr["lens"]
    cam.shift_x, cam.shift_y = intr["shift_x"], intr["shift_y"]
    cam.clip_start, cam.clip_end = 0.02, 50.0
    ob = bpy.data.objects.new(name, cam)
    scene.collection.objects.link(ob)
    ob.matrix_world = Matrix(axes.blender_camera_matrix_world(camera_from_world).tolist())
    scene.render.pixel_aspect_x = intr["pixel_aspect_x"]
    scene.render.pixel_aspect_y = intr["pixel_aspect_y"]
    return ob


def add_lights(scene, rng: np.random.Generator, strength: float = 1.0):
    """Key, fill and rim area lights for Cycles/Eevee (world = left camera frame, y down)."""
    import bpy
    from mathutils import Vector

    world = bpy.data.worlds.new("world")
    scene.world = world
    world.color = (0.25, 0.25, 0.25)
    try:
        world.use_nodes = True
        bg = world.node_tree.nodes.get("Background")
        if bg is not None:
            bg.inputs["Color"].default_value = (0.5, 0.5, 0.5, 1)
            bg.inputs["Strength"].default_value = 0.35 * strength
    except AttributeError:
        pass
    spots = [((-0.5, -0.6, -0.1), 5.0), ((0.7, -0.1, 0.0), 2.0), ((0.1, -0.5, 1.2), 1.5)]
    for i, (pos, power) in enumerate(spots):
        light = bpy.data.lights.new(f"light{i}", "AREA")
        light.energy = power * strength * float(rng.uniform(0.7, 1.3))
        light.size = 0.5
        ob = bpy.data.objects.new(f"light{i}", light)
        scene.collection.objects.link(ob)
        p = Vector(pos) + Vector(rng.uniform(-0.15, 0.15, 3).tolist())
        ob.location = p
        target = Vector((0.0, 0.0, 0.5))
        ob.rotation_euler = (p - target).to_track_quat("Z", "Y").to_euler()


def add_face_distractor(scene, material_skin, material_dark, centre, scale: float = 1.0, skin_srgb=(0.8, 0.6, 0.5),
                        dark_srgb=(0.08, 0.06, 0.05)):
    """A face-like skin-coloured ellipsoid with dark eye spots, a brow line and a mouth, facing the camera."""
    import bpy
    from mathutils import Matrix

    obs = []
    c = np.asarray(centre, np.float64)
    me = bpy.data.meshes.new("face")
    _uv_sphere(me, 24, 16)
    head = bpy.data.objects.new("face", me)
    head.data.materials.append(material_skin)
    head.matrix_world = Matrix.Translation(c.tolist()) @ Matrix.Diagonal((0.075 * scale, 0.105 * scale,
                                                                           0.085 * scale, 1.0))
    scene.collection.objects.link(head)
    obs.append(head)
    for name, off, sz in (("eye_l", (-0.03, -0.02, -0.075), (0.013, 0.007, 0.006)),
                          ("eye_r", (0.03, -0.02, -0.075), (0.013, 0.007, 0.006)),
                          ("brow_l", (-0.03, -0.038, -0.072), (0.017, 0.003, 0.004)),
                          ("brow_r", (0.03, -0.038, -0.072), (0.017, 0.003, 0.004)),
                          ("mouth", (0.0, 0.05, -0.07), (0.022, 0.005, 0.006)),
                          ("hair", (0.0, -0.062, 0.03), (0.079, 0.052, 0.072))):
        me = bpy.data.meshes.new(name)
        _uv_sphere(me, 16, 10)
        ob = bpy.data.objects.new(name, me)
        ob.data.materials.append(material_dark)
        pos = c + np.asarray(off) * scale
        ob.matrix_world = Matrix.Translation(pos.tolist()) @ Matrix.Diagonal((*(np.asarray(sz) * scale), 1.0))
        scene.collection.objects.link(ob)
        obs.append(ob)
    from .hand_model import set_vertex_colors

    for ob in obs:
        for p in ob.data.polygons:
            p.use_smooth = True
        set_vertex_colors(ob, np.asarray(skin_srgb if ob is head else dark_srgb, np.float64))
    return obs


def _uv_sphere(me, nu: int, nv: int):
    verts = [(0.0, 0.0, -1.0)]
    for i in range(1, nv):
        v = -math.pi / 2 + math.pi * i / nv
        for j in range(nu):
            u = 2 * math.pi * j / nu
            verts.append((math.cos(v) * math.cos(u), math.cos(v) * math.sin(u), math.sin(v)))
    verts.append((0.0, 0.0, 1.0))
    faces = []
    for j in range(nu):
        faces.append((0, 1 + (j + 1) % nu, 1 + j))
    for i in range(nv - 2):
        a, b = 1 + i * nu, 1 + (i + 1) * nu
        for j in range(nu):
            faces.append((a + j, a + (j + 1) % nu, b + (j + 1) % nu, b + j))
    top = len(verts) - 1
    a = 1 + (nv - 2) * nu
    for j in range(nu):
        faces.append((a + j, a + (j + 1) % nu, top))
    me.from_pydata(verts, [], faces)
    me.update()


def render_to(scene, camera, path: str):
    """Render the scene from ``camera`` into an RGBA PNG at ``path``; returns the image as a uint8 BGRA array."""
    import bpy
    import cv2

    scene.camera = camera
    scene.render.filepath = path
    bpy.ops.render.render(write_still=True)
    img = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    os.remove(path)
    if img is None:
        raise RuntimeError(f"Blender did not write {path}")
    if img.ndim == 2 or img.shape[2] == 3:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGRA if img.ndim == 2 else cv2.COLOR_BGR2BGRA)
    return img
