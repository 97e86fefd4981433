"""Live terminal dashboard of a rig's Zenoh telemetry: per-corner strut travel
and force against limits, body motion, drive temperatures and faults, rig
timing health, sequence step and progress. Waits for the rig, survives plant
restarts and says STALE when samples stop. Read-only: nothing it sends can
change the rig."""

from __future__ import annotations

import argparse
import time

from rich.console import Console
from rich.live import Live

from learig.telemetry.config import DEFAULT_PORT
from learig.telemetry.keys import DEFAULT_RIG
from learig.telemetry.monitor import DEFAULT_STALE_S, Monitor


def add_zenoh_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--rig``, ``--zenoh-config`` and ``--port`` (shared with ``learig view``)."""
    parser.add_argument("--rig", default=DEFAULT_RIG, metavar="ID",
                        help=f"rig id, the key prefix learig/<ID>/ (default {DEFAULT_RIG})")
    parser.add_argument("--zenoh-config", metavar="FILE",
                        help="Zenoh JSON5 config (lab network, TLS); default $ZENOH_CONFIG, "
                             "else loopback: connect to tcp/127.0.0.1:PORT")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT,
                        help=f"hub port of the loopback default (default {DEFAULT_PORT})")


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the ``monitor`` options."""
    add_zenoh_options(parser)
    parser.add_argument("--once", action="store_true",
                        help="wait for the first plant sample (up to --duration, default 10 s), "
                             "print one frame and exit (status 1 if no data came)")
    parser.add_argument("--duration", type=float, metavar="S",
                        help="stop after S seconds (default: until Ctrl-C)")
    parser.add_argument("--stale", type=float, default=DEFAULT_STALE_S, metavar="S",
                        help=f"data is STALE after S s without a sample "
                             f"(default {DEFAULT_STALE_S})")
    parser.add_argument("--refresh", type=float, default=10.0, metavar="HZ",
                        help="screen refresh rate (default 10 Hz)")


def run(args: argparse.Namespace) -> int:
    """Run the dashboard; exit 0 (``--once``: 1 if no sample arrived)."""
    console = Console()
    with Monitor(args.rig, args.zenoh_config, port=args.port, stale_after=args.stale) as mon:
        if args.once:
            got = mon.wait_for("plant/state", args.duration if args.duration else 10.0)
            time.sleep(min(0.2, 2 * args.stale))  # let the other streams land too
            console.print(mon.state.render())
            return 0 if got else 1
        deadline = None if args.duration is None else time.monotonic() + args.duration
        period = 1.0 / max(args.refresh, 0.5)
        try:
            with Live(mon.state.render(), console=console, auto_refresh=False,
                      screen=False) as live:
                while deadline is None or time.monotonic() < deadline:
                    time.sleep(period)
                    live.update(mon.state.render(), refresh=True)
        except KeyboardInterrupt:
            pass
    return 0
