"""Run the emulated LEA drive/controller as a process on a CAN bus.

It reads strut state and rig control from the bus, runs the ride controller
and the LEA model at 1 kHz on its own (wall) clock, and sends force demand and
drive status (see ``learig.drivers.emulated``). Stop it with Ctrl-C or SIGTERM,
or give ``--duration``.
"""

from __future__ import annotations

import argparse
import gc
import logging
import signal
import sys
from collections.abc import Sequence
from types import FrameType
from typing import TYPE_CHECKING

from learig.drivers.bus import open_bus
from learig.drivers.database import load_database
from learig.drivers.emulated import DriveConfig, DriveNode, EmulatedDrive, load_gain_file
from learig.plant_rt.clock import realtime_setup
from learig.plant_rt.params import ParamSet, load_params

if TYPE_CHECKING:
    from learig.control.gains import RideGain


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of ``learig drive``."""
    parser.add_argument("--bus", help="virtual[:CH], socketcan:IFACE or udp_multicast[:GROUP] "
                        "(default: python-can's configuration, else virtual)")
    parser.add_argument("--dbc", help="DBC file (default: the shipped learig_rig.dbc)")
    parser.add_argument("--params", help="vehicle parameter YAML (default: Table 1)")
    parser.add_argument("--gains", help="ride gain file (JSON or YAML), or 'tuned' to tune "
                        "alpha, beta on the road (learig.calibration.ride); default: LQR "
                        "with the default weights")
    parser.add_argument("--safe-state", choices=("zero", "passive"), default="zero",
                        help="target of the fault ramp (default: zero)")
    parser.add_argument("--ramp-time", type=float, default=0.020,
                        help="fault ramp time, s (default 0.020)")
    parser.add_argument("--strut-timeout", type=float,
                        help="strut-state timeout, s (default: the DBC's E2ETimeoutMs)")
    parser.add_argument("--rig-timeout", type=float,
                        help="RigControl timeout, s (default: the DBC's E2ETimeoutMs)")
    parser.add_argument("--duration", type=float, help="run this many seconds, then exit")
    parser.add_argument("--lockstep", action="store_true",
                        help="step once per plant cycle at the plant's time, answering each "
                        "(with learig plant --lockstep --dut external); default: a 1 kHz "
                        "wall-clock loop")
    parser.add_argument("--rt-priority", type=int, default=0,
                        help="run the loop under SCHED_FIFO at this priority, memory locked "
                        "(1..99; needs "
                        "CAP_SYS_NICE); default 0: normal scheduling")
    parser.add_argument("--log-level", default="INFO", help="logging level (default INFO)")


def run(args: argparse.Namespace) -> int:
    """Build the drive, open the bus and run until stopped; returns the exit status."""
    logging.basicConfig(level=getattr(logging, str(args.log_level).upper(), logging.INFO),
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    params = load_params(args.params)
    gains = _gains(args.gains, params)
    config = DriveConfig(safe_state=args.safe_state, ramp_time=args.ramp_time,
                         strut_timeout=args.strut_timeout, rig_timeout=args.rig_timeout)
    drive = EmulatedDrive(params, gains, config, load_database(args.dbc))
    stopping = False

    def _stop(signum: int, frame: FrameType | None) -> None:
        nonlocal stopping
        stopping = True

    signal.signal(signal.SIGTERM, _stop)
    log = logging.getLogger("learig.drive")
    if args.rt_priority:
        refused = realtime_setup(args.rt_priority, warn=False)
        for msg in refused:
            log.warning("%s", msg)
        if not any(msg.startswith("SCHED_FIFO") for msg in refused):
            log.info("SCHED_FIFO priority %d", args.rt_priority)
    gc.collect()
    gc.freeze()  # the set-up objects never need collecting: shorter pauses in the loop
    with open_bus(args.bus) as bus:
        node = DriveNode(bus, drive)
        try:
            run = node.run_lockstep if args.lockstep else node.run
            steps = run(args.duration, stop=lambda: stopping)
        except KeyboardInterrupt:
            steps = drive.step_count
    # (the E2E counts last: a reader takes the dict up to the line's end)
    log.info("drive stopped after %d steps; state %s, faults %s; frames failed E2E %d, not "
             "the drive's %d; error frames %d; sends failed %d; E2E %s", steps,
             drive.state.name, drive.faults.name, drive.rx_failures, drive.foreign_frames,
             node.monitor.error_frames, node.tx_errors,
             {ep.name: ep.receiver.summary() for ep in (drive.rx_state, drive.rx_truth,
                                                        drive.rx_rig, drive.rx_body)
              if ep.receiver})
    return 0


def _gains(spec: str | None, params: ParamSet) -> dict[str, RideGain] | None:
    if not spec:
        return None
    if spec == "tuned":
        from learig.calibration.ride import design_ride

        return {axle: design_ride(params, axle).delay_aware for axle in ("front", "rear")}
    return load_gain_file(spec)


def main(argv: Sequence[str] | None = None) -> int:
    """Stand-alone entry (``python -m learig.rig.commands.drive``), same as ``learig drive``."""
    from learig.errors import LearigError

    parser = argparse.ArgumentParser(prog="learig drive", description=__doc__)
    configure(parser)
    try:
        return run(parser.parse_args(argv))
    except LearigError as err:
        print(f"learig drive: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
