"""`handar detect` command-line contract: JSON lines, --mask-dir, --debug-dir, --input-is-mask, bad files."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np

REAL = "tests/data/real_hands/images"
KEYS = {"posture", "extended_fingers", "confidence", "bbox", "palm_center", "palm_radius", "fingertips", "handedness"}


def hand_mask_picture(n=4, size=(480, 640)):
    m = np.zeros(size, np.uint8)
    cx, cy, R = 320, 300, 45
    cv2.circle(m, (cx, cy), R, 255, -1)
    cv2.rectangle(m, (cx - 34, cy), (cx + 34, size[0] - 1), 255, -1)
    for i in range(n):
        a = math.radians(-90 + (i - (n - 1) / 2) * 22)
        cv2.line(m, (int(cx + 0.8 * R * math.cos(a)), int(cy + 0.8 * R * math.sin(a))),
                 (int(cx + 2.9 * R * math.cos(a)), int(cy + 2.9 * R * math.sin(a))), 255, 19)
    return m


def test_json_masks_debug_and_bad_files(handar, tmp_path, root):
    good = [f"{REAL}/2_pic00061.jpg", f"{REAL}/1528664299.56_pic00083.jpg"]
    empty = tmp_path / "empty.png"
    empty.write_bytes(b"")
    junk = tmp_path / "junk.jpg"
    junk.write_bytes(b"not an image at all")
    out_masks, out_dbg = tmp_path / "masks", tmp_path / "dbg"
    r = handar("detect", good[0], str(empty), good[1], str(junk), str(tmp_path / "missing.png"), "--json",
               "--mask-dir", out_masks, "--debug-dir", out_dbg)
    assert r.returncode != 0
    assert "Traceback" not in r.stderr
    err = r.stderr.strip().splitlines()
    assert any("empty.png" in line for line in err)
    assert any("junk.jpg" in line for line in err)
    assert any("missing.png" in line for line in err)
    lines = [json.loads(x) for x in r.stdout.strip().splitlines()]
    assert [x["image"] for x in lines] == good  # the good files still ran, in order
    for rec in lines:
        assert rec["width"] == 800 and rec["height"] == 600
        assert rec["hands"], rec
        areas = []
        for h in rec["hands"]:
            assert KEYS <= set(h)
            assert h["posture"] in ("open", "point", "grab", "other")
            assert h["handedness"] in ("left", "right", "unknown")
            areas.append(h["bbox"][2] * h["bbox"][3])
        assert len(rec["hands"]) <= 2
    assert lines[0]["hands"][0]["posture"] == "open" and lines[0]["hands"][0]["extended_fingers"] == 5
    assert lines[1]["hands"][0]["posture"] == "point"
    for g in good:
        stem = g.rsplit("/", 1)[1][:-4]
        m = cv2.imread(str(out_masks / f"{stem}_mask.png"), cv2.IMREAD_UNCHANGED)
        assert m is not None and m.shape == (600, 800) and m.dtype == np.uint8
        assert set(np.unique(m)) == {0, 255}
        assert (out_dbg / f"{stem}_debug.png").exists()
    # the mask covers the reported palm centre
    h0 = lines[0]["hands"][0]
    m0 = cv2.imread(str(out_masks / "2_pic00061_mask.png"), cv2.IMREAD_GRAYSCALE)
    assert m0[int(h0["palm_center"][1]), int(h0["palm_center"][0])] == 255


def test_readable_output_and_input_is_mask(handar, tmp_path):
    p = tmp_path / "hand_mask.png"
    cv2.imwrite(str(p), hand_mask_picture(4))
    r = handar("detect", str(p), "--input-is-mask", "--json")
    assert r.returncode == 0, r.stderr
    rec = json.loads(r.stdout)
    assert rec["hands"][0]["extended_fingers"] == 4 and rec["hands"][0]["posture"] == "open"
    r = handar("detect", str(p), "--input-is-mask")
    assert r.returncode == 0 and "open" in r.stdout and "4 fingers" in r.stdout


def test_gray_and_16bit_inputs(handar, tmp_path, root):
    img = cv2.imread(str(root / REAL / "2_pic00061.jpg"))
    g = tmp_path / "gray.png"
    cv2.imwrite(str(g), cv2.cvtColor(img, cv2.COLOR_BGR2GRAY))
    d16 = tmp_path / "deep.png"
    cv2.imwrite(str(d16), img.astype(np.uint16) * 257)
    r = handar("detect", str(g), str(d16), "--json")
    assert r.returncode == 0, r.stderr
    gray_rec, deep_rec = [json.loads(x) for x in r.stdout.strip().splitlines()]
    assert gray_rec["hands"] == []  # no colour: no skin, nothing reported (never a crash)
    assert deep_rec["hands"] and deep_rec["hands"][0]["posture"] == "open"
