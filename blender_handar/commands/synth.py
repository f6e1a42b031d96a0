"""``handar synth``: render a synthetic stereo hand session with ground truth (needs the bpy module)."""

from __future__ import annotations

import sys
from pathlib import Path

HELP = "render a synthetic stereo hand session with ground truth (Blender)"


def add_arguments(p):
    p.add_argument("--out", required=True, help="session folder to create (must not exist or be empty)")
    p.add_argument("--frames", type=int, default=None, help="frame count (default: demo 120, postures 60, "
                   "static 30, interaction 120)")
    p.add_argument("--seed", type=int, default=0, help="random seed; the same seed gives the same session")
    p.add_argument("--preset", default="demo", help="demo | postures | static | interaction")
    p.add_argument("--skin", type=int, default=None, help="skin tone 0 (very light) .. 7 (very dark); default varies")
    p.add_argument("--background", default="mixed",
                   help="plain | gradient | textured | cluttered | skinwall | room | mixed | none")
    p.add_argument("--engine", default="workbench", help="workbench (fast) | cycles | eevee (slow without a GPU)")
    p.add_argument("--baseline", type=float, default=0.060, help="stereo baseline in metres (default 0.06)")
    p.add_argument("--size", default="640x480", help="image size WIDTHxHEIGHT (default 640x480)")
    p.add_argument("--focal", type=float, default=None, help="focal length in pixels (default 600 at 640 "
                   "wide, scaled with --size)")
    p.add_argument("--fps", type=float, default=30.0, help="frames per second written to session.json")
    p.add_argument("--distortion", default="none",
                   help="lens distortion applied as a post-warp: none | mild | strong | k1[,k2,p1,p2,k3]")
    p.add_argument("--hand-size", type=float, default=None, help="hand scale, 1.0 = palm 85 mm wide (default "
                   "varies slightly)")
    p.add_argument("--sleeve", default="random", help="yes | no | random: a sleeve over the forearm")
    p.add_argument("--face", default="random", help="yes | no | random: a face-like skin-coloured distractor")
    p.add_argument("--face-distance", type=float, default=None, metavar="M",
                   help="the face's distance from the camera in metres (default 0.9-1.4: behind the hands, as seen "
                   "by a head-mounted pair; 0.5-0.8: a desk stereo camera facing the user, the face within reach)")
    p.add_argument("--image-format", default="jpg", help="jpg (default) | png | bmp")
    p.add_argument("--jpeg-quality", type=int, default=92)
    p.add_argument("--no-masks", action="store_true", help="do not write the per-pixel label masks")
    p.add_argument("--samples", type=int, default=16, help="Cycles/Eevee samples (default 16)")
    p.add_argument("--subdiv", type=int, default=0, help="extra subdivision of the (already smooth) hand mesh "
                   "(0..3, default 0; each level costs much render time)")
    p.add_argument("--noise", type=float, default=1.5, help="sensor noise sigma in grey levels (default 1.5)")


def run(args) -> int:
    from ..errors import HandARError
    from .. import synth_plan as SP

    size = SP.parse_size(args.size)
    opts = SP.SynthOptions(out=args.out, frames=args.frames, seed=args.seed, preset=args.preset, skin=args.skin,
                           background=args.background, engine=args.engine, baseline=args.baseline, size=size,
                           focal=args.focal, fps=args.fps, distortion=SP.parse_distortion(args.distortion),
                           hand_size=args.hand_size, sleeve=args.sleeve, face=args.face,
                           face_distance=args.face_distance, image_format=args.image_format, jpeg_quality=args.jpeg_quality,
                           masks=not args.no_masks, samples=args.samples, subdiv=args.subdiv, noise=args.noise)
    SP.validate(opts)
    out = Path(args.out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise HandARError(f"--out {out} exists and is not an empty folder; choose a new folder")
    try:
        import bpy  # noqa: F401
    except ImportError:
        raise HandARError("handar synth needs the bpy module (pip install bpy==5.0.1)") from None
    from ..blender.synth import render_session

    print(f"synth: preset {opts.preset}, {opts.frames} frames, {size[0]}x{size[1]}, engine {opts.engine}, "
          f"seed {opts.seed} -> {out}", file=sys.stderr, flush=True)
    res = render_session(opts)
    print(f"synth: wrote {res['frames']} frames to {res['out']} in {res['seconds']:.1f} s "
          f"({res['s_per_frame']:.2f} s/frame)", file=sys.stderr, flush=True)
    print(res["out"])
    return 0
