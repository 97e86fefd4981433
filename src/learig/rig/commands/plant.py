"""Run the plant process alone: the vehicle on the road, closed over CAN with the
DUT (``--dut external``: ``learig drive`` in another process, or the real drive),
for a fixed time; prints the timing and safety summary as JSON."""

from __future__ import annotations

import argparse
import dataclasses
import json
import signal
import sys

from learig.rig.api import Rig, rig_dir
from learig.rig.commands.run import add_rig_options, rig_config


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the ``plant`` options."""
    add_rig_options(parser)
    parser.add_argument("--duration", type=float, default=10.0, help="seconds to run")
    parser.add_argument("--mode", choices=("active", "passive", "off"), default="active")


def run(args: argparse.Namespace) -> int:
    """Run; exit 0, 1 when the rig went to its safe state, 130 on Ctrl-C."""
    # The plant process reports timing and safety, not signals: it keeps no cycle records,
    # so a run of any length holds no memory for them (telemetry still gets them all).
    rig = Rig(dataclasses.replace(rig_config(args), keep_records=False))
    stopped = []

    def _stop(signum: int, _frame: object) -> None:
        stopped.append(signum)
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _stop)
    code = 0
    with rig:
        rig.set_mode(args.mode)
        try:
            rig.advance(args.duration)
        except KeyboardInterrupt:
            code = 130
        health = rig.health()
        summary = {"health": health, "events": [vars(e) for e in rig.events],
                   "warnings": rig.warnings, "sim_time": rig.now}
    out = rig_dir(args.out)
    text = json.dumps(summary, indent=2, default=str)
    if out is not None:
        (out / "plant.json").write_text(text)
    print(text)
    if code == 0 and health["safe"]:
        print("learig plant: the rig went to its safe state", file=sys.stderr)
        code = 1
    return code
