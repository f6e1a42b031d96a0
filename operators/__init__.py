"""HandAR operators, one per module. ``classes`` is registered in order by the add-on's root ``__init__``."""

if "calibrate" in locals():  # "Reload Scripts"
    import importlib

    calibrate = importlib.reload(calibrate)  # noqa: F821
else:
    from . import calibrate

classes = (
    calibrate.HANDAR_OT_calibrate,
)
