"""Shared fixtures. The suite runs with ``--import-mode=importlib`` and ``pythonpath = .`` (pyproject.toml), so
``import blender_handar`` works from any clone folder name without importing the root add-on package."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def data_dir() -> Path:
    return DATA


def run_handar(*args, cwd=None, env=None, timeout=600, input=None):
    """Run ``python -m blender_handar ARGS`` in a subprocess; returns CompletedProcess (text)."""
    e = dict(os.environ)
    e["PYTHONPATH"] = str(ROOT) + os.pathsep + e.get("PYTHONPATH", "")
    if env:
        e.update(env)
    return subprocess.run([sys.executable, "-m", "blender_handar", *map(str, args)], cwd=cwd or ROOT, env=e,
                          capture_output=True, text=True, timeout=timeout, input=input)


@pytest.fixture
def handar():
    return run_handar
