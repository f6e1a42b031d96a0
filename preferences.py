"""HandAR add-on preferences: where the calibration lives and which cameras feed the tracker.

Blender keeps these per user (they survive restarts and extension updates). Other parts of the add-on read them
with :func:`get_preferences`.
"""

from __future__ import annotations

import bpy
from bpy.props import EnumProperty, IntProperty, StringProperty
from bpy.types import AddonPreferences

# Identifiers match the frame-source kinds of blender_handar.sources ("cameras", "sbs-camera", "session").
CAMERA_MODES = (
    ("CAMERAS", "Two Cameras", "Two camera devices: left and right"),
    ("SBS_CAMERA", "Side-by-Side Camera", "One stereo device whose frame holds left and right side by side"),
    ("SESSION", "Recorded Session", "Replay a recorded session folder instead of live cameras"),
)

SOURCE_KIND = {"CAMERAS": "cameras", "SBS_CAMERA": "sbs-camera", "SESSION": "session"}

HAND_SIDES = (
    ("LEFT", "Left Hand", "The open left hand is the marker, the right hand interacts"),
    ("RIGHT", "Right Hand", "The open right hand is the marker, the left hand interacts"),
)


class HANDAR_AddonPreferences(AddonPreferences):
    bl_idname = __package__

    calibration_path: StringProperty(
        name="Calibration File",
        description="Stereo calibration (OpenCV YAML) written by HandAR's Calibrate operator or `handar calibrate`",
        subtype="FILE_PATH",
        default="",
    )
    camera_mode: EnumProperty(
        name="Camera Mode",
        description="Where the stereo frames come from",
        items=CAMERA_MODES,
        default="CAMERAS",
    )
    left_device: IntProperty(
        name="Left Camera",
        description="Device index of the left camera (two-camera mode)",
        default=0, min=0, max=63,
    )
    right_device: IntProperty(
        name="Right Camera",
        description="Device index of the right camera (two-camera mode)",
        default=1, min=0, max=63,
    )
    sbs_device: IntProperty(
        name="Side-by-Side Camera",
        description="Device index of the side-by-side stereo camera",
        default=0, min=0, max=63,
    )
    session_path: StringProperty(
        name="Session Folder",
        description="Recorded session folder to replay (recorded-session mode)",
        subtype="DIR_PATH",
        default="",
    )
    anchor_hand: EnumProperty(
        name="Anchor Hand",
        description="Which open hand carries the AR content by default",
        items=HAND_SIDES,
        default="LEFT",
    )

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.prop(self, "calibration_path")
        layout.prop(self, "camera_mode")
        col = layout.column()
        if self.camera_mode == "CAMERAS":
            col.prop(self, "left_device")
            col.prop(self, "right_device")
        elif self.camera_mode == "SBS_CAMERA":
            col.prop(self, "sbs_device")
        else:
            col.prop(self, "session_path")
        layout.prop(self, "anchor_hand")


def get_preferences(context=None) -> HANDAR_AddonPreferences:
    """This add-on's preferences (raises KeyError if the add-on is not enabled)."""
    context = context or bpy.context
    return context.preferences.addons[__package__].preferences


classes = (HANDAR_AddonPreferences,)
