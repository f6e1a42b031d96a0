"""The ``handar`` command line.

Each subcommand lives in its own module under :mod:`blender_handar.commands` and provides ``HELP`` (one line),
``add_arguments(parser)`` and ``run(args) -> int``. Modules are imported only when their command runs, so
``handar --help`` stays fast and a command that needs bpy does not load it for the others.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from . import __version__
from .errors import HandARError

# name -> (module, one-line help). Order is the order shown by --help.
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("demo", "run the end-to-end demo on the sample data kept in the repository"),
    "calibrate": ("calibrate", "calibrate one camera or a stereo pair from chessboard or ChArUco images"),
    "sources": ("sources", "probe a frame source (cameras, videos, image globs, a session) and show what it yields"),
    "synth": ("synth", "render a synthetic stereo hand session with ground truth (Blender)"),
    "detect": ("detect", "find hands in images: posture, extended fingers, palm centre and fingertips (JSON with --json)"),
    "track": ("track", "track hands in 3D from stereo pairs and write the palm pose per frame (tracking.jsonl)"),
    "bench": ("bench", "time the tracking pipeline per stage and report stereo pairs per second (one thread)"),
}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2, like every other user error
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="handar", description="HandAR: your hand as an AR marker, for Blender.")
    parser.add_argument("--version", action="version", version=f"handar {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module)
        mod = importlib.import_module(f".commands.{module}", __package__)
        mod.add_arguments(p)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    mod = importlib.import_module(f".commands.{args._module}", __package__)
    try:
        return int(mod.run(args) or 0)
    except HandARError as exc:
        print(f"handar {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"handar {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
