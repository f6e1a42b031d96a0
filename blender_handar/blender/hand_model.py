"""A procedural articulated hand as a Blender mesh object. The geometry comes from :mod:`..synth_gt` (numpy), so the
rendered surface and the ground truth share their numbers; per frame only the vertex coordinates change."""

from __future__ import annotations

import numpy as np


def srgb_to_linear(c):
    c = np.asarray(c, np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


COLOR_ATTRIBUTE = "handar_color"


def make_material(name: str, srgb, roughness: float = 0.5, subsurface: float = 0.0, vertex_color: bool = False):
    """A material; with ``vertex_color`` its base colour comes from the mesh's per-vertex colour attribute (Cycles
    and Eevee; Workbench shows that attribute with shading colour type VERTEX)."""
    import bpy

    mat = bpy.data.materials.new(name)
    lin = srgb_to_linear(srgb)
    mat.diffuse_color = (*lin, 1.0)
    mat.roughness = roughness
    try:
        mat.use_nodes = True
    except AttributeError:
        pass
    nt = mat.node_tree
    if nt is not None:
        bsdf = next((n for n in nt.nodes if n.type == "BSDF_PRINCIPLED"), None)
        if bsdf is not None:
            bsdf.inputs["Base Color"].default_value = (*lin, 1.0)
            bsdf.inputs["Roughness"].default_value = roughness
            if vertex_color:
                attr = nt.nodes.new("ShaderNodeAttribute")
                attr.attribute_name = COLOR_ATTRIBUTE
                nt.links.new(attr.outputs["Color"], bsdf.inputs["Base Color"])
            if subsurface > 0 and "Subsurface Weight" in bsdf.inputs:
                bsdf.inputs["Subsurface Weight"].default_value = subsurface
                bsdf.inputs["Subsurface Radius"].default_value = (1.0, 0.35, 0.2)
                bsdf.inputs["Subsurface Scale"].default_value = 0.004
    return mat


def set_material_color(mat, srgb):
    lin = srgb_to_linear(srgb)
    mat.diffuse_color = (*lin, 1.0)
    nt = mat.node_tree
    if nt is not None:
        for n in nt.nodes:
            if n.type == "BSDF_PRINCIPLED":
                n.inputs["Base Color"].default_value = (*lin, 1.0)


def create_hand_object(name: str, verts: np.ndarray, faces, mats, materials, subdiv: int = 1):
    """A mesh object with fixed topology; move it with :func:`update_hand_object`."""
    import bpy

    me = bpy.data.meshes.new(name)
    me.from_pydata([tuple(v) for v in verts], [], [tuple(f) for f in faces])
    me.polygons.foreach_set("material_index", np.asarray(mats, np.int32))
    me.polygons.foreach_set("use_smooth", np.ones(len(faces), bool))
    me.update()
    ob = bpy.data.objects.new(name, me)
    for m in materials:
        ob.data.materials.append(m)
    bpy.context.scene.collection.objects.link(ob)
    if subdiv > 0:
        mod = ob.modifiers.new("subdiv", "SUBSURF")
        mod.levels = subdiv
        mod.render_levels = subdiv
    return ob


def set_vertex_colors(ob, srgb_per_vertex: np.ndarray):
    """Write per-vertex sRGB colours (N x 3 or a single RGB for all) into the mesh's colour attribute."""
    me = ob.data
    n = len(me.vertices)
    c = np.asarray(srgb_per_vertex, np.float64)
    if c.ndim == 1:
        c = np.tile(c, (n, 1))
    rgba = np.ones((n, 4), np.float32)
    rgba[:, :3] = srgb_to_linear(c)
    attr = me.color_attributes.get(COLOR_ATTRIBUTE)
    if attr is None:
        attr = me.color_attributes.new(COLOR_ATTRIBUTE, "FLOAT_COLOR", "POINT")
        me.color_attributes.active_color = attr
        try:
            me.color_attributes.render_color_index = me.color_attributes.active_color_index
        except AttributeError:
            pass
    attr.data.foreach_set("color", rgba.ravel())
    me.update()


def update_hand_object(ob, verts_world: np.ndarray):
    me = ob.data
    v = np.asarray(verts_world, np.float32).reshape(-1)
    if len(v) != len(me.vertices) * 3:
        raise ValueError("vertex count changed; the hand topology must stay fixed")
    me.vertices.foreach_set("co", v)
    me.update()
