"""HandAR panels, one per module. ``classes`` is registered in order by the add-on's root ``__init__``."""

if "main" in locals():  # "Reload Scripts"
    import importlib

    main = importlib.reload(main)  # noqa: F821
else:
    from . import main

classes = (
    main.HANDAR_PT_main,
)
