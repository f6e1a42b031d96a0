"""The core never imports bpy: every module of blender_handar (and the bpy subpackage's modules, which import bpy
only when called) imports with `import bpy` made to fail."""

from __future__ import annotations

import subprocess
import sys


def test_every_core_module_imports_without_bpy(root):
    code = (
        "import sys, pkgutil, importlib\n"
        "sys.modules['bpy'] = None; sys.modules['mathutils'] = None  # any `import bpy` raises ImportError\n"
        "import blender_handar\n"
        "names = [m.name for m in pkgutil.walk_packages(blender_handar.__path__, 'blender_handar.')\n"
        "         if not m.name.endswith('__main__')]  # __main__ runs the command line\n"
        "for n in names:\n"
        "    importlib.import_module(n)\n"
        "print(len(names))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=root)
    assert proc.returncode == 0, proc.stderr
    assert int(proc.stdout.strip()) >= 25  # the walk really found the package's modules


def test_cli_runs_without_bpy(root):
    code = ("import sys; sys.modules['bpy'] = None\n"
            "from blender_handar import cli\n"
            "raise SystemExit(cli.main(['--version']))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=root)
    assert proc.returncode == 0 and proc.stdout.startswith("handar ")
