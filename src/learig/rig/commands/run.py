"""Run a test sequence (a library name or a YAML file) on the rig and write
DIR/evidence.mcap, DIR/report.html, DIR/summary.json and DIR/junit.xml.
Exit status 0 PASS, 1 FAIL, 2 ERROR. Default: the paper's ride sequence,
ride_b_road_22, on the embedded default (emulated drive, virtual bus and clock)."""

from __future__ import annotations

import argparse
import sys

from learig.rig.api import RigConfig


def add_rig_options(parser: argparse.ArgumentParser) -> None:
    """The options every command that starts a rig takes."""
    parser.add_argument("--clock", choices=("virtual", "realtime"), default="virtual",
                        help="lockstep simulated time (default) or the wall clock")
    parser.add_argument("--bus", default="virtual",
                        help="virtual (default), udp_multicast, or socketcan:CHANNEL")
    parser.add_argument("--dut", choices=("emulated", "external"), default="emulated",
                        help="emulated drive started by learig (default), or one on the bus")
    parser.add_argument("--lockstep", action="store_true",
                        help="virtual clock with an external DUT: wait for each answer")
    parser.add_argument("--seed", type=int, default=1, help="road seed (default 1)")
    parser.add_argument("--speed", type=float, default=22.0, help="speed, m/s")
    parser.add_argument("--params", metavar="FILE", help="parameter file (default Table 1)")
    parser.add_argument("--rig-id", default="rig0", help="rig name (default rig0)")
    parser.add_argument("--out", metavar="DIR", help="folder for everything the run writes")
    parser.add_argument("--telemetry", action=argparse.BooleanOptionalAction, default=None,
                        help="Zenoh telemetry on 127.0.0.1 (default: on with --clock realtime)")
    parser.add_argument("--cpu", type=int, metavar="N",
                        help="real time: pin the loop to CPU N (an isolated core; default the "
                        "last CPU this process may use); the recorder runs on the others")
    parser.add_argument("--spin-us", type=float, default=RigConfig.spin_us, metavar="US",
                        help="real time: busy-wait this long before each deadline (default "
                        f"{RigConfig.spin_us:g}, room for the warm-up); the period (1000) or "
                        "more never sleeps")
    parser.add_argument("--warm-up", action=argparse.BooleanOptionalAction,
                        default=RigConfig.warm_up,
                        help="real time: rehearse each cycle on a shadow loop before its "
                        "deadline, so that it runs from warm caches (default on)")


def rig_config(args: argparse.Namespace) -> RigConfig:
    """The rig configuration from the common options."""
    return RigConfig(clock=args.clock, bus=args.bus, dut=args.dut, lockstep=args.lockstep,
                     seed=args.seed, speed=args.speed, params=args.params, rig_id=args.rig_id,
                     telemetry=args.telemetry, cpu=args.cpu, spin_us=args.spin_us,
                     warm_up=args.warm_up)


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the ``run`` options."""
    parser.add_argument("sequence", nargs="?", default="ride_b_road_22",
                        help="library sequence name (learig sequences) or a sequence file")
    add_rig_options(parser)
    parser.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                        help="progress bar (default: on a terminal, not in CI)")


def run(args: argparse.Namespace) -> int:
    """Load (validate) and run; print the verdict line."""
    from learig.test_sequences.library import find
    from learig.test_sequences.runner import run_sequence, summary_line

    seq = find(args.sequence)  # a bad file raises SequenceError: exit 2, nothing runs
    out = args.out or f"out/{seq.name}"
    outcome = run_sequence(seq, out, rig_config(args), progress=args.progress)
    print(summary_line(outcome))
    if outcome.exit_status:
        print(f"learig run: {outcome.report.verdict}", file=sys.stderr)
    return outcome.exit_status
