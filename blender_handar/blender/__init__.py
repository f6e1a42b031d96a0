"""Blender scene building for the command line (synthetic rendering). The ONLY part of the core that imports bpy,
and only inside functions, when called."""
