"""HandAR, the Blender extension: your bare hand as an AR marker.

This root package is what Blender imports (as ``bl_ext.<repository>.handar``). It only registers the thin Blender
layer: add-on preferences (:mod:`.preferences`), operators (:mod:`.operators`) and panels (:mod:`.panels`). The
vision, maths and file code is the bpy-free core in :mod:`.blender_handar`, imported relatively by the operators.

Outside Blender (no ``bpy``) importing this package does nothing and registers nothing, so tools that walk the
repository never break on it.
"""

try:
    import bpy  # noqa: F401  (only present inside Blender or with the bpy module)
except ImportError:  # pragma: no cover - imported by a plain Python tool
    bpy = None

if bpy is not None:
    if "_modules" in locals():  # "Reload Scripts": reload the layer so edited classes are picked up
        import importlib

        for _mod in _modules:  # noqa: F821
            importlib.reload(_mod)
        del _mod
    from . import operators, panels, preferences

    # Registration order: preferences first (operators and panels read them), panels last.
    _modules = (preferences, operators, panels)
else:
    _modules = ()


def register() -> None:
    if bpy is None:
        raise RuntimeError("HandAR's add-on layer needs Blender (the bpy module)")
    for mod in _modules:
        for cls in mod.classes:
            bpy.utils.register_class(cls)


def unregister() -> None:
    if bpy is None:
        return
    for mod in reversed(_modules):
        for cls in reversed(mod.classes):
            if getattr(cls, "is_registered", False):
                bpy.utils.unregister_class(cls)
