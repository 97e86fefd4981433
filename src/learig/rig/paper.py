"""The paper's quarter-car experiments, ours beside the paper's values.

:func:`quarter_car_results` designs the ride gains, runs the time
simulations on the synthesized road and returns one JSON-ready mapping (SI
units); :func:`format_table` prints it side by side with the paper.
The keys are documented in the README (``learig paper --json``).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from learig import metrics
from learig.calibration.lqr import COMMAND_WEIGHT_FRACTION, RideGain
from learig.calibration.ride import RideDesign, RideScenario, design_ride, ideal_actuator
from learig.calibration.spring import select_spring
from learig.control.ride import RideController
from learig.plant_rt.offline import CornerRun, simulate_corner
from learig.plant_rt.params import ActuatorParams, ParamSet, QuarterCarParams
from learig.plant_rt.physics.corner import CornerPlant
from learig.plant_rt.physics.quarter_car import natural_frequencies

#: The paper's quarter-car figures (section 5.1, 5.2, Table 3), SI units.
PAPER_QUARTER_CAR = {
    "passive_rms_body_accel": 1.00,
    "active_rms_body_accel": 0.62,
    "accel_ratio": 0.62,
    "peak_force": 1354.0,
    "rms_force": 518.0,
    "gain": [-10700.0, -29700.0, 925.0, -530.0],
    "optimal_spring_rate": 1800.0,
    "table3": {
        "passive": {"rms_x1": 0.0043, "rms_x2": 0.0165, "rms_power": 339.0, "power_flow": -339.0},
        "optimal spring": {"rms_x1": 0.0046, "rms_x2": 0.0157, "rms_power": 365.0,
                           "power_flow": -237.0},
        "selected spring": {"rms_x1": 0.0046, "rms_x2": 0.0157, "rms_power": 410.0,
                            "power_flow": -236.0},
    },
}

#: Start-up time left out of every statistic, s.
SETTLE_S = 2.0


def _run_figures(run: CornerRun, actuator: ActuatorParams, fs: float, *, active: bool) -> dict:
    out = {
        "rms_x1": metrics.rms(run.state[:, 0]),
        "rms_x2": metrics.rms(run.state[:, 1]),
        "rms_body_accel": metrics.rms(run.body_accel),
        "peak_body_accel": metrics.peak(run.body_accel),
        "wk_rms_body_accel": metrics.wk_rms(run.body_accel, fs),
        "vdv": metrics.vdv(run.body_accel, fs),
    }
    if active:
        out.update(
            peak_force=metrics.peak(run.force),
            rms_force=metrics.rms(run.force),
            fraction_above_2kN=metrics.fraction_above(run.force, 2000.0),
            fraction_above_rms_rating=metrics.fraction_above(run.force, actuator.rms_force_rating),
            rms_power=metrics.rms(run.power),
            power_flow=float(run.power.mean()),
        )
    return out


def _gain_dict(g: RideGain) -> dict[str, Any]:
    return {"K": [float(v) for v in g.K], "alpha": g.alpha, "beta": g.beta, "dt": g.dt,
            "n_delay": g.n_delay}


def _params_dict(p: QuarterCarParams) -> dict[str, float]:
    return {"sprung_mass": p.sprung_mass, "unsprung_mass": p.unsprung_mass,
            "spring_rate": p.spring_rate, "damping": p.damping, "tyre_rate": p.tyre_rate}


def simulate_design(design: RideDesign, actuator: ActuatorParams) -> dict[str, CornerRun]:
    """Time simulations of a design on its road.

    Returns runs ``passive``, ``active`` (delay-aware gain, real actuator),
    ``delay_free_ideal`` (delay-free gain, ideal actuator) and
    ``delay_free_delayed`` (delay-free gain through the real actuator).
    """
    sc = design.scenario
    rv = sc.road_velocity()
    ideal = ideal_actuator(actuator)

    def active(gain: RideGain, act: ActuatorParams) -> CornerRun:
        plant = CornerPlant(design.active, act, sc.dt)
        return simulate_corner(plant, rv, RideController(gain, act.peak_force).update)

    runs = {
        "passive": simulate_corner(CornerPlant(design.passive, actuator, sc.dt), rv),
        "active": active(design.delay_aware, actuator),
        "delay_free_ideal": active(design.delay_free, ideal),
        "delay_free_delayed": active(design.delay_free, actuator),
    }
    return {k: v.window(SETTLE_S) for k, v in runs.items()}


def quarter_car_results(
    params: ParamSet, scenario: RideScenario | None = None, *, spring_study: bool = True
) -> dict[str, Any]:
    """Run the quarter-car experiments; a JSON-ready mapping in SI units.

    Parameters
    ----------
    params : ParamSet
        Vehicle, strut and actuator.
    scenario : RideScenario
        Road and speed (default class B at 22 m/s, 2 km, seed 1).
    spring_study : bool
        Include the section 5.1 spring-rate study (``spring`` key).
    """
    sc = scenario or RideScenario()
    design = design_ride(params, "front", sc)
    act = params.actuator
    runs = simulate_design(design, act)
    fs = 1.0 / sc.dt
    passive = _run_figures(runs["passive"], act, fs, active=False)
    active = _run_figures(runs["active"], act, fs, active=True)
    body_hz, wheel_hz = natural_frequencies(design.passive)
    qc: dict[str, Any] = {
        "corner": design.corner,
        "scenario": dataclasses.asdict(sc),
        "params": _params_dict(design.active),
        "passive_params": _params_dict(design.passive),
        "actuator": dataclasses.asdict(act),
        "natural_frequencies_hz": {"body": body_hz, "wheel": wheel_hz},
        "alpha": design.delay_free.alpha,
        "beta": design.delay_free.beta,
        "gain_delay_free": [float(v) for v in design.delay_free.K],
        "alpha_delay_aware": design.delay_aware.alpha,
        "beta_delay_aware": design.delay_aware.beta,
        "gain_delay_aware": [float(v) for v in design.delay_aware.K],
        "delay_aware_design": {
            "dt": sc.dt,
            "n_delay": design.delay_aware.n_delay,
            "lag_time_constant": act.time_constant,
            "command_weight_fraction": COMMAND_WEIGHT_FRACTION,
            "level_hz": design.delay_aware.level_hz,
            "level_weight": design.delay_aware.level_weight,
            "static_stiffness": list(design.delay_aware.static_stiffness()),
            "state": "x1, x2, x3, x4, actual force, commands in flight (newest first), "
                     "q (0.1 Hz low-pass of x2, when levelled)",
        },
        "passive": passive,
        "active": active,
        "accel_ratio": active["rms_body_accel"] / passive["rms_body_accel"],
        "delay_free_ideal": _run_figures(runs["delay_free_ideal"], act, fs, active=True),
        "delay_free_delayed": _run_figures(runs["delay_free_delayed"], act, fs, active=True),
        "lyapunov": {
            "white_road_intensity": sc.white_intensity,
            "passive": design.passive_white.as_dict(),
            "delay_free": design.delay_free_white.as_dict(),
        },
        "predicted_on_road": {
            "passive": design.passive_road.as_dict(),
            "delay_free_ideal": design.delay_free_road.as_dict(),
            "delay_aware": design.delay_aware_road.as_dict(),
        },
    }
    for key in ("delay_free_ideal", "delay_free_delayed"):
        qc[key]["accel_ratio"] = qc[key]["rms_body_accel"] / passive["rms_body_accel"]
    out: dict[str, Any] = {"quarter_car": qc, "paper": {"quarter_car": PAPER_QUARTER_CAR}}
    if spring_study:
        sel = select_spring(params, "front", sc, SETTLE_S)
        out["spring"] = {
            "optimal_rate": sel.optimal_rate,
            "regression_r2": sel.regression_r2,
            "selected_rate": params.strut.spring_rate,
            "table3": [r.as_dict() for r in sel.rows],
        }
    return out


def _fmt(v: float, unit: str) -> str:
    if isinstance(v, float) and math.isnan(v):
        return "-"
    if unit == "%":
        return f"{v:.1f} %"
    if abs(v) >= 100 or v == 0:
        return f"{v:.0f} {unit}".strip()
    if abs(v) >= 1:
        return f"{v:.2f} {unit}".strip()
    return f"{v:.4g} {unit}".strip()


def full_vehicle_results(params: ParamSet, seed: int = 1) -> dict[str, Any]:
    """The full-vehicle part (section 5.3): see :mod:`learig.calibration.paper_full_vehicle`."""
    from learig.calibration.paper_full_vehicle import run as run_full_vehicle

    return run_full_vehicle(params, seed)


def _table(title: str, rows: list[tuple[str, float, float, str]]) -> list[str]:
    width = max(len(r[0]) for r in rows) + 2
    lines = [f"{title:<{width}}{'paper':>16}{'learig':>16}", "-" * (width + 32)]
    lines += [f"{name:<{width}}{_fmt(p, u):>16}{_fmt(o, u):>16}" for name, p, o, u in rows]
    return lines


def format_full_vehicle(fv: dict[str, Any]) -> list[str]:
    """Table lines of the full-vehicle results."""
    ride, drive = fv["ride"], fv["drive"]
    nan = math.nan
    rows: list[tuple[str, float, float, str]] = [
        ("ride: body accel reduction", ride["paper_reduction_pct"], ride["reduction_pct"], "%"),
        ("ride: hardest actuator RMS force", ride["paper_hardest_rms_force"],
         ride["hardest_rms_force"], "N"),
        ("ride: hardest actuator peak force", ride["paper_hardest_peak_force"],
         ride["hardest_peak_force"], "N"),
        ("ride: time above 2 kN", 100 * ride["paper_fraction_above_2kN"],
         100 * ride["fraction_above_2kN"], "%"),
        ("ride: time above RMS rating", 100 * ride["paper_fraction_above_rms_rating"],
         100 * ride["fraction_above_rms_rating"], "%"),
    ]
    for s in fv["step_steer"]:
        tag = f"step steer {s['steer_deg']:g} deg at {s['speed']:g} m/s"
        rows += [
            (f"{tag}: passive roll", s["paper_passive_roll_deg"], s["passive_roll_deg"], "deg"),
            (f"{tag}: peak force 100 %", s["paper_peak_force_100pct"], s["peak_force_100pct"],
             "N"),
            (f"{tag}: roll 100 %", 0.0, s["active_roll_deg_100pct"], "deg"),
            (f"{tag}: peak force 50 %", s.get("paper_peak_force_50pct") or nan,
             s["peak_force_50pct"], "N"),
        ]
    rows += [
        ("drive: RMS roll passive", drive["paper_rms_roll_passive_deg"],
         drive["rms_roll_passive_deg"], "deg"),
        ("drive: RMS roll 100 % cancellation", drive["paper_rms_roll_active_deg"],
         drive["rms_roll_active_deg"], "deg"),
        ("drive: roll reduction", drive["paper_reduction_pct"], drive["reduction_pct"], "%"),
        ("drive: hardest actuator RMS force", drive["paper_rms_force"],
         drive["hardest_rms_force"], "N"),
        ("drive: hardest actuator peak force", drive["paper_peak_force"],
         drive["hardest_peak_force"], "N"),
        ("drive: time above 2 kN", nan, 100 * drive["fraction_above_2kN"], "%"),
        ("drive: time above RMS rating", nan, 100 * drive["fraction_above_rms_rating"], "%"),
    ]
    t = fv["tyre"]
    lines = _table("full vehicle", rows)
    lines.append("")
    lines.append(f"tyre fit (passive step-steer roll only): friction scale {t['lambda_mu']:.3f} "
                 f"(peak friction {t['peak_friction']:.3f}), cornering stiffness scale front "
                 f"{t['lambda_ky_front']:.3f}, rear {t['lambda_ky_rear']:.3f}")
    return lines


def format_table(results: dict[str, Any]) -> str:
    """The results as a text table, the paper's value beside ours."""
    qc = results["quarter_car"]
    pq = results["paper"]["quarter_car"]
    nan = math.nan
    rows: list[tuple[str, float, float, str]] = [
        ("passive RMS body accel", pq["passive_rms_body_accel"], qc["passive"]["rms_body_accel"],
         "m/s^2"),
        ("active RMS body accel", pq["active_rms_body_accel"], qc["active"]["rms_body_accel"],
         "m/s^2"),
        ("active / passive body accel", pq["accel_ratio"], qc["accel_ratio"], ""),
        ("  delay-free gain, ideal actuator", nan, qc["delay_free_ideal"]["accel_ratio"], ""),
        ("  delay-free gain, 10 ms + 100 Hz", nan, qc["delay_free_delayed"]["accel_ratio"], ""),
        ("passive Wk-weighted RMS accel", nan, qc["passive"]["wk_rms_body_accel"], "m/s^2"),
        ("active Wk-weighted RMS accel", nan, qc["active"]["wk_rms_body_accel"], "m/s^2"),
        ("passive RMS x1 (tyre)", pq["table3"]["passive"]["rms_x1"], qc["passive"]["rms_x1"], "m"),
        ("active RMS x1 (tyre)", nan, qc["active"]["rms_x1"], "m"),
        ("passive RMS x2 (suspension)", pq["table3"]["passive"]["rms_x2"],
         qc["passive"]["rms_x2"], "m"),
        ("active RMS x2 (suspension)", nan, qc["active"]["rms_x2"], "m"),
        ("peak force", pq["peak_force"], qc["active"]["peak_force"], "N"),
        ("RMS force", pq["rms_force"], qc["active"]["rms_force"], "N"),
        ("time above 2 kN", nan, 100 * qc["active"]["fraction_above_2kN"], "%"),
        ("alpha (delay-free)", nan, qc["alpha"], "1/s^4"),
        ("beta (delay-free)", nan, qc["beta"], "1/s^4"),
        ("alpha (delay-aware)", nan, qc["alpha_delay_aware"], "1/s^4"),
        ("beta (delay-aware)", nan, qc["beta_delay_aware"], "1/s^4"),
    ]
    units = ("N/m", "N/m", "N s/m", "N s/m")
    for i, (p, o) in enumerate(zip(pq["gain"], qc["gain_delay_free"], strict=True)):
        rows.append((f"gain k{i + 1} (delay-free)", p, o, units[i]))
    for i, o in enumerate(qc["gain_delay_aware"][:4]):
        rows.append((f"gain k{i + 1} (delay-aware)", nan, o, units[i]))
    if "spring" in results:
        sp = results["spring"]
        rows.append(("optimal spring rate", pq["optimal_spring_rate"], sp["optimal_rate"], "N/m"))
        for r in sp["table3"]:
            ref = pq["table3"][r["name"]]
            for key, unit in (("rms_x1", "m"), ("rms_x2", "m"), ("rms_power", "W"),
                              ("power_flow", "W")):
                rows.append((f"Table 3 {r['name']}: {key}", ref[key], r[key], unit))
    lines = _table("quarter car (front corner)", rows)
    sc = qc["scenario"]
    lines.append("")
    lines.append(
        f"road: ISO 8608 class {sc['road_class']}, {sc['length']:g} m, seed {sc['seed']}, "
        f"{sc['speed']:g} m/s; paper: a measured rough B road (compare ratios, not absolutes)"
    )
    if "full_vehicle" in results:
        lines.append("")
        lines += format_full_vehicle(results["full_vehicle"])
    return "\n".join(lines)
