"""The paper's full-vehicle results (section 5.3), ours beside the paper's.

:func:`run` computes the full-vehicle table of ``learig paper``:

* ``ride``: the ISO 8608 class B road at 22 m/s, straight, passive car against the
  active car with the per-corner LQR ride control (delay-aware gains, LEA strut,
  no roll control); RMS body acceleration at the four strut tops, the hardest
  worked actuator's RMS and peak force, and the share of time above 2 kN and
  above the RMS rating (Figure 5).
* ``step_steer``: 2 degree road-wheel step steer at 20 and 40 m/s, passive roll
  (the only numbers the tyre fit saw), then ride plus roll control at 100 % and
  50 % cancellation: peak actuator force and steady roll.
* ``drive``: the synthetic B-road drive (corners, mean 22 m/s) on the class B
  road, passive against ride plus 100 % roll control: RMS roll, its reduction,
  and the actuator and ride figures on that drive; ``drive.ride_only`` is the same
  drive with ride control alone (the paper's ride case was on its drive).

All figures SI (forces N, accelerations m/s^2) except angles, which are in
degrees as the paper gives them; ``paper_*`` keys hold the paper's value where
it has one. Everything active is a prediction: only the passive step-steer
roll was fitted (:mod:`learig.calibration.tyre_fit`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from learig.calibration.lqr import RideGain, design_delay_aware
from learig.calibration.roll import RollGain, design_roll_gain, roll_gradient
from learig.calibration.tyre_fit import STEP_DURATION, TyreFit, load_fit
from learig.control.ride import RideController
from learig.control.roll import ChassisController, RollController
from learig.metrics import fraction_above, peak, rms
from learig.plant_rt.params import Corner, ParamSet, load_params
from learig.plant_rt.physics import road as road_mod
from learig.plant_rt.physics.manoeuvres import (
    PathDrive,
    SpeedHold,
    StepSteer,
    synthetic_b_road_drive,
)
from learig.plant_rt.physics.vehicle import IPHI, IZ, OUT_HEAVE_ACC, FullVehicle
from learig.plant_rt.vehicle_sim import VehicleRun, simulate

#: The paper's figures (section 5.3).
PAPER = {
    "ride_reduction_pct": 32.0,
    "hardest_rms_force": 658.0,
    "hardest_peak_force": 2745.0,
    "fraction_above_2kN": 0.003,
    "fraction_above_rms_rating": 0.03,
    "step_steer": {20.0: {"passive_roll_deg": 3.03, "peak_force_100pct": 1688.0,
                          "peak_force_50pct": 924.0},
                   40.0: {"passive_roll_deg": 4.58, "peak_force_100pct": 3080.0}},
    "drive_rms_roll_passive_deg": 1.43,
    "drive_rms_roll_active_deg": 0.25,
    "drive_reduction_pct": 82.5,
    "drive_rms_force": 1259.0,
    "drive_peak_force": 2576.0,
}

#: Settling time left out of the ride and drive statistics, s.
SETTLE = 2.0


def ride_gains(params: ParamSet, alpha: float | None = None, beta: float | None = None,
               dt: float = 1e-3) -> dict[Corner, RideGain]:
    """Delay-aware LQR ride gains of the front and rear active corners.

    Default: the active ``lqr`` calibration record, the gains the emulated drive runs
    (:func:`learig.calibration.lqr_design.ride_gains`); with ``alpha``, ``beta``
    (1/s^4) the delay-aware design with those weights.
    """
    if alpha is None or beta is None:
        from learig.calibration.lqr_design import ride_gains as record_gains

        return record_gains(params, dt)  # type: ignore[return-value]
    return {c: design_delay_aware(params.quarter_car(c, active=True), params.actuator,
                                  alpha, beta, dt) for c in ("front", "rear")}


def chassis_controller(params: ParamSet, gains: Mapping[Corner, RideGain] | None,
                       roll_gain: RollGain | None, cancellation: float,
                       dt: float = 1e-3) -> ChassisController:
    """Ride control on each corner (``gains``; None: none) plus roll control."""
    pk = params.actuator.peak_force
    ride = None
    if gains is not None:
        ride = [RideController(gains["front" if i < 2 else "rear"], pk) for i in range(4)]
    roll = None
    if roll_gain is not None and cancellation > 0:
        roll = RollController(roll_gain, cancellation, dt=dt)
    return ChassisController(ride, roll, params.actuator, dt)


def make_vehicle(params: ParamSet, fit: TyreFit, *, active: bool,
                 road: road_mod.RoadProfile | None = None) -> FullVehicle:
    """The full vehicle with the fitted tyres (and a road)."""
    front, rear = fit.tyres()
    if road is None:
        return FullVehicle(params, front, active=active, tyre_rear=rear)
    return FullVehicle(params, front, active=active, tyre_rear=rear, road_left=road.left,
                       road_right=road.right, road_dx=road.dx)


class _Straight:
    """Straight ahead at constant speed (for the ride runs)."""

    def __init__(self, speed: float, duration: float) -> None:
        self.initial_speed = speed
        self.duration = duration
        self.hold = SpeedHold()

    def controls(self, t: float, car: FullVehicle, wheel_speed: np.ndarray) -> float:
        self.hold.wheel_speeds(self.initial_speed, car, car.dt, wheel_speed)
        return 0.0


def _force_stats(run: VehicleRun, params: ParamSet) -> dict[str, float]:
    f = run.force
    rms_each = np.sqrt(np.mean(f * f, axis=0))
    hardest = int(np.argmax(rms_each))
    return {
        "hardest_corner": ("FL", "FR", "RL", "RR")[hardest],
        "hardest_rms_force": float(rms_each[hardest]),
        "hardest_peak_force": peak(f[:, hardest]),
        "peak_force": peak(f),
        "fraction_above_2kN": fraction_above(f[:, hardest], 2000.0),
        "fraction_above_rms_rating": fraction_above(f[:, hardest],
                                                    params.actuator.rms_force_rating),
    }


def _body_accel_rms(run: VehicleRun) -> float:
    """RMS over the four strut tops of the body's vertical acceleration, m/s^2."""
    return rms(run.body_accel)


