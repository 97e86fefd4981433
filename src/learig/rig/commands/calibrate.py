"""Calibration routines: ``learig calibrate ROUTINE``, each writing a record and a report.

Routines: ``lqr`` (controller design: ride gains tuned the paper's way, roll
gains, optionally the spring study; no rig), ``sensor`` (displacement-sensor
offset and gain), ``force-constant`` (LEA force constant from a current sweep),
``latency`` (CAN round trip plant -> DUT -> plant), ``conformance`` (emulated
drive against a recorded drive), and ``check`` (validate records). The rig
routines take the rig's options: the same command runs against the emulated
drive in virtual time (the default) and against the real DUT
(``--dut external --bus socketcan:can0 --clock realtime``). ``--out`` is a
record file (``.json``/``.yaml``) or a folder; the report (``.html``) and the
data the fit used (``.npz``) go beside the record.

The ``--inject-*`` options put known errors into the emulated set-up (a sensor
offset and gain on the plant's ``StrutDisp``, a force constant, a delay on the
DUT's sends, an actuator delay and bandwidth) so a routine can be seen to
recover them; they need ``--dut emulated``.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from learig.calibration import canlog, conformance, force_constant, latency, lqr_design, sensor
from learig.calibration.records import (
    CalibrationRecord,
    load_active_set,
    write_record,
)
from learig.errors import ConfigError
from learig.plant_rt.params import ParamSet, load_params
from learig.rig.api import Rig
from learig.rig.commands.run import add_rig_options, rig_config

CORNERS = ("FL", "FR", "RL", "RR")
RECORD_SUFFIXES = (".json", ".yaml", ".yml")


# -- output ----------------------------------------------------------------------------
def out_paths(out: str | None, default_name: str) -> tuple[Path, Path, Path]:
    """Record, report and data paths from ``--out`` (a record file or a folder)."""
    p = Path(out or "calibration")
    rec = p if p.suffix.lower() in RECORD_SUFFIXES else p / default_name
    return rec, rec.with_suffix(".html"), rec.with_suffix(".npz")


def _save(record: CalibrationRecord, out: str | None, default_name: str,
          data: dict[str, Any] | None,
          report: Callable[[Path, CalibrationRecord], Path]) -> Path:
    rec_p, rep_p, data_p = out_paths(out, default_name)
    write_record(record, rec_p)
    if data is not None:
        np.savez_compressed(data_p, **{k: np.asarray(v, dtype=float) for k, v in data.items()})
    report(rep_p, record)
    print(f"record: {rec_p}\nreport: {rep_p}" + (f"\ndata:   {data_p}" if data else ""))
    return rec_p


def _floats4(text: str, what: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError as err:
        raise ConfigError("command line", what, f"{text!r}: not numbers") from err
    if len(vals) == 1:
        vals *= 4
    if len(vals) != 4:
        raise ConfigError("command line", what, f"{text!r}: one value or four (FL,FR,RL,RR)")
    return vals


# -- the rig ---------------------------------------------------------------------------
class DelayedSends:
    """Holds the in-process DUT's outgoing frames ``n`` steps: a known DUT-side delay.

    Wraps the drive's bus node: frames it sends in step ``k`` reach the bus in
    step ``k + n``. For calibration tests of the latency routine only.

    Parameters
    ----------
    node : DriveNode
        The emulated drive on its bus.
    n : int
        Steps to hold each frame.
    """

    def __init__(self, node: Any, n: int) -> None:
        self.node = node
        self.bus = node.bus
        self.n = n
        self.k = 0
        self.queue: deque[tuple[int, Any]] = deque()
        node.bus = self

    def send(self, msg: Any, timeout: float | None = None) -> None:
        """Queue a frame (the node's send)."""
        self.queue.append((self.k, msg))

    def step(self, now: float) -> None:
        """Step the node, then release the frames that are ``n`` steps old."""
        self.node.step(now)
        while self.queue and self.queue[0][0] <= self.k - self.n:
            self.bus.send(self.queue.popleft()[1])
        self.k += 1


def _params(args: argparse.Namespace) -> ParamSet:
    """The parameter set, with the injected actuator values."""
    p = load_params(args.params)
    changes = {}
    if getattr(args, "inject_force_constant", None) is not None:
        changes["force_constant"] = args.inject_force_constant
    if getattr(args, "inject_actuator_delay", None) is not None:
        changes["delay"] = args.inject_actuator_delay
    if getattr(args, "inject_bandwidth", None) is not None:
        changes["bandwidth"] = args.inject_bandwidth
    if changes:
        p = dataclasses.replace(p, actuator=dataclasses.replace(p.actuator, **changes))
    return p


def _injected(args: argparse.Namespace) -> dict[str, Any]:
    return {k: v for k, v in vars(args).items() if k.startswith("inject_") and v is not None}


def start_rig(args: argparse.Namespace) -> Rig:
    """Start the rig from the common options with frame recording and the injections."""
    inj = _injected(args)
    if inj and args.dut != "emulated":
        raise ConfigError("command line", "--" + next(iter(inj)).replace("_", "-"),
                          "injections need --dut emulated")
    rig = Rig(rig_config(args), params=_params(args))
    rig.start(record_frames=True)
    loop = rig.loop
    assert loop is not None
    if getattr(args, "inject_sensor_offset", None) is not None:
        loop.sensor_offset = _floats4(args.inject_sensor_offset, "--inject-sensor-offset")
    if getattr(args, "inject_sensor_gain", None) is not None:
        loop.sensor_gain = _floats4(args.inject_sensor_gain, "--inject-sensor-gain")
    if getattr(args, "inject_delay_cycles", None):
        loop.dut = DelayedSends(loop.dut, int(args.inject_delay_cycles))
    return rig


def _settings(args: argparse.Namespace, base: dict[str, Any]) -> dict[str, Any]:
    return {**base, "clock": args.clock, "bus": args.bus, "dut": args.dut,
            "params": args.params or "Table 1 (shipped)", "injected": _injected(args)}


def _source(args: argparse.Namespace) -> str:
    return f"rig {args.rig_id}, dut {args.dut}, bus {args.bus}, clock {args.clock}"


def force_test(rig: Rig, schedule: list[tuple[float, list[float]]], end: float,
               lead: float = 0.1) -> float:
    """Run setpoint steps in force test (standing car, strut blocked); return the start time.

    Parameters
    ----------
    rig : Rig
        A started rig.
    schedule : list
        ``(time from start s, [FL, FR, RL, RR] N)``, in time order.
    end : float
        Time from start when the test ends, s.
    lead : float
        Zero setpoint before the first step (the drive enables), s.
    """
    loop = rig.loop
    assert loop is not None
    rig.set_speed(0.0)
    rig.set_mode("force_test")
    loop.force_setpoints = [0.0] * 4
    rig.advance(lead)
    t0 = rig.now
    times = [s for s, _ in schedule] + [end]
    for (s, sp), nxt in zip(schedule, times[1:], strict=True):
        loop.force_setpoints = [float(v) for v in sp]
        rig.advance(max(nxt - s, 0.0))
    loop.force_setpoints = [0.0] * 4
    rig.advance(0.05)
    return t0


# -- lqr ---------------------------------------------------------------------------------
def _lqr_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--params", metavar="FILE", help="parameter file (default Table 1)")
    p.add_argument("--road-class", default="B", help="ISO 8608 class of the tuning road")
    p.add_argument("--speed", type=float, default=22.0, help="speed, m/s (default 22)")
    p.add_argument("--length", type=float, default=2000.0, help="road length, m")
    p.add_argument("--seed", type=int, default=1, help="road seed (default 1)")
    p.add_argument("--spring", action="store_true",
                   help="also the spring-rate study of section 5.1 (about 20 s more)")
    p.add_argument("--out", metavar="PATH",
                   help=f"record file or folder (default calibration/{lqr_design.RECORD_NAME})")


def run_lqr(args: argparse.Namespace) -> int:
    """Design the controller, write the ``lqr`` record and report."""
    from learig.calibration.ride import RideScenario

    params = load_params(args.params)
    sc = RideScenario(road_class=args.road_class, speed=args.speed, length=args.length,
                      seed=args.seed)
    design = lqr_design.design_controller(params, sc, spring=args.spring)
    record = lqr_design.design_record(design, params)
    for a, g in design.gains.items():
        print(f"{a}: alpha {g.alpha:.6g}, beta {g.beta:.6g}, k1..k4 "
              + ", ".join(f"{v:.1f}" for v in g.K[:4]))
    print(f"roll gains (eq 11): front {design.roll.front:.1f}, rear {design.roll.rear:.1f} "
          "N/(m/s^2)")
    _save(record, args.out, lqr_design.RECORD_NAME, None,
          lambda path, rec: lqr_design.write_design_report(path, rec))
    return 0


# -- sensor ------------------------------------------------------------------------------
def _sensor_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=float, default=sensor.DEFAULT_SETTINGS["duration"],
                   help="seconds of passive driving on the road")
    p.add_argument("--inject-sensor-offset", metavar="M[,M,M,M]",
                   help="emulated: StrutDisp offset, m (one value or FL,FR,RL,RR)")
    p.add_argument("--inject-sensor-gain", metavar="G[,G,G,G]",
                   help="emulated: StrutDisp gain, -")


