"""HandAR core: calibration, frame sources, perception, stereo, pose, interaction and session files.

Everything in this package except the ``blender`` subpackage is free of ``bpy`` and runs in plain Python.
Coordinates follow OpenCV's camera convention (x right, y down, z forward) in metres; the single place that
converts to Blender's camera axes is :mod:`blender_handar.axes`.
"""

__version__ = "0.1.0"
