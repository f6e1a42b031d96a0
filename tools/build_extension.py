#!/usr/bin/env python3
"""Build the HandAR Blender extension zip with Blender's own extension tool, then validate it.

    python tools/build_extension.py                  # dist/handar-<version>.zip (Linux x86_64 wheel bundled)
    python tools/build_extension.py --all-platforms  # dist/handar-<version>-<platform>.zip for Linux x64,
                                                      # Windows x64, macOS arm64 and macOS x64

Steps: (1) the OpenCV wheel for each platform is downloaded into ``wheels/`` with ``pip download`` (kept there as a
cache; gitignored) unless a matching wheel is already there; (2) ``blender_manifest.toml`` gets its ``version``
from ``blender_handar.__version__`` and its ``wheels``/``platforms`` block from the wheels being bundled (Blender
refuses a manifest whose wheels are missing); (3) ``blender_ext.py build`` (shipped inside the bpy module,
``bpy/<ver>/scripts/addons_core/bl_pkg/cli/blender_ext.py``) writes the zip(s), ``--split-platforms`` for
``--all-platforms``; (4) ``blender_ext.py validate`` checks each zip. After an all-platform build the manifest is
put back to its Linux-only block, so the working tree stays as committed.

Progress goes to stderr; a failure prints one line ``build_extension: error: ...`` and exits 2.
"""

from __future__ import annotations

import argparse
import glob
import importlib.util
import os
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

WHEEL_PROJECT = "opencv-contrib-python-headless"
WHEEL_VERSION = "4.11.0.86"
WHEEL_PREFIX = "opencv_contrib_python_headless-" + WHEEL_VERSION + "-"
PYTHON_VERSION = "3.11"  # Blender 4.2 .. 5.0 bundle Python 3.11

# Blender platform -> the pip --platform tag used to fetch its wheel (pip also accepts older compatible tags).
PLATFORMS: dict[str, str] = {
    "linux-x64": "manylinux2014_x86_64",
    "windows-x64": "win_amd64",
    "macos-arm64": "macosx_13_0_arm64",
    "macos-x64": "macosx_13_0_x86_64",
}
DEFAULT_PLATFORMS = ("linux-x64",)

BEGIN = "# BEGIN HANDAR WHEELS"
END = "# END HANDAR WHEELS"


class BuildError(Exception):
    pass


def log(msg: str) -> None:
    print(f"build_extension: {msg}", file=sys.stderr, flush=True)