def ride_case(params: ParamSet, fit: TyreFit, gains: Mapping[Corner, RideGain],
              seed: int = 1, speed: float = 22.0, duration: float = 30.0) -> dict[str, Any]:
    """Straight class B road: passive against active ride control (no roll control)."""
    road = road_mod.synthesize("B", length=speed * (duration + 5.0) + 50.0, seed=seed,
                               track_width=params.vehicle.track_front)
    runs = {}
    for active in (False, True):
        car = make_vehicle(params, fit, active=active, road=road)
        ctrl = chassis_controller(params, gains, None, 0.0) if active else None
        runs[active] = simulate(car, _Straight(speed, duration), controller=ctrl,
                                actuator=params.actuator).window(SETTLE)
    passive, active = _body_accel_rms(runs[False]), _body_accel_rms(runs[True])
    out: dict[str, Any] = {
        "road": road.description,
        "speed": speed,
        "duration_s": duration,
        "rms_body_accel_passive": passive,
        "rms_body_accel_active": active,
        "reduction_pct": 100.0 * (1.0 - active / passive),
        "rms_heave_accel_passive": rms(runs[False].aux[:, OUT_HEAVE_ACC]),
        "rms_heave_accel_active": rms(runs[True].aux[:, OUT_HEAVE_ACC]),
        "rms_x2_passive": rms(runs[False].suspension_deflection),
        "rms_x2_active": rms(runs[True].suspension_deflection),
        "rms_rating": params.actuator.rms_force_rating,
    }
    out.update(_force_stats(runs[True], params))
    out.update({
        "paper_reduction_pct": PAPER["ride_reduction_pct"],
        "paper_hardest_rms_force": PAPER["hardest_rms_force"],
        "paper_hardest_peak_force": PAPER["hardest_peak_force"],
        "paper_fraction_above_2kN": PAPER["fraction_above_2kN"],
        "paper_fraction_above_rms_rating": PAPER["fraction_above_rms_rating"],
    })
    return out


