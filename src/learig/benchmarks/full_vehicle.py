"""Full-vehicle figures: the 1 ms step with tyres and controllers, and a 60 s drive.

``full_vehicle_step_us``: one :meth:`learig.plant_rt.vehicle_sim.VehicleLoop.step`
of the active car on the class B road during the synthetic B-road drive: driver
and speed hold, four delay-aware ride controllers plus roll control, four LEA
models and the compiled vehicle step with four magic-formula tyres.
``full_vehicle_drive_60s_s``: 60 s of that drive, recorded, wall-clock seconds.
The compiled kernel is warmed up (and cached on disk) before timing.
``paper_full_vehicle_s``: the paper's full-vehicle table (``learig paper``, section
5.3: the ride, two step steers and the drive, seed 1), wall-clock seconds of one
run (its ``runtime_s``; target 15 s).
"""

from __future__ import annotations

import time

from learig.benchmarks import Figure, median, time_per_call
from learig.calibration.paper_full_vehicle import (
    chassis_controller,
    make_vehicle,
    ride_gains,
)
from learig.calibration.paper_full_vehicle import run as paper_table
from learig.calibration.roll import design_roll_gain
from learig.calibration.tyre_fit import load_fit
from learig.plant_rt.params import load_params
from learig.plant_rt.physics import road as road_mod
from learig.plant_rt.physics.manoeuvres import synthetic_b_road_drive
from learig.plant_rt.vehicle_sim import VehicleLoop, simulate


def run(repeat: int = 3) -> list[Figure]:
    """``full_vehicle_step_us`` (target 50 us), ``full_vehicle_drive_60s_s`` (target 3 s)
    and ``paper_full_vehicle_s`` (target 15 s, one run: it takes about 10 s)."""
    ps = load_params()
    fit = load_fit()
    gains = ride_gains(ps)
    rg = design_roll_gain(ps, gains)
    drive = synthetic_b_road_drive(70.0, 22.0, 1, wheelbase=ps.vehicle.wheelbase)
    road = road_mod.synthesize("B", length=float(drive.distance[-1]) + 100.0, seed=101)

    def loop() -> VehicleLoop:
        car = make_vehicle(ps, fit, active=True, road=road)
        return VehicleLoop(car, synthetic_b_road_drive(70.0, 22.0, 1,
                                                       wheelbase=ps.vehicle.wheelbase),
                           controller=chassis_controller(ps, gains, rg, 1.0),
                           actuator=ps.actuator)

    lp = loop()
    for _ in range(2000):  # warm-up: compile (or load the cache), settle
        lp.step()
    step = [t * 1e6 for t in time_per_call(lp.step, 5000, repeats=9)]
    runs = []
    for _ in range(max(int(repeat), 1)):
        car = make_vehicle(ps, fit, active=True, road=road)
        ctrl = chassis_controller(ps, gains, rg, 1.0)
        man = synthetic_b_road_drive(70.0, 22.0, 1, wheelbase=ps.vehicle.wheelbase)
        t0 = time.perf_counter()
        simulate(car, man, controller=ctrl, actuator=ps.actuator, duration=60.0)
        runs.append(time.perf_counter() - t0)
    return [
        Figure("full_vehicle_step_us", median(step), "us", target=50.0, max=max(step)),
        Figure("full_vehicle_drive_60s_s", median(runs), "s", target=3.0, max=max(runs)),
        Figure("paper_full_vehicle_s", float(paper_table(ps, seed=1)["runtime_s"]), "s",
               target=15.0),
    ]
