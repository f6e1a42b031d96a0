"""The extension really installs: build the zip with Blender's own tool, validate it, install it into a fresh
Blender user folder (HOME pointed at a temp dir) with ``bpy.ops.extensions.package_install_files``, use it,
disable it, and check nothing stays behind.

The install runs in a subprocess (bpy keeps one state per process). In that subprocess the virtual environment's own
OpenCV is hidden from ``import cv2``, as on a real Blender that has no OpenCV, so ``cv2`` must come from the wheel
Blender installed out of the zip.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
MODULE = "bl_ext.user_default.handar"

pytestmark = [pytest.mark.blender, pytest.mark.slow]


def _load_build_tool():
    spec = importlib.util.spec_from_file_location("handar_build_extension", ROOT / "tools" / "build_extension.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _core_version() -> str:
    text = (ROOT / "blender_handar" / "__init__.py").read_text(encoding="utf-8")
    return re.search(r'^__version__\s*=\s*"([^"]+)"', text, re.M).group(1)


@pytest.fixture(scope="session")
def built_zip(tmp_path_factory) -> Path:
    """`tools/build_extension.py` into a temp dist folder (the wheel is cached in wheels/, fetched once if absent)."""
    out = tmp_path_factory.mktemp("dist")
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "build_extension.py"), "--output-dir", str(out)],
                          capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    zips = [Path(line) for line in proc.stdout.split()]
    assert zips == [out / f"handar-{_core_version()}.zip"]
    assert "validated handar-" in proc.stderr
    return zips[0]


# ------------------------------------------------------------------------------------------------------ manifest
def test_manifest_fields_and_version_in_sync():
    m = tomllib.loads((ROOT / "blender_manifest.toml").read_text(encoding="utf-8"))
    assert m["schema_version"] == "1.0.0"
    assert m["id"] == "handar"
    assert m["version"] == _core_version()
    assert m["type"] == "add-on"
    assert m["blender_version_min"] == "4.2.0"
    assert m["license"] == ["SPDX:GPL-3.0-or-later"]
    assert set(m["permissions"]) == {"camera", "files"} and all(m["permissions"].values())
    # Linux x86_64 OpenCV bundled, numpy not (Blender ships its own).
    assert m["platforms"] == ["linux-x64"]
    assert len(m["wheels"]) == 1
    wheel = m["wheels"][0]
    assert wheel.startswith("./wheels/opencv_contrib_python_headless-4.11.0.86-") and wheel.endswith("x86_64.whl")
    assert not any("numpy" in w for w in m["wheels"])
    excl = m["build"]["paths_exclude_pattern"]
    for pattern in ("/tests/", "/tools/", "/docs/", "/dist/", "/wheels/", "__pycache__/", ".*", "/Makefile",
                    "/pyproject.toml", "/requirements.txt"):
        assert pattern in excl


def test_manifest_block_generation_roundtrip():
    """The wheels/platforms block the build tool writes: all platforms, then back to Linux only."""
    bt = _load_build_tool()
    original = (ROOT / "blender_manifest.toml").read_text(encoding="utf-8")
    wheels = [f"./wheels/{bt.WHEEL_PREFIX}cp37-abi3-{tag}.whl" for tag in
              ("manylinux_2_17_x86_64.manylinux2014_x86_64", "win_amd64", "macosx_13_0_arm64", "macosx_13_0_x86_64")]
    plats = ["linux-x64", "windows-x64", "macos-arm64", "macos-x64"]
    text = bt.manifest_text(original, "9.8.7", wheels, plats)
    m = tomllib.loads(text)
    assert m["wheels"] == wheels and m["platforms"] == plats and m["version"] == "9.8.7"
    assert m["permissions"] == tomllib.loads(original)["permissions"]  # the rest untouched
    back = bt.manifest_text(text, _core_version(), wheels[:1], plats[:1])
    assert back == original
    # Blender's own wheel-tag mapping agrees with the platforms we declare.
    bext = bt.load_blender_ext(bt.blender_ext_path())
    for w, p in zip(wheels, plats):
        assert bt.wheel_platforms(bext, Path(w)) == [p]


def test_build_tool_errors_are_one_line(tmp_path):
    bt = _load_build_tool()
    with pytest.raises(bt.BuildError, match="no top-level version line"):
        bt.manifest_text("id = 'x'\n", "1.0.0", [], [])
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "build_extension.py"), "--wheels-dir", str(tmp_path),
                           "--output-dir", str(tmp_path / "dist")], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1].startswith("build_extension: error: the wheels folder")
    assert "Traceback" not in proc.stderr
    assert not list(tmp_path.iterdir())  # nothing downloaded or built


# ----------------------------------------------------------------------------------------------------------- zip
def test_zip_contents(built_zip):
    with zipfile.ZipFile(built_zip) as z:
        names = z.namelist()
        manifest = tomllib.loads(z.read("blender_manifest.toml").decode("utf-8"))
    for required in ("__init__.py", "preferences.py", "blender_manifest.toml", "operators/__init__.py",
                     "operators/calibrate.py", "panels/__init__.py", "panels/main.py", "blender_handar/__init__.py",
                     "blender_handar/calibrate.py", "blender_handar/calibration.py"):
        assert required in names
    wheels = [n for n in names if n.endswith(".whl")]
    assert wheels == [w[2:] for w in manifest["wheels"]]  # exactly the listed wheel (no other cached platform)
    assert "opencv_contrib_python_headless-4.11.0.86" in wheels[0]
    for n in names:
        first = n.split("/")[0]
        assert first not in ("tests", "tools", "docs", "dist", ".venv", ".git", ".ci", "build", "out"), n
        assert "__pycache__" not in n and not n.endswith(".pyc"), n
        assert not any(part.startswith(".") for part in n.split("/")), n
    for dev_file in ("Makefile", "pyproject.toml", "requirements.txt", ".gitignore"):
        assert dev_file not in names


def test_zip_validates_with_blender_tool(built_zip):
    bt = _load_build_tool()
    proc = subprocess.run([sys.executable, str(bt.blender_ext_path()), "validate", str(built_zip)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Success" in proc.stdout + proc.stderr


def test_split_platform_build_bundles_one_wheel_each_and_restores_manifest(built_zip, tmp_path):
    """`--platform linux-x64 --platform windows-x64` (what --all-platforms does for four): one zip per platform,
    each with only its own wheel, and the source manifest back to its Linux-only block afterwards. Runs on a copy
    of the tree with a stand-in Windows wheel, so no download and no change to the working tree."""
    import shutil

    src = tmp_path / "src"
    shutil.copytree(ROOT, src, symlinks=True, ignore=shutil.ignore_patterns(
        ".venv", ".git", "dist", "wheels", "tests", "__pycache__", "out", "build", "bench_out", "*.egg-info"))
    bt = _load_build_tool()
    linux_wheel = Path(tomllib.loads((ROOT / "blender_manifest.toml").read_text())["wheels"][0]).name
    (src / "wheels").mkdir()
    (src / "wheels" / linux_wheel).symlink_to(ROOT / "wheels" / linux_wheel)
    win_wheel = f"{bt.WHEEL_PREFIX}cp37-abi3-win_amd64.whl"
    with zipfile.ZipFile(src / "wheels" / win_wheel, "w") as z:
        z.writestr("cv2/__init__.py", "# stand-in\n")
    before = (src / "blender_manifest.toml").read_text()
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "build_extension.py"), "--source-dir", str(src),
                           "--platform", "linux-x64", "--platform", "windows-x64", "--output-dir", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    v = _core_version()
    assert sorted(p.name for p in out.glob("*.zip")) == [f"handar-{v}-linux_x64.zip", f"handar-{v}-windows_x64.zip"]
    assert proc.stderr.count("validated handar-") == 2
    for platform, wheel in (("linux-x64", linux_wheel), ("windows-x64", win_wheel)):
        with zipfile.ZipFile(out / f"handar-{v}-{platform.replace('-', '_')}.zip") as z:
            assert [n for n in z.namelist() if n.endswith(".whl")] == [f"wheels/{wheel}"]
            m = tomllib.loads(z.read("blender_manifest.toml").decode())
        assert m["build"]["generated"]["platforms"] == [platform]
        assert m["platforms"] == ["linux-x64", "windows-x64"]
    assert (src / "blender_manifest.toml").read_text() == before


# ------------------------------------------------------------------------------------------------------- install
INSTALL_SCRIPT = r'''
import importlib.machinery, json, os, site, sys
zip_path, data_dir, out_json = sys.argv[1:4]
R = {}

# A real Blender has no OpenCV: hide the virtual environment's copy so cv2 can only come from the extension.
_hidden = {os.path.realpath(p) for p in site.getsitepackages()}
class _HideVenvCv2:
    def find_spec(self, name, path=None, target=None):
        if name != "cv2":
            return None
        dirs = [p for p in sys.path if os.path.realpath(p or ".") not in _hidden]
        spec = importlib.machinery.PathFinder.find_spec(name, dirs)
        if spec is None:  # returning None would let the normal finders pick the hidden copy
            raise ModuleNotFoundError("No module named 'cv2' (the virtual environment's copy is hidden)")
        return spec
sys.meta_path.insert(0, _HideVenvCv2())
try:
    import cv2
    R["cv2_before_install"] = cv2.__file__
except ImportError:
    R["cv2_before_install"] = None

import bpy
MOD = "bl_ext.user_default.handar"
R["repos"] = [r.module for r in bpy.context.preferences.extensions.repos]
R["install"] = sorted(bpy.ops.extensions.package_install_files(
    filepath=zip_path, repo="user_default", enable_on_install=True))
R["enabled"] = MOD in bpy.context.preferences.addons
R["types"] = sorted(n for n in dir(bpy.types) if n.startswith("HANDAR_"))
R["ops"] = sorted(dir(bpy.ops.handar))
prefs = bpy.context.preferences.addons[MOD].preferences
R["prefs_defaults"] = {k: getattr(prefs, k) for k in
                       ("calibration_path", "camera_mode", "left_device", "right_device", "anchor_hand")}
prefs_cls = type(prefs)
R["prefs_class"] = [prefs_cls.__name__, prefs_cls.bl_idname, prefs_cls.is_registered]
R["panel"] = {k: getattr(bpy.types.HANDAR_PT_main, k) for k in ("bl_space_type", "bl_region_type", "bl_category")}

import cv2
R["cv2_file"] = cv2.__file__
R["cv2_version"] = cv2.__version__
R["cv2_aruco"] = hasattr(cv2, "aruco")
R["user_ext_dir"] = bpy.utils.user_resource("EXTENSIONS")

# Calibration from inside Blender: bad input first (one-line error, prefs untouched), then the real pairs.
try:
    bpy.ops.handar.calibrate(directory=os.path.join(data_dir, "no_such_folder"))
    R["bad_folder_error"] = None
except RuntimeError as exc:
    R["bad_folder_error"] = str(exc)
R["path_after_error"] = prefs.calibration_path
R["calibrate"] = sorted(bpy.ops.handar.calibrate(
    directory=os.path.join(data_dir, "opencv_stereo"), board="CHESSBOARD", cols=9, rows=6, square=0.025,
    left_pattern="left*.jpg", right_pattern="right*.jpg"))
R["calibration_path"] = prefs.calibration_path
calib = __import__(MOD + ".blender_handar.calibration", fromlist=["load_calibration"])
cal = calib.load_calibration(prefs.calibration_path)
R["baseline_m"] = cal.baseline_m
R["image_size"] = list(cal.image_size)
panel_mod = __import__(MOD + ".panels.main", fromlist=["calibration_summary"])
R["panel_summary"] = panel_mod.calibration_summary(prefs.calibration_path)

bpy.ops.preferences.addon_disable(module=MOD)
R["after_disable"] = {
    "enabled": MOD in bpy.context.preferences.addons,
    "types": sorted(n for n in dir(bpy.types) if n.startswith("HANDAR_")),
    "ops": sorted(dir(bpy.ops.handar)),
    "prefs_registered": prefs_cls.is_registered,
}
# Enabling again works (registration is repeatable), and disabling again leaves nothing.
bpy.ops.preferences.addon_enable(module=MOD)
R["reenabled_types"] = sorted(n for n in dir(bpy.types) if n.startswith("HANDAR_"))
bpy.ops.preferences.addon_disable(module=MOD)
R["after_second_disable"] = (sorted(n for n in dir(bpy.types) if n.startswith("HANDAR_"))
                             + sorted(dir(bpy.ops.handar)) + ([MOD] if MOD in bpy.context.preferences.addons else []))
with open(out_json, "w") as fh:
    json.dump(R, fh)
'''


@pytest.fixture(scope="module")
def installed(built_zip, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("blender_home")
    home = tmp / "home"
    home.mkdir()
    script = tmp / "install_check.py"
    script.write_text(INSTALL_SCRIPT, encoding="utf-8")
    out = tmp / "result.json"
    env = {k: v for k, v in os.environ.items() if not k.startswith(("BLENDER_", "XDG_"))}
    env.update(HOME=str(home), XDG_CONFIG_HOME=str(home / ".config"), XDG_DATA_HOME=str(home / ".local" / "share"),
               XDG_CACHE_HOME=str(home / ".cache"))
    proc = subprocess.run([sys.executable, str(script), str(built_zip), str(DATA), str(out)], env=env, cwd=tmp,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0 and out.exists(), proc.stdout[-3000:] + proc.stderr[-3000:]
    result = json.loads(out.read_text())
    result["_home"] = str(home)
    result["_log"] = proc.stdout + proc.stderr
    return result


def test_install_enables_and_registers(installed):
    r = installed
    assert "user_default" in r["repos"]
    assert r["install"] == ["FINISHED"]
    assert r["enabled"]
    assert r["types"] == ["HANDAR_OT_calibrate", "HANDAR_PT_main"]
    assert "calibrate" in r["ops"]
    assert r["prefs_class"] == ["HANDAR_AddonPreferences", MODULE, True]
    assert r["panel"] == {"bl_space_type": "VIEW_3D", "bl_region_type": "UI", "bl_category": "HandAR"}
    assert r["prefs_defaults"] == {"calibration_path": "", "camera_mode": "CAMERAS", "left_device": 0,
                                   "right_device": 1, "anchor_hand": "LEFT"}
    # Installed into the temp user folder, not the developer's.
    assert r["user_ext_dir"].startswith(r["_home"])


def test_cv2_comes_from_the_bundled_wheel(installed):
    r = installed
    assert r["cv2_before_install"] is None  # the hiding works: no OpenCV before the extension is installed
    assert r["cv2_file"].startswith(r["_home"]), r["cv2_file"]
    assert "site-packages" in r["cv2_file"]
    assert r["cv2_version"] == "4.11.0" and r["cv2_aruco"]


def test_calibrate_operator_inside_blender(installed):
    r = installed
    assert r["bad_folder_error"] is not None and "images folder not found" in r["bad_folder_error"]
    assert "\n" not in r["bad_folder_error"].strip()
    assert r["path_after_error"] == ""
    assert r["calibrate"] == ["FINISHED"]
    path = r["calibration_path"]
    assert path.startswith(r["_home"]) and Path(path).is_file()
    assert r["image_size"] == [640, 480]
    assert r["baseline_m"] == pytest.approx(0.084, abs=0.003)
    ok, lines = r["panel_summary"]
    assert ok and lines[0] == "Stereo 640x480" and lines[1].startswith("Baseline 8")


def test_disable_leaves_nothing_registered(installed):
    r = installed
    assert r["after_disable"] == {"enabled": False, "types": [], "ops": [], "prefs_registered": False}
    assert r["reenabled_types"] == ["HANDAR_OT_calibrate", "HANDAR_PT_main"]
    assert r["after_second_disable"] == []
