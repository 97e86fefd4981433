"""Controller design routine (``learig calibrate lqr``): the gains the drive runs.

For the front and the rear corner, :func:`learig.calibration.ride.design_ride`
tunes ``α, β`` of the paper's cost so that the active RMS ``x1, x2`` on the
road equal the passive ones, for both actuator models; the roll-control gains
of eq 10 and 11 follow from the two delay-aware ride gains
(:func:`learig.calibration.roll.design_roll_gain`); optionally the spring-rate
study of section 5.1 (:func:`learig.calibration.spring.select_spring`, slower).

The result is a calibration record (:mod:`learig.calibration.records`,
routine ``lqr``) whose ``payload.gains`` is the delay-aware gain per axle, in
the layout :func:`learig.drivers.emulated.load_gain_file` reads. The record
shipped as ``learig/data/calibration/ride_gains.json`` is the emulated
drive's default (:func:`ride_gains`): rerun with
``learig calibrate lqr --out src/learig/data/calibration/ride_gains.json``.

The record was computed from a parameter set and a road; ``payload.params_sha256``
fingerprints the parameters. :func:`ride_gains` returns the stored gains when
the parameters match; for other parameters (another actuator delay, a test's
modified car) the stored gains would be wrong, so it designs the delay-aware
gain on those parameters with the record's ``α, β`` (one Riccati solve, no
tuning) and says so in the log.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from learig.calibration import records as rec_mod
from learig.calibration.lqr import RideGain, design_delay_aware
from learig.calibration.records import CalibrationRecord
from learig.calibration.report import Series, svg_plot, table, write_report
from learig.calibration.ride import RideDesign, RideScenario, design_ride
from learig.calibration.roll import RollGain, design_roll_gain
from learig.errors import CalibrationError
from learig.plant_rt.params import ParamSet

log = logging.getLogger(__name__)

#: Routine name in the record.
ROUTINE = "lqr"
#: File name of the shipped record (the emulated drive's default gains).
RECORD_NAME = "ride_gains.json"
AXLES = ("front", "rear")


def params_fingerprint(params: ParamSet) -> dict[str, Any]:
    """The parameter values a design depends on (vehicle, strut, actuator), SI units."""
    return {name: dataclasses.asdict(getattr(params, name))
            for name in ("vehicle", "strut", "actuator")}


def params_sha256(params: ParamSet) -> str:
    """SHA-256 of :func:`params_fingerprint` as canonical JSON."""
    return rec_mod.sha256_hex(rec_mod.canonical_json(params_fingerprint(params)))


@dataclass(frozen=True)
class ControllerDesign:
    """The controller design of one car.

    Attributes
    ----------
    ride : dict
        Axle -> :class:`~learig.calibration.ride.RideDesign`.
    roll : RollGain
        Roll-control gains (eq 11) with the delay-aware ride gains.
    spring : dict or None
        Axle -> spring-rate study (:class:`~learig.calibration.spring.SpringSelection`),
        when asked for.
    """

    ride: dict[str, RideDesign]
    roll: RollGain
    spring: dict[str, Any] | None = None

    @property
    def gains(self) -> dict[str, RideGain]:
        """Axle -> delay-aware ride gain (the drive's)."""
        return {a: d.delay_aware for a, d in self.ride.items()}


def design_controller(params: ParamSet, scenario: RideScenario | None = None, *,
                      spring: bool = False) -> ControllerDesign:
    """Ride gains (both axles), roll gains and optionally the spring study.

    Parameters
    ----------
    params : ParamSet
        Vehicle, strut and actuator.
    scenario : RideScenario, optional
        The road the weights are tuned on (default class B, 22 m/s, 2 km, seed 1).
    spring : bool
        Also run the section 5.1 spring-rate study on each axle (about 10 s each).
    """
    sc = scenario or RideScenario()
    ride = {a: design_ride(params, a, sc) for a in AXLES}  # type: ignore[arg-type]
    roll = design_roll_gain(params, {a: d.delay_aware for a, d in ride.items()})  # type: ignore[misc]
    sel = None
    if spring:
        from learig.calibration.spring import select_spring

        sel = {a: select_spring(params, a, sc) for a in AXLES}  # type: ignore[arg-type]
    return ControllerDesign(ride=ride, roll=roll, spring=sel)


def gain_mapping(g: RideGain) -> dict[str, Any]:
    """A gain as stored: ``K`` (list), ``alpha``, ``beta``, ``dt``, ``n_delay``,
    ``level_hz``, ``level_weight``."""
    return {"K": [float(v) for v in g.K], "alpha": float(g.alpha), "beta": float(g.beta),
            "dt": g.dt, "n_delay": int(g.n_delay), "level_hz": float(g.level_hz),
            "level_weight": float(g.level_weight)}


def design_payload(design: ControllerDesign, params: ParamSet) -> dict[str, Any]:
    """The record payload of a design (see the module docstring)."""
    payload: dict[str, Any] = {
        "params_sha256": params_sha256(params),
        "gains": {a: gain_mapping(d.delay_aware) for a, d in design.ride.items()},
        "delay_free": {a: gain_mapping(d.delay_free) for a, d in design.ride.items()},
        "roll": {"front": design.roll.front, "rear": design.roll.rear,
                 "front_share": design.roll.front_share},
        "predicted": {a: {"passive": d.passive_road.as_dict(),
                          "delay_aware": d.delay_aware_road.as_dict(),
                          "delay_free_ideal": d.delay_free_road.as_dict(),
                          "delay_free_delayed": (d.delay_free_delayed_road.as_dict()
                                                 if d.delay_free_delayed_road else None)}
                      for a, d in design.ride.items()},
    }
    if design.spring is not None:
        payload["spring"] = {a: {"optimal_rate": s.optimal_rate,
                                 "regression_r2": s.regression_r2,
                                 "table3": [r.as_dict() for r in s.rows]}
                             for a, s in design.spring.items()}
    return payload


def design_record(design: ControllerDesign, params: ParamSet, *,
                  now: Any = None) -> CalibrationRecord:
    """The ``lqr`` record of a design: valid on any rig, no expiry (the params hash binds it)."""
    sc = next(iter(design.ride.values())).scenario
    data = {"params": params_fingerprint(params), "scenario": dataclasses.asdict(sc)}
    return rec_mod.make_record(
        ROUTINE, design_payload(design, params),
        settings={"scenario": dataclasses.asdict(sc), "spring": design.spring is not None,
                  "params_source": params.source, "design": "delay_aware",
                  "tuning": "alpha, beta so that active RMS x1, x2 = passive on the road; "
                            "levelled to keep the production spring's static stiffness"},
        data_sha256=rec_mod.sha256_hex(rec_mod.canonical_json(data)),
        data=(f"parameter set {params.source}; ISO 8608 class {sc.road_class} road, "
              f"{sc.length:g} m, seed {sc.seed}, at {sc.speed:g} m/s, dt {sc.dt:g} s"),
        rig_id=rec_mod.ANY_RIG, valid_days=None, now=now)


def gains_from_payload(payload: Mapping[str, Any], source: str) -> dict[str, RideGain]:
    """Axle -> delay-aware gain from an ``lqr`` record's payload.

    Raises
    ------
    CalibrationError
        For a missing or ill-typed gain.
    """
    out = {}
    gains = payload.get("gains")
    if not isinstance(gains, Mapping):
        raise CalibrationError(source, "payload.gains", "missing or not a mapping")
    for a in AXLES:
        g = gains.get(a)
        where = f"payload.gains.{a}"
        try:
            K = np.asarray(g["K"], dtype=float)  # type: ignore[index]
            out[a] = RideGain(K=K, alpha=float(g["alpha"]), beta=float(g["beta"]),  # type: ignore[index]
                              dt=None if g["dt"] is None else float(g["dt"]),  # type: ignore[index]
                              n_delay=int(g["n_delay"]),  # type: ignore[index]
                              level_hz=float(g.get("level_hz", 0.0)),  # type: ignore[union-attr]
                              level_weight=float(g.get("level_weight", 0.0)))  # type: ignore[union-attr]
        except (TypeError, KeyError, ValueError, AttributeError) as err:
            raise CalibrationError(source, where, f"bad gain: {err!r}") from err
        size = out[a].size
        if K.ndim != 1 or K.size != size or not np.all(np.isfinite(K)):
            raise CalibrationError(source, f"{where}.K", f"{K.size} gains; expected 5 + "
                                   f"n_delay (+1 with levelling) = {size} finite numbers")
    return out


@lru_cache(maxsize=8)
def _load_cached(path: str, mtime_ns: int) -> CalibrationRecord:
    return rec_mod.load_record(path, routine=ROUTINE)


def active_record(path: str | Path | None = None) -> CalibrationRecord:
    """The ``lqr`` record in use: ``path``, default the shipped ``ride_gains.json``.

    Raises
    ------
    CalibrationError
        For a bad record (file, field, reason).
    """
    p = Path(path) if path is not None else rec_mod.shipped_record(RECORD_NAME)
    try:
        mtime = p.stat().st_mtime_ns
    except OSError as err:
        raise CalibrationError(str(p), "", f"cannot read: {err.strerror}") from err
    return _load_cached(str(p), mtime)


def ride_gains(params: ParamSet, dt: float = 1e-3,
               record: CalibrationRecord | None = None) -> dict[str, RideGain]:
    """Axle -> delay-aware ride gain from the active ``lqr`` record, for ``params``.

    The stored gains when the record was designed for these parameters and this
    step; otherwise the record's ``α, β`` designed on ``params`` (see the module
    docstring).

    Parameters
    ----------
    params : ParamSet
        The car the gains will run on.
    dt : float
        Controller step, s.
    record : CalibrationRecord, optional
        Default :func:`active_record`.
    """
    rec = record or active_record()
    stored = gains_from_payload(rec.payload, rec.source)
    same = (rec.payload.get("params_sha256") == params_sha256(params)
            and all(g.dt is not None and math.isclose(g.dt, dt, rel_tol=1e-9)
                    for g in stored.values()))
    if same:
        return stored
    log.info("ride gains: %s was designed for other parameters or step; designing the "
             "delay-aware gain on these with its alpha, beta", rec.source)
    return {a: design_delay_aware(params.quarter_car(a, active=True),  # type: ignore[arg-type]
                                  params.actuator, g.alpha, g.beta, dt, level_hz=g.level_hz,
                                  level_weight=g.level_weight)
            for a, g in stored.items()}


def write_design_report(path: str | Path, record: CalibrationRecord) -> Path:
    """The ``lqr`` report: gains, predicted RMS figures, roll gains, delay-line weights."""
    p = record.payload
    rows = []
    for a in AXLES:
        g = p["gains"][a]
        rows.append((a, g["alpha"], g["beta"], *g["K"][:5]))
    blocks = [table(rows, ("axle", "alpha 1/s^4", "beta 1/s^4", "k1 N/m", "k2 N/m",
                           "k3 N s/m", "k4 N s/m", "kF N/N"))]
    fig = []
    for a in AXLES:
        pr = p["predicted"][a]
        for name in ("passive", "delay_aware", "delay_free_ideal", "delay_free_delayed"):
            f = pr[name]
            if f is not None:
                fig.append((a, name, f["rms_x1"], f["rms_x2"], f["rms_body_accel"],
                            f["rms_force"]))
    blocks.append(table(fig, ("axle", "case", "RMS x1 m", "RMS x2 m", "RMS body accel m/s^2",
                              "RMS force N")))
    r = p["roll"]
    blocks.append(table([("front", r["front"]), ("rear", r["rear"]),
                         ("front share", r["front_share"])],
                        ("roll gain (eq 11)", "N/(m/s^2)")))
    blocks.append(svg_plot(
        [Series(np.arange(1, len(p["gains"][a]["K"]) - 4), p["gains"][a]["K"][5:], a)
         for a in AXLES],
        title="delay-aware gain on the commands in flight", xlabel="command age, steps",
        ylabel="gain, N/N"))
    if "spring" in p:
        srows = []
        for a, s in p["spring"].items():
            for row in s["table3"]:
                srows.append((a, row["name"], row["spring_rate"], row["rms_x1"], row["rms_x2"],
                              row["rms_power"], row["power_flow"]))
        blocks.append(table(srows, ("axle", "case", "spring N/m", "RMS x1 m", "RMS x2 m",
                                    "RMS power W", "power flow W")))
    return write_report(path, "Controller design (lqr)", record, blocks, notes=[
        "alpha, beta tuned so that the active RMS x1, x2 on the road equal the passive ones "
        "(paper section 4.1); gains on [x1..x4, actual force, commands in flight newest "
        "first]; F = -K z."])
