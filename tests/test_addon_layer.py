"""The Blender layer in-process: register the add-on straight from the working tree (no zip), drive the calibrate
operator's execute() path, the panel's draw code and the preferences, then unregister.

The repository root is put on ``sys.path`` under a synthetic package name through a symlink, so Blender's
``addon_utils`` enables it like an installed add-on. bpy state is reset (factory settings, empty file) around each
test. The full build-and-install path is in tests/test_extension.py.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
STEREO = DATA / "opencv_stereo"
NAME = "handar_dev_addon"

pytestmark = pytest.mark.blender
import bpy  # noqa: E402  (pinned in requirements.txt; a missing bpy must fail, not skip)
import addon_utils  # noqa: E402  (on sys.path once bpy is imported)


def _purge_modules():
    for key in [k for k in sys.modules if k == NAME or k.startswith(NAME + ".")]:
        del sys.modules[key]


@pytest.fixture(scope="module")
def link_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("addon_link")
    (d / NAME).symlink_to(ROOT, target_is_directory=True)
    sys.path.insert(0, str(d))
    yield d
    sys.path.remove(str(d))


@pytest.fixture
def addon(link_dir):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    _purge_modules()

    def fail(ex):
        raise ex

    mod = addon_utils.enable(NAME, default_set=True, handle_error=fail)
    assert mod is not None
    prefs = bpy.context.preferences.addons[NAME].preferences
    yield SimpleNamespace(module=mod, prefs=prefs)
    if NAME in bpy.context.preferences.addons:
        addon_utils.disable(NAME, default_set=True, handle_error=fail)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    _purge_modules()


def _handar_types():
    return sorted(n for n in dir(bpy.types) if n.startswith("HANDAR_"))


# --------------------------------------------------------------------------------------------------- registration
def test_register_operators_panels_and_preferences(addon):
    assert _handar_types() == ["HANDAR_OT_calibrate", "HANDAR_PT_main"]
    assert "calibrate" in dir(bpy.ops.handar)
    pt = bpy.types.HANDAR_PT_main
    assert (pt.bl_space_type, pt.bl_region_type, pt.bl_category) == ("VIEW_3D", "UI", "HandAR")
    p = addon.prefs
    assert type(p).bl_idname == NAME and type(p).is_registered
    props = p.bl_rna.properties
    assert props["calibration_path"].subtype == "FILE_PATH"
    assert {i.identifier for i in props["camera_mode"].enum_items} == {"CAMERAS", "SBS_CAMERA", "SESSION"}
    assert {i.identifier for i in props["anchor_hand"].enum_items} == {"LEFT", "RIGHT"}
    assert (p.calibration_path, p.camera_mode, p.left_device, p.right_device, p.sbs_device, p.anchor_hand) == \
        ("", "CAMERAS", 0, 1, 0, "LEFT")
    # The helper other layers use reads the same preferences.
    assert addon.module.preferences.get_preferences(bpy.context) == p
    op_props = bpy.ops.handar.calibrate.get_rna_type().properties
    for name in ("directory", "board", "cols", "rows", "square", "marker", "dictionary", "left_pattern",
                 "right_pattern", "fix_aspect", "drop_outliers", "filepath"):
        assert name in op_props, name
    assert {i.identifier for i in op_props["board"].enum_items} == {"CHESSBOARD", "CHARUCO"}


def test_disable_unregisters_everything(addon):
    prefs_cls = type(addon.prefs)
    addon_utils.disable(NAME, default_set=True)
    assert _handar_types() == []
    assert dir(bpy.ops.handar) == []
    assert not prefs_cls.is_registered
    assert NAME not in bpy.context.preferences.addons
    # and it registers again cleanly
    addon_utils.enable(NAME, default_set=True)
    assert _handar_types() == ["HANDAR_OT_calibrate", "HANDAR_PT_main"]


def test_factory_reset_unregisters(addon):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    assert _handar_types() == [] and NAME not in bpy.context.preferences.addons


# ------------------------------------------------------------------------------------------------------ calibrate
def test_calibrate_one_camera_fixed_aspect_sets_preferences(addon, tmp_path):
    out = tmp_path / "left.yml"
    result = bpy.ops.handar.calibrate(directory=str(STEREO), board="CHESSBOARD", cols=9, rows=6, square=0.025,
                                      left_pattern="left*.jpg", right_pattern="", fix_aspect=True,
                                      filepath=str(out))
    assert result == {"FINISHED"}
    assert addon.prefs.calibration_path == str(out) and out.is_file()
    from blender_handar.calibration import CameraCalibration, load_calibration

    cal = load_calibration(out)
    assert isinstance(cal, CameraCalibration)  # right_pattern="" -> one camera even though right*.jpg exist
    assert cal.image_size == (640, 480)
    assert cal.K[0, 0] == pytest.approx(cal.K[1, 1], rel=1e-9)  # fix_aspect reached the core
    assert cal.K[0, 0] == pytest.approx(535.9, rel=0.01)  # OpenCV's reference (tests/data/opencv_stereo/SOURCE.txt)


@pytest.mark.parametrize("kwargs, message", [
    (dict(directory=str(DATA / "missing")), "images folder not found"),
    (dict(directory=str(STEREO), left_pattern="nothing*.png", right_pattern=""), "nothing*.png"),
    (dict(directory=str(STEREO), left_pattern="left0*.jpg", right_pattern="right*.jpg"), "counts differ"),
    (dict(directory=str(STEREO), board="CHARUCO", cols=5, rows=7, square=0.04, marker=0.0), "marker size"),
    (dict(directory=str(STEREO), board="CHARUCO", cols=5, rows=7, square=0.04, marker=0.05), "smaller"),
    (dict(directory=str(STEREO), left_pattern="left0[12].jpg", right_pattern="", cols=12, rows=11),
     "was not found"),
])
def test_calibrate_bad_input_is_one_line_error_and_keeps_preferences(addon, kwargs, message, tmp_path):
    addon.prefs.calibration_path = "/previous/calibration.yml"
    with pytest.raises(RuntimeError) as exc:
        bpy.ops.handar.calibrate(filepath=str(tmp_path / "out.yml"), **kwargs)
    text = str(exc.value).strip()
    assert text.startswith("Error: HandAR calibration:") and "\n" not in text, text
    assert message.lower() in text.lower(), text
    assert "Traceback" not in text
    assert addon.prefs.calibration_path == "/previous/calibration.yml"
    assert not (tmp_path / "out.yml").exists()


# ---------------------------------------------------------------------------------------------------------- panel
class _Layout:
    """Records what a draw() function puts in the UI (bpy has no window to draw into)."""

    def __init__(self, log):
        self.log = log
        self.use_property_split = False

    def box(self):
        return self

    def column(self, align=False):
        return self

    def label(self, text="", icon="NONE"):
        self.log.append(("label", text, icon))

    def operator(self, idname, **kw):
        self.log.append(("operator", idname))

    def prop(self, data, name, **kw):
        assert name in data.bl_rna.properties, name
        self.log.append(("prop", name))


def _draw_panel():
    log = []
    bpy.types.HANDAR_PT_main.draw(SimpleNamespace(layout=_Layout(log)), bpy.context)
    return log


def test_panel_shows_status_and_calibrate_button(addon, tmp_path):
    log = _draw_panel()
    assert ("label", "Not calibrated", "ERROR") in log
    assert ("operator", "handar.calibrate") in log
    assert ("prop", "camera_mode") in log and ("prop", "anchor_hand") in log  # editable from the panel

    addon.prefs.calibration_path = str(tmp_path / "gone.yml")
    assert ("label", "Calibration file missing:", "ERROR") in _draw_panel()

    bad = tmp_path / "bad.yml"
    bad.write_text("%YAML:1.0\nnot: [a calibration\n")
    addon.prefs.calibration_path = str(bad)
    assert ("label", "Calibration unreadable:", "ERROR") in _draw_panel()

    addon.prefs.calibration_path = str(STEREO / "left_intrinsics.yml")  # written by OpenCV's own sample
    log = _draw_panel()
    assert ("label", "One camera 640x480", "CHECKMARK") in log
    assert any(e[0] == "label" and e[1].startswith("fx 5") for e in log)


def test_preferences_and_operator_draw(addon):
    log = []
    type(addon.prefs).draw(SimpleNamespace(layout=_Layout(log), **{k: getattr(addon.prefs, k) for k in (
        "camera_mode", "bl_rna")}), bpy.context)
    props = [e[1] for e in log if e[0] == "prop"]
    assert props == ["calibration_path", "camera_mode", "left_device", "right_device", "anchor_hand"]
    op_cls = addon.module.operators.calibrate.HANDAR_OT_calibrate
    rna = bpy.ops.handar.calibrate.get_rna_type()
    for board, extra in (("CHESSBOARD", []), ("CHARUCO", ["marker", "dictionary"])):
        log = []
        op_cls.draw(SimpleNamespace(layout=_Layout(log), board=board, bl_rna=rna), bpy.context)
        props = [e[1] for e in log if e[0] == "prop"]
        assert props == ["left_pattern", "right_pattern", "board", "cols", "rows", "square", *extra,
                         "fix_aspect", "drop_outliers"]


# -------------------------------------------------------------------------------------------------- without bpy
def test_root_package_imports_without_bpy(link_dir):
    """Outside Blender the root package imports, registers nothing and says why; the core works without bpy."""
    code = (
        "import sys; sys.modules['bpy'] = None\n"  # makes `import bpy` raise ImportError
        f"sys.path.insert(0, {str(link_dir)!r})\n"
        f"import {NAME} as m\n"
        "assert m._modules == ()\n"
        "try:\n    m.register()\nexcept RuntimeError as e:\n    print('register:', e)\n"
        "m.unregister()\n"
        f"from {NAME}.blender_handar import calibrate, calibration\n"
        # with sys.modules['bpy'] = None any `import bpy` in the core would have raised ImportError here
        "print('core ok', calibrate.BoardSpec('chessboard', 9, 6, 0.025).describe())\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=link_dir)
    assert proc.returncode == 0, proc.stderr
    assert "register: HandAR's add-on layer needs Blender" in proc.stdout
    assert "core ok chessboard 9x6" in proc.stdout