def run_sensor(args: argparse.Namespace) -> int:
    """Fit each corner's StrutDisp against the plant's reference x2."""
    settle = sensor.DEFAULT_SETTINGS["settle"]
    rig = start_rig(args)
    try:
        rig.set_mode("passive")
        rig.advance(settle + args.duration)
        rec = rig.records()
        frames = list(rig.frames or ())
        db, dt = rig.database, rig.config.dt
    finally:
        rig.stop()
    st = canlog.decode(frames, db, "StrutState", "tx")
    ref_tick = np.rint(rec[:, 0] / dt).astype(np.int64) + 1  # row k holds x2 after step k
    from learig.rig.api import RECORD_FIELDS

    col = {n: i for i, n in enumerate(RECORD_FIELDS)}
    keep = st["StrutState_PlantTick"] >= settle / dt
    fits, data = {}, {}
    for c in CORNERS:
        r, m = sensor.pair_by_tick(st["StrutState_PlantTick"][keep], st[f"StrutDisp_{c}"][keep],
                                   ref_tick, rec[:, col[f"x2_{c}"]])
        fits[c] = sensor.fit_sensor(r, m)
        data[f"reference_{c}"], data[f"measured_{c}"] = r, m
    settings = _settings(args, {**sensor.DEFAULT_SETTINGS, "duration": args.duration,
                                "speed": args.speed})
    record = sensor.sensor_record(fits, data, rig_id=args.rig_id, settings=settings,
                                  source=_source(args), valid_days=args.valid_days)
    for c, f in fits.items():
        print(f"{c}: offset {1e6 * f.offset:+.2f} um, gain {f.gain:.5f}, residual RMS "
              f"{1e6 * f.residual_rms:.2f} um over {1e3 * f.reference_min:.1f}.."
              f"{1e3 * f.reference_max:.1f} mm ({f.n} samples)")
    _save(record, args.out, "sensor.json", data,
          lambda path, r: sensor.write_sensor_report(path, r, data))
    return 0


