"""Export an ISO 8608 road profile (left and right tracks) as CSV with columns
distance_m, left_m, right_m, for other tools and for review."""

from __future__ import annotations

import argparse
import sys

from learig.plant_rt.physics.road import DEFAULT_DX, DEFAULT_HIGHPASS, synthesize
from learig.plant_rt.road_io import write_csv


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the ``road`` options."""
    parser.add_argument("--class", dest="road_class", default="B", help="ISO 8608 class A..H")
    parser.add_argument("--length", type=float, default=2000.0, help="length, m")
    parser.add_argument("--seed", type=int, default=1, help="random seed")
    parser.add_argument("--dx", type=float, default=DEFAULT_DX, help="sample spacing, m")
    parser.add_argument("--highpass", type=float, default=DEFAULT_HIGHPASS,
                        help="high-pass cut-off, cycles/m (0: only remove the mean)")
    parser.add_argument("--out", metavar="FILE", help="output CSV (default: stdout)")


def run(args: argparse.Namespace) -> int:
    """Synthesize the road and write it."""
    profile = synthesize(args.road_class, args.length, args.seed, dx=args.dx,
                         highpass_cutoff=args.highpass)
    if args.out:
        write_csv(profile, args.out)
        print(f"wrote {args.out}: {profile.description}, {profile.left.size} samples",
              file=sys.stderr)
    else:
        write_csv(profile, sys.stdout)
    return 0
