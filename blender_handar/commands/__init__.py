"""One module per ``handar`` subcommand (see :mod:`blender_handar.cli`). Keep the argument parsing here and the
work in the core modules, so Blender operators can call the same functions."""