# -- force constant ------------------------------------------------------------------
def _fc_options(p: argparse.ArgumentParser) -> None:
    d = force_constant.DEFAULT_SETTINGS
    p.add_argument("--peak", type=float, default=d["peak"], help="largest setpoint, N")
    p.add_argument("--step", type=float, default=d["step"], help="setpoint step, N")
    p.add_argument("--hold", type=float, default=d["hold"], help="seconds per level")
    p.add_argument("--inject-force-constant", type=float, metavar="N/A",
                   help="emulated: the drive's force constant")


def run_force_constant(args: argparse.Namespace) -> int:
    """Sweep the setpoint, fit thrust against phase current per corner."""
    settle = force_constant.DEFAULT_SETTINGS["settle"]
    levels = force_constant.sweep_levels(args.peak, args.step)
    schedule = [(j * args.hold, [v] * 4) for j, v in enumerate(levels)]
    rig = start_rig(args)
    try:
        t0 = force_test(rig, schedule, len(levels) * args.hold)
        frames = list(rig.frames or ())
        db = rig.database
    finally:
        rig.stop()
    ds = canlog.decode(frames, db, "DriveStatus", "rx")
    mask = force_constant.settled_mask(ds["t"], [t0 + s for s, _ in schedule], args.hold,
                                       settle) & (ds["DriveStatusState"] == 2)
    fits, data = {}, {}
    for c in CORNERS:
        i, f = ds[f"PhaseCurrent_{c}"][mask], ds[f"StatusForce_{c}"][mask]
        fits[c] = force_constant.fit_force_constant(i, f)
        data[f"current_{c}"], data[f"thrust_{c}"] = i, f
    settings = _settings(args, {"peak": args.peak, "step": args.step, "hold": args.hold,
                                "settle": settle, "levels": levels})
    record = force_constant.force_constant_record(fits, data, rig_id=args.rig_id,
                                                  settings=settings, source=_source(args),
                                                  valid_days=args.valid_days)
    for c, f in fits.items():
        onset = "none in sweep" if f.onset_current is None else f"{f.onset_current:.2f} A"
        print(f"{c}: k_f {f.force_constant:.4f} N/A, intercept {f.intercept:+.2f} N, residual "
              f"RMS {f.residual_rms:.2f} N, onset of non-linearity {onset}, up to "
              f"{f.max_current:.2f} A")
    _save(record, args.out, "force_constant.json", data,
          lambda path, r: force_constant.write_force_constant_report(path, r, data))
    return 0


