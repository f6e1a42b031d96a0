"""The HandAR sidebar panel (3D Viewport > Sidebar > HandAR): calibration status and the Calibrate button."""

from __future__ import annotations

import os

import bpy
from bpy.types import Panel

from ..preferences import get_preferences

# path -> (mtime, summary lines); the file is read once per change, not on every redraw.
_summary_cache: dict[str, tuple[float, list[str]]] = {}


def calibration_summary(path: str) -> tuple[bool, list[str]]:
    """(ok, lines) describing the calibration file at ``path`` for the panel."""
    if not path:
        return False, ["Not calibrated"]
    path = bpy.path.abspath(path)
    try:
        mtime = os.path.getmtime(path)
    except OSError:
        return False, ["Calibration file missing:", os.path.basename(path)]
    cached = _summary_cache.get(path)
    if cached and cached[0] == mtime:
        return True, cached[1]
    from ..blender_handar.calibration import StereoCalibration, load_calibration
    from ..blender_handar.errors import HandARError

    try:
        cal = load_calibration(path)
    except HandARError as exc:
        return False, ["Calibration unreadable:", str(exc)[:80]]
    w, h = cal.image_size
    if isinstance(cal, StereoCalibration):
        lines = [f"Stereo {w}x{h}", f"Baseline {cal.baseline_m * 1000:.1f} mm"]
    else:
        lines = [f"One camera {w}x{h}", f"fx {float(cal.K[0, 0]):.1f} px"]
    if cal.rms is not None:
        lines.append(f"RMS {cal.rms:.3f} px")
    lines.append(os.path.basename(path))
    _summary_cache[path] = (mtime, lines)
    return True, lines


class HANDAR_PT_main(Panel):
    bl_idname = "HANDAR_PT_main"
    bl_label = "HandAR"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "HandAR"

    def draw(self, context):
        layout = self.layout
        prefs = get_preferences(context)
        box = layout.box()
        ok, lines = calibration_summary(prefs.calibration_path)
        for i, line in enumerate(lines):
            box.label(text=line, icon=("CHECKMARK" if ok else "ERROR") if i == 0 else "NONE")
        layout.operator("handar.calibrate", icon="CAMERA_DATA")
        col = layout.column(align=True)
        col.prop(prefs, "camera_mode", text="Cameras")
        col.prop(prefs, "anchor_hand", text="Anchor")