def step_steer_case(params: ParamSet, fit: TyreFit, gains: Mapping[Corner, RideGain],
                    roll_gain: RollGain, speed: float, steer_deg: float = 2.0,
                    duration: float = STEP_DURATION) -> dict[str, Any]:
    """Step steer: passive roll, then ride plus roll control at 100 % and 50 %."""
    man = StepSteer(speed, math.radians(steer_deg), duration=duration)
    n_ss = 1000  # the last second is the steady state
    car = make_vehicle(params, fit, active=False)
    passive = simulate(car, man)
    out: dict[str, Any] = {
        "speed": speed,
        "steer_deg": steer_deg,
        "passive_roll_deg": float(np.degrees(np.mean(passive.roll[-n_ss:]))),
        "passive_peak_roll_deg": float(np.degrees(np.max(np.abs(passive.roll)))),
        "passive_lateral_accel": float(np.mean(passive.lateral_accel[-n_ss:])),
    }
    for c, key in ((1.0, "100pct"), (0.5, "50pct")):
        man = StepSteer(speed, math.radians(steer_deg), duration=duration)
        car = make_vehicle(params, fit, active=True)
        ctrl = chassis_controller(params, gains, roll_gain, c)
        run = simulate(car, man, controller=ctrl, actuator=params.actuator)
        out[f"peak_force_{key}"] = peak(run.force)
        out[f"steady_force_{key}"] = float(np.max(np.abs(np.mean(run.force[-n_ss:], axis=0))))
        out[f"active_roll_deg_{key}"] = float(np.degrees(np.mean(run.roll[-n_ss:])))
        ay = float(np.mean(run.lateral_accel[-n_ss:]))
        out[f"lateral_accel_{key}"] = ay
        # Split the steady force: antisymmetric (roll) per axle and common (heave).
        fm = np.mean(run.force[-n_ss:], axis=0)
        out[f"steady_roll_force_front_{key}"] = float(0.5 * (fm[1] - fm[0]))
        out[f"steady_roll_force_rear_{key}"] = float(0.5 * (fm[3] - fm[2]))
        out[f"design_roll_force_front_{key}"] = c * roll_gain.front * ay
        out[f"steady_heave_force_{key}"] = float(np.mean(fm))
        out[f"body_lift_{key}"] = float(np.mean(run.state[-n_ss:, IZ]))
    paper = PAPER["step_steer"].get(float(speed), {})
    for k, v in paper.items():
        out[f"paper_{k}"] = v
    return out


