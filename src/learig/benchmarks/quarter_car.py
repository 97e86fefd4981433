"""Quarter-car figures: the 1 ms corner step, and the whole ``learig paper`` quarter-car run."""

from __future__ import annotations

import time

from learig.benchmarks import Figure, median, time_per_call
from learig.calibration.lqr import design_delay_aware
from learig.control.ride import RideController
from learig.plant_rt.params import load_params
from learig.plant_rt.physics.corner import CornerPlant


def run(repeat: int = 3) -> list[Figure]:
    """``quarter_car_step_us``, ``ride_controller_step_us`` and ``paper_quarter_car_s``."""
    ps = load_params()
    qc = ps.quarter_car("front", active=True)
    plant = CornerPlant(qc, ps.actuator, 1e-3)
    road = [0.01 * ((k * 7919) % 13 - 6) for k in range(1000)]
    i = [0]

    def plant_step() -> None:
        k = i[0] = (i[0] + 1) % 1000
        plant.step(100.0, road[k])

    step = [t * 1e6 for t in time_per_call(plant_step, 20000, repeats=9)]
    ctrl = RideController(design_delay_aware(qc, ps.actuator, 2.7e4, 3.3), ps.actuator.peak_force)
    x = [0.001, -0.002, 0.05, 0.01]
    ctl = [t * 1e6 for t in time_per_call(lambda: ctrl.update(x, 10.0), 20000, repeats=9)]

    from learig.rig.paper import quarter_car_results

    runs = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        quarter_car_results(ps)
        runs.append(time.perf_counter() - t0)
    return [
        Figure("quarter_car_step_us", median(step), "us", target=5.0, max=max(step)),
        Figure("ride_controller_step_us", median(ctl), "us", max=max(ctl)),
        Figure("paper_quarter_car_s", median(runs), "s", target=20.0, max=max(runs)),
    ]