# -- latency -------------------------------------------------------------------------------
def _latency_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=float, default=latency.DEFAULT_SETTINGS["duration"],
                   help="seconds of active ride on the road")
    p.add_argument("--inject-delay-cycles", type=int, metavar="N",
                   help="emulated: hold the drive's frames N steps before sending")


def run_latency(args: argparse.Namespace) -> int:
    """Round trip of strut-state ticks through the DUT."""
    settle = latency.DEFAULT_SETTINGS["settle"]
    rig = start_rig(args)
    try:
        rig.set_mode("active")
        rig.advance(settle + args.duration)
        frames = list(rig.frames or ())
        db, dt = rig.database, rig.config.dt
    finally:
        rig.stop()
    st = canlog.decode(frames, db, "StrutState", "tx")
    fd = canlog.decode(frames, db, "ForceDemand", "rx")
    keep = fd["t"] >= settle
    rtt = latency.round_trips(st["t"], st["StrutState_PlantTick"], fd["t"][keep],
                              fd["ForceDemand_StateTick"][keep])
    fig = latency.latency_figures(rtt, dt)
    data = {"round_trip": rtt}
    settings = _settings(args, {**latency.DEFAULT_SETTINGS, "duration": args.duration,
                                "speed": args.speed})
    record = latency.latency_record(fig, data, rig_id=args.rig_id, settings=settings,
                                    source=_source(args), valid_days=args.valid_days)
    print(f"round trip over {fig.count} ticks: p50 {1e3 * fig.p50:.3f} ms "
          f"({fig.p50_cycles:g} cycles), p99 {1e3 * fig.p99:.3f} ms ({fig.p99_cycles:g}), "
          f"max {1e3 * fig.max:.3f} ms ({fig.max_cycles:g})")
    _save(record, args.out, "latency.json", data,
          lambda path, r: latency.write_latency_report(path, r, data))
    return 0


# -- conformance -------------------------------------------------------------------------
def _conf_options(p: argparse.ArgumentParser) -> None:
    d = conformance.DEFAULT_SETTINGS
    p.add_argument("--log", metavar="FILE",
                   help="recorded drive response (.asc/.blf/.log CAN log or .mcap evidence); "
                   "default: run the stimulus on the rig's DUT now and log it")
    p.add_argument("--duration", type=float, default=d["duration"], help="stimulus, s")
    p.add_argument("--amplitude", type=float, default=d["amplitude"], help="step range, N")
    p.add_argument("--stimulus-seed", type=int, default=d["seed"], help="step sequence seed")
    p.add_argument("--inject-actuator-delay", type=float, metavar="S",
                   help="emulated: the drive's actuator delay, s")
    p.add_argument("--inject-bandwidth", type=float, metavar="HZ",
                   help="emulated: the drive's actuator bandwidth, Hz")


def record_drive_log(args: argparse.Namespace, path: Path) -> Path:
    """Run the conformance stimulus on the rig's DUT; log its force frames to ``path``."""
    d = conformance.DEFAULT_SETTINGS
    schedule = conformance.stimulus(args.duration, args.amplitude, d["hold_min"], d["hold_max"],
                                    args.stimulus_seed)
    rig = start_rig(args)
    try:
        force_test(rig, schedule, args.duration)
        frames = list(rig.frames or ())
        db = rig.database
    finally:
        rig.stop()
    keep = {db["ForceDemand"].frame_id, db["RigControl"].frame_id}
    return canlog.write_log([f for f in frames if f[2] in keep], path)


