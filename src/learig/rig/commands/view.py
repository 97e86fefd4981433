"""Rerun view of a rig's telemetry: live from Zenoh, or offline from an evidence
file (``learig view run.mcap --save run.rrd``). Logs per-corner series (travel,
force demand vs actual), body motion, a simple 3D body and wheels pose and rig
health, with the learig blueprint, to a spawned viewer or an .rrd file."""

from __future__ import annotations

import argparse
import sys
import time

from learig.rig.commands.monitor import add_zenoh_options
from learig.telemetry.monitor import Monitor
from learig.telemetry.rerun_view import RerunLogger, close_recording, log_records, open_recording


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the ``view`` options."""
    parser.add_argument("evidence", nargs="?", metavar="EVIDENCE.mcap",
                        help="evidence file to view offline (default: live from Zenoh)")
    parser.add_argument("--save", metavar="FILE.rrd",
                        help="write an .rrd file instead of spawning a viewer")
    parser.add_argument("--duration", type=float, metavar="S",
                        help="live: stop after S seconds (default: until Ctrl-C)")
    add_zenoh_options(parser)


def run(args: argparse.Namespace) -> int:
    """Log the view; exit 0."""
    rec = open_recording(args.rig, save=args.save, spawn=args.save is None)
    try:
        if args.evidence:
            from learig.telemetry.evidence import records_from_evidence

            n = log_records(rec, records_from_evidence(args.evidence))
            print(f"logged {n} records from {args.evidence}"
                  + (f" to {args.save}" if args.save else ""), file=sys.stderr)
            return 0
        logger = RerunLogger(rec)
        with Monitor(args.rig, args.zenoh_config, port=args.port,
                     on_sample=lambda stream, sample: logger.log(stream, sample)) as mon:
            deadline = None if args.duration is None else time.monotonic() + args.duration
            try:
                while deadline is None or time.monotonic() < deadline:
                    time.sleep(0.1)
            except KeyboardInterrupt:
                pass
            status = mon.state.status()
        print(f"logged {logger.samples} live samples (rig {args.rig}: {status})"
              + (f" to {args.save}" if args.save else ""), file=sys.stderr)
        return 0
    finally:
        close_recording(rec)