def drive_case(params: ParamSet, fit: TyreFit, gains: Mapping[Corner, RideGain],
               roll_gain: RollGain, seed: int = 1, duration: float = 60.0,
               mean_speed: float = 22.0) -> dict[str, Any]:
    """Synthetic B-road drive on the class B road: passive against ride + 100 % roll."""
    def drive() -> PathDrive:
        return synthetic_b_road_drive(duration, mean_speed, seed,
                                      wheelbase=params.vehicle.wheelbase)

    d = drive()
    road = road_mod.synthesize("B", length=float(d.distance[-1]) + 100.0, seed=seed + 100,
                               track_width=params.vehicle.track_front)
    passive = simulate(make_vehicle(params, fit, active=False, road=road), d).window(SETTLE)
    ctrl = chassis_controller(params, gains, roll_gain, 1.0)
    active = simulate(make_vehicle(params, fit, active=True, road=road), drive(),
                      controller=ctrl, actuator=params.actuator).window(SETTLE)
    # Ride control alone on the same drive (the paper's section 5.3 ride case).
    ride_only = simulate(make_vehicle(params, fit, active=True, road=road), drive(),
                         controller=chassis_controller(params, gains, None, 0.0),
                         actuator=params.actuator).window(SETTLE)
    rp = float(np.degrees(rms(passive.state[:, IPHI])))
    ra = float(np.degrees(rms(active.state[:, IPHI])))
    out: dict[str, Any] = {
        "description": d.description,
        "mean_speed": float(np.mean(passive.state[:, 3])),
        "rms_lateral_accel": rms(passive.lateral_accel),
        "peak_lateral_accel": peak(passive.lateral_accel),
        "rms_roll_passive_deg": rp,
        "rms_roll_active_deg": ra,
        "reduction_pct": 100.0 * (1.0 - ra / rp),
        "rms_body_accel_passive": _body_accel_rms(passive),
        "rms_body_accel_active": _body_accel_rms(active),
    }
    f = active.force
    out["rms_force"] = float(np.max(np.sqrt(np.mean(f * f, axis=0))))
    out["body_accel_reduction_pct"] = 100.0 * (1.0 - out["rms_body_accel_active"]
                                               / out["rms_body_accel_passive"])
    out.update(_force_stats(active, params))
    ro = _force_stats(ride_only, params)
    out["ride_only"] = {
        "rms_body_accel": _body_accel_rms(ride_only),
        "body_accel_reduction_pct": 100.0 * (1.0 - _body_accel_rms(ride_only)
                                             / out["rms_body_accel_passive"]),
        "rms_roll_deg": float(np.degrees(rms(ride_only.state[:, IPHI]))),
        "max_suspension_deflection": peak(ride_only.suspension_deflection),
        **{k: ro[k] for k in ("hardest_rms_force", "hardest_peak_force", "fraction_above_2kN",
                              "fraction_above_rms_rating")},
    }
    out.update({
        "paper_rms_roll_passive_deg": PAPER["drive_rms_roll_passive_deg"],
        "paper_rms_roll_active_deg": PAPER["drive_rms_roll_active_deg"],
        "paper_reduction_pct": PAPER["drive_reduction_pct"],
        "paper_rms_force": PAPER["drive_rms_force"],
        "paper_peak_force": PAPER["drive_peak_force"],
    })
    return out


def run(params: ParamSet | None = None, seed: int = 1, *,
        gains: Mapping[Corner, RideGain] | None = None, fit: TyreFit | None = None,
        ride_duration: float = 30.0, drive_duration: float = 60.0) -> dict[str, Any]:
    """The full-vehicle table of ``learig paper`` (``--json`` key ``full_vehicle``).

    Parameters
    ----------
    params : ParamSet, optional
        Default Table 1.
    seed : int
        Seed of the roads and of the drive's layout.
    gains : mapping, optional
        ``{"front": RideGain, "rear": RideGain}``; default the active ``lqr``
        record's gains (:func:`ride_gains`), the ones the emulated drive runs.
    fit : TyreFit, optional
        Default the stored fit.
    ride_duration, drive_duration : float
        Simulated seconds of the ride and drive runs.

    Returns
    -------
    dict
        ``ride``, ``step_steer`` (list), ``drive``, ``roll_design``, ``tyre`` and
        ``runtime_s``; SI units, angles in degrees.
    """
    t0 = time.perf_counter()
    ps = params or load_params()
    ft = fit or load_fit()
    g = dict(gains) if gains is not None else ride_gains(ps)
    rg = design_roll_gain(ps, g)
    out: dict[str, Any] = {
        "tyre": {"lambda_mu": ft.lambda_mu, "lambda_ky_front": ft.lambda_ky_front,
                 "lambda_ky_rear": ft.lambda_ky_rear, "peak_friction": ft.peak_friction},
        "roll_design": {
            "gain_front": rg.front, "gain_rear": rg.rear, "front_share": rg.front_share,
            "roll_gradient_passive_deg": math.degrees(roll_gradient(ps)),
            "roll_gradient_active_deg": math.degrees(roll_gradient(ps, active=True,
                                                                   ride_gains=g)),
        },
        "ride": ride_case(ps, ft, g, seed, duration=ride_duration),
        "step_steer": [step_steer_case(ps, ft, g, rg, v) for v in (20.0, 40.0)],
        "drive": drive_case(ps, ft, g, rg, seed, duration=drive_duration),
    }
    out["runtime_s"] = time.perf_counter() - t0
    return out
