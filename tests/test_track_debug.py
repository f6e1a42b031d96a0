"""`handar track --debug-dir`: one picture per (Nth) pair showing what the tracker saw, left | right view."""

import json
import os
import subprocess
import sys

import cv2
import numpy as np
import pytest


def rows(path):
    return [json.loads(ln) for ln in path.read_text().splitlines() if ln.strip()]


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory, root):
    def run_handar(*args):
        env = dict(os.environ, PYTHONPATH=str(root) + os.pathsep + os.environ.get("PYTHONPATH", ""))
        return subprocess.run([sys.executable, "-m", "blender_handar", *map(str, args)], cwd=root, env=env,
                              capture_output=True, text=True, timeout=600)

    d = tmp_path_factory.mktemp("trackdbg")
    ses = root / "sample_scenes" / "demo"
    plain = run_handar("track", "--calib", ses / "calibration.yml", "--left", str(ses / "left" / "*.jpg"), "--right",
                       str(ses / "right" / "*.jpg"), "--out", d / "plain.jsonl", "--quiet")
    dbg = run_handar("track", "--calib", ses / "calibration.yml", "--left", str(ses / "left" / "*.jpg"), "--right",
                     str(ses / "right" / "*.jpg"), "--out", d / "dbg.jsonl", "--quiet", "--debug-dir", d / "pics",
                     "--debug-every", 50)
    assert plain.returncode == 0 and dbg.returncode == 0, plain.stderr + dbg.stderr
    return d, ses


def test_debug_pictures_every_nth_pair_without_changing_the_tracking(demo_run):
    d, ses = demo_run
    assert (d / "dbg.jsonl").read_bytes() == (d / "plain.jsonl").read_bytes()
    names = sorted(p.name for p in (d / "pics").iterdir())
    assert names == ["000000_debug.jpg", "000050_debug.jpg", "000100_debug.jpg"]
    left = cv2.imread(str(ses / "left" / "000050.jpg"))
    pic = cv2.imread(str(d / "pics" / "000050_debug.jpg"))
    h, w = left.shape[:2]
    assert pic.shape == (h, 2 * w, 3)          # left view | right view


def test_debug_picture_shows_the_anchor_mask_and_axes(demo_run):
    d, ses = demo_run
    row = rows(d / "dbg.jsonl")[50]
    anchor = next(h for h in row["hands"] if h["role"] == "anchor")
    left = cv2.imread(str(ses / "left" / "000050.jpg")).astype(int)
    pic = cv2.imread(str(d / "pics" / "000050_debug.jpg")).astype(int)[:, : left.shape[1]]
    # around the palm centre the hand mask is tinted green: most pixels within 30 px gain green over red and blue
    u, v = (int(round(x)) for x in anchor["palm_center_px"])
    patch = (slice(v - 30, v + 30), slice(u - 30, u + 30))
    diff = (pic[patch] - left[patch]).reshape(-1, 3)
    greener = (diff[:, 1] > 20) & (diff[:, 1] > diff[:, 0] + 30) & (diff[:, 1] > diff[:, 2] + 30)
    assert greener.mean() > 0.6, greener.mean()
    # ... while the background far from any hand is the photo itself
    assert np.abs(pic[5:30, 420:620] - left[5:30, 420:620]).mean() < 4
    # the palm axes are drawn: strongly red (X), green (Y) and blue (Z) pixels that the photo does not have
    changed = np.abs(pic - left).sum(axis=2) > 120
    assert changed.sum() > 2000


@pytest.mark.parametrize("extra,needle", [(["--debug-every", "0"], "--debug-every"),
                                          (["--debug-dir", "FILE"], "is a file")])
def test_debug_bad_input_is_one_line(handar, root, tmp_path, extra, needle):
    f = tmp_path / "a_file.txt"
    f.write_text("x")
    extra = [str(f) if a == "FILE" else a for a in extra]
    if "--debug-dir" not in extra:
        extra += ["--debug-dir", str(tmp_path / "pics")]
    ses = root / "sample_scenes" / "demo"
    r = handar("track", "--calib", ses / "calibration.yml", "--left", str(ses / "left" / "*.jpg"), "--right",
               str(ses / "right" / "*.jpg"), "--out", tmp_path / "t.jsonl", *extra, cwd=tmp_path)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1 and needle in lines[0] and "Traceback" not in r.stderr, r.stderr
