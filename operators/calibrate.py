"""``handar.calibrate``: calibrate one camera or a stereo pair from a folder of board images, inside Blender.

It runs the same core code as ``handar calibrate`` (:mod:`blender_handar.calibrate`), writes the OpenCV YAML file and
stores its path in the add-on preferences, where the live preview and the panel pick it up.

From a script or a test::

    bpy.ops.handar.calibrate(directory="/path/to/images", board='CHESSBOARD', cols=9, rows=6, square=0.025,
                             left_pattern="left*.jpg", right_pattern="right*.jpg")
"""

from __future__ import annotations

import os
import sys
import time

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty
from bpy.types import Operator

from ..preferences import get_preferences

BOARDS = (
    ("CHESSBOARD", "Chessboard", "Plain chessboard; columns and rows count the INNER corners"),
    ("CHARUCO", "ChArUco", "ChArUco board (cv2.aruco); columns and rows count the SQUARES"),
)

# OpenCV's predefined ArUco dictionaries (names as in cv2.aruco); listed statically so nothing imports cv2 at
# registration time.
_DICTS = [f"DICT_{n}X{n}_{k}" for n in (4, 5, 6, 7) for k in (50, 100, 250, 1000)] + [
    "DICT_ARUCO_ORIGINAL", "DICT_APRILTAG_16h5", "DICT_APRILTAG_25h9", "DICT_APRILTAG_36h10", "DICT_APRILTAG_36h11",
]
DICTIONARIES = tuple((d, d, f"ArUco dictionary cv2.aruco.{d}") for d in _DICTS)


def _root_package() -> str:
    return __package__.rpartition(".")[0]  # "bl_ext.user_default.handar" (the package above operators)


def default_output_path(stereo: bool) -> str:
    """Where a calibration goes when no file is given: the extension's own user folder (kept across updates)."""
    name = "stereo.yml" if stereo else "camera.yml"
    try:
        folder = bpy.utils.extension_path_user(_root_package(), path="calibration", create=True)
    except (ValueError, TypeError, AttributeError):  # not installed as an extension (a legacy/test registration)
        folder = bpy.utils.user_resource("CONFIG", path=os.path.join("handar", "calibration"), create=True)
    return os.path.join(folder, name)


class HANDAR_OT_calibrate(Operator):
    """Calibrate the cameras from a folder of board images and remember the calibration file"""

    bl_idname = "handar.calibrate"
    bl_label = "Calibrate Cameras"
    bl_options = {"REGISTER"}

    directory: StringProperty(
        name="Images Folder", description="Folder holding the board images", subtype="DIR_PATH",
    )
    filter_folder: BoolProperty(default=True, options={"HIDDEN", "SKIP_SAVE"})
    left_pattern: StringProperty(
        name="Left Images", description="File pattern of the left (or only) camera's images inside the folder",
        default="left*.jpg",
    )
    right_pattern: StringProperty(
        name="Right Images",
        description="File pattern of the right camera's images inside the folder; empty calibrates one camera",
        default="right*.jpg",
    )
    board: EnumProperty(name="Board", items=BOARDS, default="CHESSBOARD")
    cols: IntProperty(name="Columns", description="Inner corners (chessboard) or squares (ChArUco) across",
                      default=9, min=2, max=100)
    rows: IntProperty(name="Rows", description="Inner corners (chessboard) or squares (ChArUco) down",
                      default=6, min=2, max=100)
    square: FloatProperty(name="Square Size", description="Side of one board square", default=0.025,
                          min=1e-4, max=10.0, precision=4, subtype="DISTANCE", unit="LENGTH")
    marker: FloatProperty(name="Marker Size", description="Side of one ArUco marker (ChArUco only)", default=0.0,
                          min=0.0, max=10.0, precision=4, subtype="DISTANCE", unit="LENGTH")
    dictionary: EnumProperty(name="Dictionary", description="ArUco dictionary of the ChArUco board",
                             items=DICTIONARIES, default="DICT_6X6_250")
    fix_aspect: BoolProperty(name="Fix Aspect Ratio", description="Keep fx/fy fixed (square pixels)", default=False)
    drop_outliers: BoolProperty(name="Drop Outlier Views", description="Recalibrate without flagged outlier views",
                                default=False)
    filepath: StringProperty(
        name="Output File",
        description="Calibration file to write (OpenCV YAML); empty writes into HandAR's user folder",
        subtype="FILE_PATH", default="", options={"SKIP_SAVE"},
    )

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.prop(self, "left_pattern")
        layout.prop(self, "right_pattern")
        layout.prop(self, "board")
        layout.prop(self, "cols")
        layout.prop(self, "rows")
        layout.prop(self, "square")
        if self.board == "CHARUCO":
            layout.prop(self, "marker")
            layout.prop(self, "dictionary")
        layout.prop(self, "fix_aspect")
        layout.prop(self, "drop_outliers")

    def execute(self, context):
        from ..blender_handar import calibrate as core
        from ..blender_handar.errors import HandARError

        try:
            out = self._run(context, core)
        except HandARError as exc:
            self.report({"ERROR"}, f"HandAR calibration: {exc}")
            return {"CANCELLED"}
        get_preferences(context).calibration_path = out
        return {"FINISHED"}

    def _run(self, context, core) -> str:
        from ..blender_handar.errors import HandARError

        folder = bpy.path.abspath(self.directory) if self.directory else ""
        if not folder or not os.path.isdir(folder):
            raise HandARError(f"images folder not found: {self.directory or '(none given)'}")
        if not self.left_pattern.strip():
            raise HandARError("no left image pattern given")
        if self.board == "CHARUCO" and self.marker <= 0:
            raise HandARError("a ChArUco board needs a marker size (> 0)")
        if self.board == "CHARUCO" and self.marker >= self.square:
            raise HandARError("the ChArUco marker must be smaller than the square")

        spec = core.BoardSpec(
            kind=self.board.lower(), cols=self.cols, rows=self.rows, square=self.square,
            marker=self.marker if self.board == "CHARUCO" else None, dictionary=self.dictionary,
        )
        left = os.path.join(folder, self.left_pattern.strip())
        right = os.path.join(folder, self.right_pattern.strip()) if self.right_pattern.strip() else None
        # An empty right pattern means one camera, even if the folder also holds right* files.
        left_paths, right_paths = core.expand_images(left, right, split_pairs=False)

        wm = context.window_manager
        has_window = context.window is not None
        total = len(left_paths)
        state = {"n": 0}
        t0 = time.perf_counter()

        def progress(message: str) -> None:
            print(f"handar calibrate: {message}", file=sys.stderr, flush=True)
            state["n"] += 1
            if has_window:
                wm.progress_update(min(state["n"], total))

        if has_window:
            wm.progress_begin(0, max(total, 1))
        try:
            result = core.run_calibration(spec, left_paths, right_paths, fix_aspect=self.fix_aspect,
                                          drop_outliers=self.drop_outliers, progress=progress)
        finally:
            if has_window:
                wm.progress_end()

        out = bpy.path.abspath(self.filepath) if self.filepath else default_output_path(right_paths is not None)
        result.save(out)
        kind = "stereo pair" if right_paths is not None else "camera"
        skipped = f", {len(result.images_rejected)} skipped" if result.images_rejected else ""
        self.report({"INFO"}, f"HandAR: calibrated {kind} from {result.images_used} views{skipped}, "
                              f"RMS {result.rms:.3f} px ({time.perf_counter() - t0:.1f} s) -> {out}")
        if result.images_rejected:
            print("handar calibrate: skipped " + ", ".join(os.path.basename(n) for n in result.images_rejected),
                  file=sys.stderr)
        return out