def run_conformance(args: argparse.Namespace) -> int:
    """Fit the recorded drive, compare the emulator; exit 1 when not conformant."""
    rec_p, _, _ = out_paths(args.out, "conformance.json")
    if args.log:
        log_p = Path(args.log)
    else:
        log_p = record_drive_log(args, rec_p.with_name(rec_p.stem + "_drive.log"))
        print(f"log:    {log_p}")
    from learig.drivers.database import load_database

    db = load_database(None)
    frames = canlog.read_frames(log_p)
    fd = canlog.decode(frames, db, "ForceDemand")
    dt = conformance.sample_period(fd["t"])
    emulator = load_params(args.params).actuator  # the nominal emulator, not the injected one
    corners, traces = {}, {}
    for c in CORNERS:
        u, y = fd[f"ForceDemand_{c}"], fd[f"ForceActual_{c}"]
        corners[c] = conformance.check_corner(u, y, emulator, dt)
        traces[c] = (fd["t"], u, y)
    settings = {"log": str(log_p), "dt": dt,
                **({} if args.log else _settings(args, {
                    "duration": args.duration, "amplitude": args.amplitude,
                    "stimulus_seed": args.stimulus_seed}))}
    record = conformance.conformance_record(
        corners, emulator, data_sha256=hashlib.sha256(log_p.read_bytes()).hexdigest(),
        rig_id=args.rig_id, settings=settings, source=f"log {log_p.name}",
        valid_days=args.valid_days)
    for c, r in corners.items():
        print(f"{c}: delay {1e3 * r.fit.delay:.3f} ms, bandwidth {r.fit.bandwidth:.2f} Hz, "
              f"gain {r.fit.gain:.4f}; emulator force error RMS {r.force_error_rms:.1f} N "
              f"({100 * r.force_error_relative:.2f} %), peak {r.force_error_peak:.0f} N")
    ok = record.payload["conformant"]
    print(f"emulator ({1e3 * emulator.delay:g} ms, {emulator.bandwidth:g} Hz): "
          + ("CONFORMANT" if ok else "NOT CONFORMANT"))
    _save(record, args.out, "conformance.json", None,
          lambda path, r: conformance.write_conformance_report(path, r, traces, emulator))
    return 0 if ok else 1


# -- check ---------------------------------------------------------------------------------
def _check_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("paths", nargs="*", metavar="PATH",
                   help="record files or folders (default: the shipped records)")
    p.add_argument("--rig-id", help="refuse records of another rig")


def run_check(args: argparse.Namespace) -> int:
    """Validate records (hash, fields, expiry, rig); print one line each."""
    sources: list[Any] = args.paths or [None]
    for s in sources:
        for line in load_active_set(s, rig_id=args.rig_id).summary():
            print(f"ok: {line}")
    return 0


#: Routine -> (options, run, one-line help, takes the rig options).
ROUTINES: dict[str, tuple[Callable[[argparse.ArgumentParser], None],
                          Callable[[argparse.Namespace], int], str, bool]] = {
    "lqr": (_lqr_options, run_lqr, "controller design: ride gains (alpha, beta tuned), roll "
            "gains, spring study", False),
    "sensor": (_sensor_options, run_sensor, "displacement-sensor offset and gain", True),
    "force-constant": (_fc_options, run_force_constant, "LEA force constant from a current "
                       "sweep", True),
    "latency": (_latency_options, run_latency, "CAN round trip plant -> DUT -> plant", True),
    "conformance": (_conf_options, run_conformance, "emulated drive against a recorded "
                    "drive response", True),
    "check": (_check_options, run_check, "validate calibration records", False),
}


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of ``learig calibrate``: one sub-command per routine."""
    sub = parser.add_subparsers(dest="routine", metavar="ROUTINE")
    sub.required = True
    for name, (options, fn, help_text, rig) in ROUTINES.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if rig:
            add_rig_options(p)
            p.add_argument("--valid-days", type=float, default=90.0,
                           help="days until the record expires (default 90)")
        options(p)
        p.set_defaults(_routine=fn)


def run(args: argparse.Namespace) -> int:
    """Run the chosen routine; its exit status."""
    return int(args._routine(args))
