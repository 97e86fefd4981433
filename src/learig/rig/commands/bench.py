"""Run the benchmark suite and print each figure's median, target and ratio
(ratio > 1 meets the target). Doubles as a rig PC's self-qualification. ``--soak``
runs only the 30-minute real-time soak (overruns, dropped samples, memory growth)."""

from __future__ import annotations

import argparse
import json
import os

from learig.benchmarks import SUITES, run_suites


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the ``bench`` options."""
    parser.add_argument("--json", action="store_true",
                        help='print one object: name -> {"median", "unit", ...}')
    parser.add_argument("--suite", action="append", choices=sorted(SUITES),
                        help="run only this suite (repeatable)")
    parser.add_argument("--repeat", type=int, default=3, metavar="N",
                        help="repeats of the whole-run figures (default 3; medians reported)")
    parser.add_argument("--soak", "--soak-seconds", nargs="?", const=-1.0, type=float, default=None,
                        metavar="SECONDS", dest="soak_seconds",
                        help="only the real-time soak with the emulated drive (default "
                        "30 min, or LEARIG_SOAK_SECONDS; --soak 60 for a quick check)")


def run(args: argparse.Namespace) -> int:
    """Run the suites; exit 0 (figures are reported, not judged here)."""
    suites = args.suite
    if args.soak_seconds is not None:
        suites = ["soak"]
        if args.soak_seconds > 0:
            os.environ["LEARIG_SOAK_SECONDS"] = str(args.soak_seconds)
    figures = run_suites(suites, repeat=max(1, args.repeat))
    if args.json:
        print(json.dumps({f.name: f.as_json() for f in figures}, indent=2))
        return 0
    head = f"{'figure':<32}{'median':>14}{'p99':>12}{'max':>12}  {'unit':<8}"
    print(f"{head}{'target':>10}{'ratio':>8}")
    for f in figures:
        p99 = f"{f.p99:.3g}" if f.p99 is not None else "-"
        mx = f"{f.max:.3g}" if f.max is not None else "-"
        tgt = ("<= " if f.better == "lower" else ">= ") + f"{f.target:g}" if f.target else "-"
        ratio = f"{f.ratio:.2f}" if f.ratio is not None else "-"
        print(f"{f.name:<32}{f.median:>14.4g}{p99:>12}{mx:>12}  {f.unit:<8}{tgt:>10}{ratio:>8}")
    return 0
