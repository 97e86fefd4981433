"""Reproduce the paper's results: the quarter-car ride study (LQR, spring selection)
and the full-vehicle study (ride, step steer, roll control on a drive), with the
paper's value beside ours; ``--json`` prints one object (keys in the README)."""

from __future__ import annotations

import argparse
import json

from learig.calibration.ride import RideScenario
from learig.plant_rt.params import load_params
from learig.rig.paper import format_table, full_vehicle_results, quarter_car_results


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the ``paper`` options."""
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--params", metavar="FILE", help="parameter file (default: Table 1)")
    parser.add_argument("--road-class", default="B", help="ISO 8608 class (default B)")
    parser.add_argument("--speed", type=float, default=22.0, help="speed, m/s (default 22)")
    parser.add_argument("--length", type=float, default=2000.0, help="road length, m")
    parser.add_argument("--seed", type=int, default=1, help="road seed (default 1)")
    parser.add_argument("--quarter-car-only", action="store_true",
                        help="skip the full-vehicle part (section 5.3)")


def run(args: argparse.Namespace) -> int:
    """Run the experiments and print the table or the JSON object."""
    params = load_params(args.params)
    scenario = RideScenario(road_class=args.road_class, speed=args.speed, length=args.length,
                            seed=args.seed)
    results = quarter_car_results(params, scenario)
    if not args.quarter_car_only:
        results["full_vehicle"] = full_vehicle_results(params, args.seed)
    results["params_source"] = params.source
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        print(format_table(results))
    return 0