def blender_ext_path() -> Path:
    """Blender's extension command line tool, from the installed bpy module (found without importing bpy)."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.origin:
        raise BuildError("the bpy module is not installed in this Python (run `make venv` first)")
    bpy_dir = Path(spec.origin).parent
    hits = sorted(glob.glob(str(bpy_dir / "*" / "scripts" / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py")))
    if not hits:
        raise BuildError(f"Blender's blender_ext.py not found under {bpy_dir}")
    return Path(hits[-1])


def load_blender_ext(path: Path):
    """Import blender_ext.py as a module, to use Blender's own wheel-tag -> platform mapping."""
    spec = importlib.util.spec_from_file_location("_handar_blender_ext", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def core_version(source: Path = ROOT) -> str:
    text = (source / "blender_handar" / "__init__.py").read_text(encoding="utf-8")
    m = re.search(r'^__version__\s*=\s*["\']([^"\']+)["\']', text, re.M)
    if not m:
        raise BuildError("no __version__ in blender_handar/__init__.py")
    return m.group(1)


def wheel_platforms(bext, wheel: Path) -> list[str]:
    tag = wheel.stem.split("-")[-1]
    return bext.blender_platforms_from_wheel_platform(tag)


def find_wheel(bext, wheels_dir: Path, platform: str) -> Path | None:
    for w in sorted(wheels_dir.glob(WHEEL_PREFIX + "*.whl")):
        if platform in wheel_platforms(bext, w):
            return w
    return None


def ensure_wheel(bext, wheels_dir: Path, platform: str) -> Path:
    have = find_wheel(bext, wheels_dir, platform)
    if have is not None:
        log(f"wheel for {platform}: {have.name} (cached, {have.stat().st_size / 1e6:.1f} MB)")
        return have
    wheels_dir.mkdir(parents=True, exist_ok=True)
    log(f"downloading {WHEEL_PROJECT}=={WHEEL_VERSION} for {platform} ({PLATFORMS[platform]}) ...")
    t0 = time.perf_counter()
    cmd = [sys.executable, "-m", "pip", "download", "--disable-pip-version-check", "--quiet",
           "--only-binary=:all:", "--no-deps", "--python-version", PYTHON_VERSION,
           "--platform", PLATFORMS[platform], f"{WHEEL_PROJECT}=={WHEEL_VERSION}", "-d", str(wheels_dir)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise BuildError(f"pip download of the {platform} wheel failed: {last}")
    got = find_wheel(bext, wheels_dir, platform)
    if got is None:
        raise BuildError(f"pip download gave no {WHEEL_PREFIX}*.whl for {platform} in {wheels_dir}")
    log(f"  {got.name} ({got.stat().st_size / 1e6:.1f} MB, {time.perf_counter() - t0:.1f} s)")
    return got


def manifest_text(text: str, version: str, wheels: list[str], platforms: list[str]) -> str:
    """The manifest with ``version`` and the generated wheels/platforms block replaced."""
    text, n = re.subn(r'^version\s*=\s*"[^"]*"', f'version = "{version}"', text, count=1, flags=re.M)
    if n != 1:
        raise BuildError("blender_manifest.toml has no top-level version line")
    start, end = text.find(BEGIN), text.find(END)
    if start < 0 or end < start:
        raise BuildError(f"blender_manifest.toml lacks the '{BEGIN}' ... '{END}' block")
    block = "\n".join([
        BEGIN,
        "wheels = [",
        *[f'  "{w}",' for w in wheels],
        "]",
        "platforms = [" + ", ".join(f'"{p}"' for p in platforms) + "]",
        "",
    ])
    return text[:start] + block + text[end:]


def write_if_changed(path: Path, text: str) -> bool:
    if path.read_text(encoding="utf-8") == text:
        return False
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)
    return True


def run_tool(tool: Path, *args: str) -> str:
    cmd = [sys.executable, str(tool), *args]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    out = (proc.stdout + proc.stderr).strip()
    if proc.returncode != 0:
        lines = [ln for ln in out.splitlines() if ln.strip()]
        err = next((ln for ln in lines if "error" in ln.lower()), lines[-1] if lines else "(no output)")
        raise BuildError(f"blender_ext {args[0]} failed: {err.strip()}")
    return out


def build(platforms: list[str], output_dir: Path, wheels_dir: Path | None = None, validate: bool = True,
          source: Path = ROOT) -> list[Path]:
    """Build (and validate) the zip(s) for ``platforms`` from the extension source folder ``source``."""
    t0 = time.perf_counter()
    source = Path(source).resolve()
    manifest = source / "blender_manifest.toml"
    if not manifest.is_file():
        raise BuildError(f"no blender_manifest.toml in {source}")
    wheels_dir = Path(wheels_dir).resolve() if wheels_dir else source / "wheels"
    tool = blender_ext_path()
    bext = load_blender_ext(tool)
    version = core_version(source)
    log(f"HandAR {version}; Blender tool {tool.relative_to(tool.parents[5])}")

    if not wheels_dir.is_relative_to(source):
        raise BuildError(f"the wheels folder {wheels_dir} must be inside the source folder {source}")
    wheels = [ensure_wheel(bext, wheels_dir, p) for p in platforms]
    # Relative to the source folder, without resolving symlinks (a linked cached wheel stays inside it).
    rel = [f"./{w.relative_to(source).as_posix()}" for w in wheels]

    original = manifest.read_text(encoding="utf-8")
    linux_rel = [r for r, p in zip(rel, platforms) if p == "linux-x64"]
    if not linux_rel:
        linux_rel = [f"./{ensure_wheel(bext, wheels_dir, 'linux-x64').relative_to(source).as_posix()}"]
    linux = manifest_text(original, version, linux_rel, ["linux-x64"])
    wanted = manifest_text(original, version, rel, list(platforms))
    split = list(platforms) != ["linux-x64"]
    if write_if_changed(manifest, wanted):
        log("blender_manifest.toml: version/wheels/platforms updated")

    output_dir.mkdir(parents=True, exist_ok=True)
    try:
        args = ["build", "--source-dir", str(source), "--output-dir", str(output_dir)]
        if split:
            args.append("--split-platforms")
        log("building with blender_ext.py " + " ".join(args[0:1] + args[5:]) + f" -> {output_dir}")
        out = run_tool(tool, *args)
        for line in out.splitlines():
            if line.startswith(("building:", "created:")) or "warning" in line.lower():
                log("  " + line.strip())
    finally:
        if split:  # leave the committed Linux-only manifest in the working tree
            write_if_changed(manifest, linux)
    if split:
        zips = [output_dir / f"handar-{version}-{p.replace('-', '_')}.zip" for p in platforms]
    else:
        zips = [output_dir / f"handar-{version}.zip"]
    for z in zips:
        if not z.is_file():
            raise BuildError(f"expected {z} was not written")
        if validate:
            run_tool(tool, "validate", str(z))
            log(f"validated {z.name} ({z.stat().st_size / 1e6:.1f} MB)")
    log(f"done in {time.perf_counter() - t0:.1f} s")
    return zips


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="build_extension", description=__doc__.split("\n\n")[0])
    ap.add_argument("--all-platforms", action="store_true",
                    help="also fetch the Windows and macOS wheels and build one zip per platform")
    ap.add_argument("--platform", action="append", choices=sorted(PLATFORMS), dest="platforms",
                    help="build for these platforms only (repeatable; more than Linux alone splits per platform)")
    ap.add_argument("--output-dir", default=str(ROOT / "dist"), help="where the zips go (default: dist/)")
    ap.add_argument("--source-dir", default=str(ROOT), help="the extension source folder (default: this repository)")
    ap.add_argument("--wheels-dir", default=None, help="wheel cache inside the source folder (default: wheels/)")
    ap.add_argument("--no-validate", action="store_true", help="skip `blender_ext.py validate` on the zips")
    args = ap.parse_args(argv)
    if args.all_platforms:
        platforms = list(PLATFORMS)
    else:
        platforms = list(dict.fromkeys(args.platforms or DEFAULT_PLATFORMS))
    try:
        zips = build(platforms, Path(args.output_dir).resolve(), args.wheels_dir and Path(args.wheels_dir).absolute(),
                     validate=not args.no_validate, source=Path(args.source_dir))
    except BuildError as exc:
        print(f"build_extension: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("build_extension: interrupted", file=sys.stderr)
        return 130
    for z in zips:
        print(z)
    return 0


if __name__ == "__main__":
    sys.exit(main())
