"""Render the synthetic sessions the tracking benchmark is measured on, into one folder, by ``handar synth``.

    .venv/bin/python tools/render_eval_sessions.py --out /tmp/handar_eval            # all of them (~10-25 min)
    .venv/bin/python tools/render_eval_sessions.py --out DIR --set tuned             # the nine of the README tables
    .venv/bin/python tools/render_eval_sessions.py --out DIR --set fresh             # ten never looked at while tuning
    .venv/bin/python tools/render_eval_sessions.py --out DIR --set long              # three 4 s statics (jitter)
    .venv/bin/python tools/bench_tracking.py DIR/* sample_scenes/demo                 # then measure

``tuned``: the sessions the tracker's rules were developed on (seed 1 static and demo, static seeds 3, 23, 41, demo
seeds 7, 23, 31; the sample session sample_scenes/demo is in the repository). Their figures are optimistic: rules
were kept when they helped these. ``fresh``: static seeds 51-56 and demo seeds 61-64, rendered in the fifth session
to measure what the tracker does on hands, rooms and motions it was not tuned on. ``long``: static seeds 81-83, 120
frames (4 s) each, rendered in the seventh session: a 30-frame static is one second, mostly the filter's start-up,
and hides the slow toggles (a far end jumping between two fingertips) that a hand held still for seconds shows; not
in ``all`` (the 19-session tables of the README are tuned + fresh + the sample session). A session already complete in the
folder (same preset, seed and frame count) is left alone, so an interrupted run resumes. Workbench engine, ~0.6 s a
frame on an idle core (both views).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# (name, preset, seed, frames)
TUNED = [("static", "static", 1, 30), ("static3", "static", 3, 30), ("demo", "demo", 1, 60),
         ("demo7", "demo", 7, 60), ("held_static23", "static", 23, 30), ("held_demo31", "demo", 31, 45),
         ("held_static41", "static", 41, 20), ("held_demo23", "demo", 23, 60)]
FRESH = [(f"static{s}", "static", s, 30) for s in range(51, 57)] + [(f"demo{s}", "demo", s, 60) for s in range(61, 65)]
LONG = [(f"static{s}", "static", s, 120) for s in range(81, 84)]


def complete(folder: Path, preset: str, seed: int, frames: int) -> bool:
    try:
        h = json.loads((folder / "session.json").read_text())
    except (OSError, ValueError):
        return False
    s = h.get("synthetic", {})
    return bool(h.get("complete")) and h.get("frame_count") == frames and s.get("preset") == preset \
        and s.get("seed") == seed and (folder / "ground_truth.jsonl").is_file()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, help="folder to render the sessions into (one sub-folder each)")
    ap.add_argument("--set", choices=("tuned", "fresh", "long", "all"), default="all")
    args = ap.parse_args(argv)
    todo = (TUNED if args.set in ("tuned", "all") else []) + (FRESH if args.set in ("fresh", "all") else []) \
        + (LONG if args.set == "long" else [])
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for k, (name, preset, seed, frames) in enumerate(todo, 1):
        folder = out / name
        if complete(folder, preset, seed, frames):
            print(f"[{k}/{len(todo)}] {name}: already complete", file=sys.stderr)
            continue
        print(f"[{k}/{len(todo)}] {name}: handar synth --preset {preset} --seed {seed} --frames {frames}",
              file=sys.stderr)
        if folder.exists() and any(folder.iterdir()):
            # an interrupted or different render: kept aside (handar synth only writes into a new folder)
            n = 1
            while folder.with_name(f"{name}.old{n}").exists():
                n += 1
            folder.rename(folder.with_name(f"{name}.old{n}"))
            print(f"  (the incomplete {name} is now {name}.old{n})", file=sys.stderr)
        cmd = [sys.executable, "-m", "blender_handar", "synth", "--preset", preset, "--seed", str(seed),
               "--frames", str(frames), "--out", str(folder)]
        r = subprocess.run(cmd, cwd=ROOT)
        if r.returncode != 0:
            print(f"render_eval_sessions: {name} failed (exit {r.returncode})", file=sys.stderr)
            return r.returncode
    print(" ".join(str(out / n) for n, *_ in todo))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
