"""Run the built-in demo scenario on the rig: a class-B road at 22 m/s, passive
then active over the same stretch of road, closed over CAN with the DUT; prints
the ride figures and the rig's timing. (The sequence engine will run sequence
files here.)"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from learig import metrics
from learig.rig.api import Rig, RigConfig, rig_dir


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


def rig_config(args: argparse.Namespace) -> RigConfig:
    """The rig configuration from the common options."""
    return RigConfig(clock=args.clock, bus=args.bus, dut=args.dut, lockstep=args.lockstep,
                     seed=args.seed, speed=args.speed, params=args.params, rig_id=args.rig_id)


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the ``run`` options."""
    add_rig_options(parser)
    parser.add_argument("--phase", type=float, default=10.0,
                        help="seconds of each phase, passive then active (default 10)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    """Run passive then active; exit 0, or 1 when the rig went to its safe state."""
    rig = Rig(rig_config(args))
    settle = 1.0
    with rig:
        rig.set_mode("passive")
        rig.advance(args.phase)
        rig.set_mode("active")
        rig.set_road(rig.profile)  # the same road again, so the phases compare
        rig.advance(args.phase)
        rec = rig.records()
        health = rig.health()
    t = rec[:, 0]
    from learig.rig.api import RECORD_FIELDS

    col = {n: i for i, n in enumerate(RECORD_FIELDS)}
    passive = (t >= settle) & (t < args.phase)
    active = t >= args.phase + settle
    result: dict[str, object] = {"config": vars(args) | {"_run": None}}
    corners = {}
    for c in ("FL", "FR", "RL", "RR"):
        a = rec[:, col[f"body_accel_{c}"]]
        corners[c] = {
            "passive_rms_body_accel": metrics.rms(a[passive]),
            "active_rms_body_accel": metrics.rms(a[active]),
            "accel_ratio": metrics.rms(a[active]) / metrics.rms(a[passive]),
            "passive_rms_x1": metrics.rms(rec[passive, col[f"x1_{c}"]]),
            "active_rms_x1": metrics.rms(rec[active, col[f"x1_{c}"]]),
            "passive_rms_x2": metrics.rms(rec[passive, col[f"x2_{c}"]]),
            "active_rms_x2": metrics.rms(rec[active, col[f"x2_{c}"]]),
            "rms_force": metrics.rms(rec[active, col[f"force_{c}"]]),
            "peak_force": metrics.peak(rec[active, col[f"force_{c}"]]),
        }
    result = {"corners": corners, "health": health, "events": [vars(e) for e in rig.events]}
    out = rig_dir(args.out)
    if out is not None:
        np.savez_compressed(out / "records.npz", fields=np.array(RECORD_FIELDS), records=rec)
        (out / "summary.json").write_text(json.dumps(result, indent=2, default=str))
    if args.json:
        print(json.dumps(result, indent=2, default=str))
    else:
        tm = health["timing"]
        print(f"demo: class-B road at {args.speed:g} m/s, {args.phase:g} s passive then "
              f"{args.phase:g} s active, clock {args.clock}, bus {args.bus}, dut {args.dut}")
        print(f"{'corner':<8}{'passive a_rms':>14}{'active a_rms':>14}{'ratio':>8}"
              f"{'F_rms':>9}{'F_peak':>9}")
        for c, v in corners.items():
            print(f"{c:<8}{v['passive_rms_body_accel']:>14.3f}{v['active_rms_body_accel']:>14.3f}"
                  f"{v['accel_ratio']:>8.3f}{v['rms_force']:>9.0f}{v['peak_force']:>9.0f}")
        w = tm["wakeup_latency"]
        wake = ("n/a (virtual clock)" if not w["count"] else
                f"{w['p50_us']:.0f}/{w['p99_us']:.0f}/{w['max_us']:.0f} us")
        print(f"timing: {tm['cycles']} cycles, overruns {tm['overruns']}, dropped samples "
              f"{tm['dropped_samples']}, wake-up p50/p99/max {wake}")
        print("safe state: " + ("YES: " + "; ".join(
            f"{e['kind']} ({e['detail']})" for e in health["safety_events"])
            if health["safe"] else "no"))
    if health["safe"]:
        print("learig run: the rig went to its safe state", file=sys.stderr)
        return 1
    return 0
