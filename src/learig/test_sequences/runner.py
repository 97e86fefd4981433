"""Run a sequence on the rig: steps, checks, evidence and reports.

:func:`run_sequence` starts a :class:`~learig.rig.api.Rig` for the sequence,
runs its steps, and writes ``DIR/evidence.mcap`` as it goes (plant cycles,
every raw CAN frame, decoded signals, drive status, events, measurements,
step results, rig timing, the run result; metadata and attachments), then
``report.html``, ``summary.json`` and ``junit.xml`` from that file alone, with
the same functions ``learig report`` uses. The verdict is PASS, FAIL or ERROR
(bad input, rig fault, DUT missing); a run that broke the rig's timing
contract cannot pass, and neither can one whose DUT left its enabled state or
latched a fault inside a measure step that no fault step (or E-stop) asked for
(see :func:`_dut_gate`): the DUT's ``DriveState`` and ``Fault*`` flags as they
arrived on the plant's bus, so the emulated drive and an external DUT alike.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import platform
import sys
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib import resources
from pathlib import Path
from typing import Any

from learig import __version__
from learig.drivers.codec import MessageCodec
from learig.drivers.emulated import DriveState, Fault
from learig.drivers.faults import DutObserver
from learig.errors import EvidenceError, LearigError
from learig.logs.report import Report, write_reports
from learig.logs.results import RigHealth, RunResult, StepResult
from learig.logs.signals import finalize_on_signals
from learig.logs.writer import EvidenceWriter
from learig.rig.api import RECORD_FIELDS, Rig, RigConfig
from learig.test_sequences.sequence import Sequence
from learig.test_sequences.steps import MeasureStep, RigFaultError, RunContext

#: Share of the real-time cycles that may overrun when a sequence sets no budget.
DEFAULT_OVERRUN_SHARE = 0.01

CORNERS = ("FL", "FR", "RL", "RR")


@dataclass(frozen=True)
class RunOutcome:
    """What a run produced.

    Attributes
    ----------
    result : RunResult
        The result record.
    report : Report
        The report files and the verdict rebuilt from the evidence.
    evidence : Path
        The MCAP file.
    """

    result: RunResult
    report: Report
    evidence: Path

    @property
    def exit_status(self) -> int:
        """0 PASS, 1 FAIL, 2 ERROR (or INCOMPLETE)."""
        return self.report.exit_status


#: Records and frames the evidence pump writes between two looks at the time (about
#: 5 and 10 us each): short pieces, so that background work returns by its time.
_PUMP_ROWS, _PUMP_FRAMES = 8, 4
#: The evidence file's chunk size in real time, bytes (see run_sequence).
_REALTIME_CHUNK_BYTES = 1 << 16


class _Evidence:
    """Streams the rig's records and frames into the evidence file as the run goes."""

    def __init__(self, writer: EvidenceWriter, rig: Rig, bus: str) -> None:
        self.w = writer
        self.rig = rig
        self.bus = bus
        self.plant = writer.add_record_channel(
            "/plant/cycle", {n: "number" for n in RECORD_FIELDS},
            description="one record per plant cycle (SI units; latencies in us)",
            plot=["body_accel_FL", "force_FL", "x2_FL", "roll"])
        self._rows = 0
        self._frames = 0
        self._events = 0
        db = rig.database
        self._codecs = {info.frame_id: (info.name, MessageCodec(info.message))
                        for info in db.messages.values()}
        self._sig = {
            fid: writer.add_record_channel(f"/can/signals/{name}",
                                           {s: "number" for s in codec.signal_names})
            for fid, (name, codec) in self._codecs.items()}
        self._status = rig.database["DriveStatus"].frame_id
        self._error: Exception | None = None  # what stopped the background pump

    def pump(self, until_ns: int | None = None) -> bool:
        """Write what the rig recorded since the last call; True when all of it is written.

        ``until_ns``: return by this ``time.monotonic_ns()`` with the rest left for the
        next call, checking the time every few items (the real-time clock's background
        work, see :class:`~learig.plant_rt.clock.RealtimeClock`); ``None``: write it all.
        """
        if self._error is not None:  # met in the background: reported here, once
            err, self._error = self._error, None
            raise err
        recs = self.rig.records()
        frames = self.rig.frames or []
        w, clock = self.w, time.monotonic_ns
        while self._rows < recs.shape[0]:
            end = min(self._rows + _PUMP_ROWS, recs.shape[0])
            for row in recs[self._rows:end].tolist():
                w.write_record(self.plant, round(row[0] * 1e9), row)
            self._rows = end
            if until_ns is not None and clock() >= until_ns:
                return False
        while self._frames < len(frames):
            end = min(self._frames + _PUMP_FRAMES, len(frames))
            for t, direction, fid, data in frames[self._frames:end]:
                self._frame(round(t * 1e9), direction, fid, data)
            self._frames = end
            if until_ns is not None and clock() >= until_ns:
                return False
        for ev in self.rig.events[self._events:]:
            w.write_event(round(ev.time * 1e9), ev.kind, "", ev.detail)
        self._events = len(self.rig.events)
        w.poll()
        return True

    def _frame(self, t_ns: int, direction: str, fid: int, data: bytes) -> None:
        self.w.write_can(t_ns, fid, data, direction=direction, bus=self.bus, is_fd=True)
        entry = self._codecs.get(fid)
        if entry is not None and len(data) == entry[1].length:
            values = entry[1].decode_values(data)
            self.w.write_record(self._sig[fid], t_ns, values)
            if fid == self._status:
                self._drive_status(t_ns, dict(zip(entry[1].signal_names, values, strict=True)))

    def background(self, until_ns: int) -> None:
        """:meth:`pump` as the real-time clock's background work. An error (disk full)
        stops it, and the next :meth:`pump`, outside the loop, raises it."""
        try:
            self.pump(until_ns)
        except Exception as err:
            self.rig.set_background(None)
            self._error = err

    def _drive_status(self, t_ns: int, v: dict[str, float]) -> None:
        faults = [k[5:] for k, x in v.items() if k.startswith("Fault") and x]
        for c in CORNERS:
            numeric = {k.removesuffix(f"_{c}"): x for k, x in v.items() if k.endswith(f"_{c}")}
            self.w.write_drive_status(t_ns, c, str(int(v.get("DriveStatusState", 0))),
                                      fault=",".join(faults) or None, **numeric)


def _attachments(writer: EvidenceWriter, seq: Sequence, rig: Rig) -> None:
    if seq.text:
        writer.add_attachment("sequence.yaml", seq.text, "application/yaml")
    src = rig.params.source
    data = resources.files("learig.data")
    try:
        text = Path(src).read_text() if Path(src).is_file() else \
            data.joinpath(Path(src).name).read_text()
        writer.add_attachment("vehicle_params.yaml", text, "application/yaml")
    except OSError:
        pass
    dbc = Path(rig.database.source)
    if dbc.is_file():
        writer.add_attachment(dbc.name, dbc.read_bytes(), "text/plain")
    for item in data.iterdir():
        if item.name.endswith((".yaml", ".json")) and item.name.startswith("tyre_fit"):
            writer.add_attachment(item.name, item.read_bytes())
    calib = data.joinpath("calibration")
    if calib.is_dir():
        for item in sorted(calib.iterdir(), key=lambda p: p.name):
            if item.is_file():
                writer.add_attachment(f"calibration/{item.name}", item.read_bytes())
    writer.add_attachment("rig_config.json", json.dumps(rig.config.__dict__, indent=2),
                          "application/json")


def _unexpected_timeouts(events: list[dict[str, Any]],
                         expected: list[tuple[float, float]]) -> int:
    """Demand timeouts (the supervisor's ``demand_timeout`` trips, one per timeout it
    counts) outside every window in which a fault step expected them."""
    return sum(1 for e in events if e["kind"] == "demand_timeout"
               and not any(t0 - 1e-9 <= e["time"] <= t1 + 1e-9 for t0, t1 in expected))


def _expected_window(step: object, t0: float, t1: float) -> tuple[float, float] | None:
    """When a step that ran from ``t0`` to ``t1`` (s) expects the safe state and the
    timeouts of its fault: from its start to its end or, for a fault that acts in the
    steps after it (a bare injection), to the end of the fault's reaction window.
    ``None`` for a step that expects none."""
    if not getattr(step, "expects_safe", False):
        return None
    reaction_end = getattr(step, "reaction_end", None)
    return t0, (max(t1, reaction_end(t0)) if reaction_end is not None else t1)


#: The DUT's states that are its safe reaction (``DriveState``): ramping down, safe.
_DUT_SAFE = (int(DriveState.RAMP_DOWN), int(DriveState.SAFE))
#: ``DriveStatus`` flag signal -> the drive's fault name (``FaultStrutE2E`` -> STRUT_E2E).
_FAULT_NAMES = {"FAULT" + f.name.replace("_", ""): f.name for f in Fault if f and f.name}


def _state_name(state: int) -> str:
    try:
        return DriveState(state).name
    except ValueError:
        return f"state {state}"


def _fault_name(flag: str) -> str:
    """``FaultStrutE2E`` -> ``STRUT_E2E``; a flag the drive's enum lacks, as it is."""
    return _FAULT_NAMES.get(flag.upper(), flag.removeprefix("Fault"))


def _dut_gate(obs: DutObserver, step: str, t0: float, t1: float,
              asked: list[tuple[float, float]]) -> str | None:
    """Why the run cannot be judged for what the DUT did in measure step ``step``
    (its cycles ``t0 <= t < t1``, s, as its checks see them), or None: it left the
    state it had before the step's first cycle for its safe reaction (ramp-down,
    safe), or latched a ``Fault*`` flag that was not set at the start, at a time
    outside every window in ``asked`` (where a fault step or an E-stop asked for it).
    A DUT already in its safe reaction at the start (after a fault or an E-stop) may
    stay there; a passive step in its standby state is fine."""
    def unasked(t: float) -> bool:
        return not any(a - 1e-9 <= t <= b + 1e-9 for a, b in asked)

    # What the DUT said in the step's first cycle (stamped t0) is the step's own.
    t0, t1 = t0 - 1e-9, t1 - 1e-9
    start = obs.state_at(t0)
    left = None
    if start is not None and start not in _DUT_SAFE:
        left = next((ts for ts, s in obs.states
                     if t0 < ts < t1 and s in _DUT_SAFE and unasked(ts)), None)
    prev = obs.flags_at(t0)
    latched: list[tuple[float, str]] = []
    for ts, flags in obs.flags:
        if not t0 < ts < t1:
            continue
        latched += [(ts, f) for f in sorted(flags - prev)
                    if f.startswith("Fault") and unasked(ts)]
        prev = flags
    if left is None and not latched:
        return None
    faults = ", ".join(dict.fromkeys(_fault_name(f) for _, f in latched))
    tail = f"during measure step {step!r}, which no fault step asked for"
    if left is not None:
        why = f"fault {faults}" if faults else "no fault flag reported"
        assert start is not None
        return f"the drive left {_state_name(start)} at t = {left:.3f} s ({why}) {tail}"
    return f"the drive latched fault {faults} at t = {latched[0][0]:.3f} s {tail}"


def _health(rig: Rig, seq: Sequence, expected: list[tuple[float, float]]) -> RigHealth:
    """The rig-health record; ``expected``: the windows (s) in which fault steps expected
    demand timeouts (those outside count against the run)."""
    t = rig.timing()
    h = rig.health()
    realtime = rig.config.clock == "realtime"
    budget = seq.overrun_budget
    if budget is None:
        budget = int(DEFAULT_OVERRUN_SHARE * t["cycles"]) if realtime else 0
    return RigHealth(
        cycles=int(t["cycles"]), overruns=int(t["overruns"]), overrun_budget=budget,
        dropped_samples=int(t["dropped_samples"]),
        unexpected_can_timeouts=_unexpected_timeouts(h["safety_events"], expected),
        max_wake_latency_us=t["wakeup_latency"]["max_us"],
        max_compute_us=t["compute"]["max_us"], clock=rig.config.clock)


class _Progress:
    """A progress line on a terminal; silent in CI or when not a terminal."""

    def __init__(self, total: float, enabled: bool | None) -> None:
        if enabled is None:
            enabled = sys.stderr.isatty() and not os.environ.get("CI")
        self.enabled = enabled
        self.total = max(total, 1e-9)
        self.done = 0.0
        self.step = ""

    def __call__(self, dt: float) -> None:
        self.done += dt
        if self.enabled:
            frac = min(1.0, self.done / self.total)
            bar = "#" * int(30 * frac)
            sys.stderr.write(f"\r[{bar:<30}] {100 * frac:5.1f} %  {self.step[:40]:<40}")
            sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


def _try_write(writer: EvidenceWriter, write: Callable[[], None]) -> EvidenceError | None:
    """Run an evidence write; the error instead of raising it (the file is gone or closed)."""
    if writer.closed:  # finalized by a signal: not a single byte more
        return EvidenceError(writer.path, "", "closed by a signal")
    try:
        write()
    except EvidenceError as err:
        return err
    return None


def _safe_stop(rig: Rig, seconds: float = 0.1) -> None:
    """E-stop and run ``seconds`` more, so the DUT is told and ramps to its safe state."""
    if rig.loop is None:
        return
    rig.estop()
    with contextlib.suppress(LearigError):
        rig.advance(seconds)


def run_sequence(
    seq: Sequence,
    out_dir: str | Path,
    config: RigConfig | None = None,
    *,
    progress: bool | None = None,
    on_step: Callable[[StepResult], None] | None = None,
    idle_evidence: bool = True,
) -> RunOutcome:
    """Run ``seq`` and write its evidence and reports into ``out_dir``.

    Parameters
    ----------
    seq : Sequence
        The (validated) sequence.
    out_dir : str or Path
        Folder for ``evidence.mcap``, ``report.html``, ``summary.json``, ``junit.xml``.
    config : RigConfig, optional
        Clock, bus, DUT, seed...; the sequence's ``rig`` section sets the model,
        speed and road over it.
    progress : bool, optional
        Show a progress bar (default: on a terminal outside CI).
    on_step : callable, optional
        Called with each step result as it is judged.
    idle_evidence : bool
        Real time: write the evidence in the loop's idle time (default). False: only
        between chunks, in the writer's default chunks, as before (what the bench
        compares it with).

    Returns
    -------
    RunOutcome
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    base = config or RigConfig()
    cfg = RigConfig(**{**base.__dict__, "model": seq.model, "speed": seq.speed,
                       "road_class": seq.road["class"], "road_length": seq.road["length"],
                       "seed": base.seed if base.seed != 1 else seq.road["seed"]})
    evidence = out / "evidence.mcap"
    started = datetime.now(UTC).isoformat(timespec="seconds")
    run_id = uuid.uuid4().hex[:12]
    meta = {"sequence": seq.name, "seed": cfg.seed, "clock": cfg.clock, "bus": cfg.bus,
            "dut": cfg.dut, "model": cfg.model, "rig_id": cfg.rig_id, "run_id": run_id,
            "learig_version": __version__, "host": platform.node(), "started_utc": started}
    rig = Rig(cfg)
    bar = _Progress(seq.duration, progress)
    steps: list[StepResult] = []
    error: str | None = None
    finished = False
    t_wall = time.monotonic()
    # Real time: chunks of 64 kB, as each is compressed and indexed in one piece of the
    # loop's idle time (a 1 MB chunk took 4 ms, four periods; 64 kB about 0.3 ms).
    idle = idle_evidence and cfg.clock == "realtime"
    chunking = {"chunk_size_bytes": _REALTIME_CHUNK_BYTES} if idle else {}
    with EvidenceWriter(evidence, metadata=meta, **chunking) as writer:
        restore = finalize_on_signals(writer)
        try:
            rig.start(record_frames=True)
            _attachments(writer, seq, rig)
            ev = _Evidence(writer, rig, cfg.bus)

            def pump_and_show(dt: float) -> None:
                ev.pump()  # within a step too: a killed run loses only the open chunk
                bar(dt)

            # Real time: the evidence is written in the loop's idle time, not in stalls
            # of it between chunks; what is left, in the pumps between chunks.
            rig.set_background(ev.background if idle else None)
            ctx = RunContext(rig=rig, base_dir=Path(seq.source).parent,
                             progress=pump_and_show)
            # Where fault steps expect demand timeouts, (from, to) s: each its own step
            # and its fault's reaction window, never the steps after them.
            expected: list[tuple[float, float]] = []
            # Where the DUT's safe reaction is asked for (the DUT gate): those windows,
            # and from each E-stop to the re-arm after it.
            estops: list[tuple[float, float]] = []
            try:
                for i, step in enumerate(seq.steps):
                    bar.step = f"{i + 1}/{len(seq.steps)} {step.kind}"
                    t0 = rig.now
                    writer.write_event(int(t0 * 1e9), "step_start", step.kind,
                                       f"step {i + 1} of {len(seq.steps)}")
                    try:
                        res = step.run(ctx)
                    except RigFaultError as fault:
                        res = StepResult(getattr(step, "name", f"{i + 1}_{step.kind}"),
                                         kind=step.kind, start_s=t0, end_s=rig.now,
                                         error=str(fault))
                    window = _expected_window(step, t0, rig.now)
                    if window is not None:
                        expected.append(window)
                    if step.kind == "estop":
                        estops.append((t0, math.inf))
                    elif step.kind == "rearm" and res is None and estops \
                            and estops[-1][1] == math.inf:
                        estops[-1] = (estops[-1][0], rig.now)
                    if isinstance(step, MeasureStep) and res is not None \
                            and res.error is None and rig.faults is not None:
                        reason = _dut_gate(rig.faults.observer, res.name, t0, rig.now,
                                           expected + estops)
                        if reason is not None:
                            res = dataclasses.replace(res, error=reason)
                    ev.pump()
                    writer.write_event(int(rig.now * 1e9), "step_end", step.kind)
                    if res is not None:
                        steps.append(res)
                        writer.write_step(int(rig.now * 1e9), res)
                        for m in res.measurements:
                            writer.write_measurement(int(rig.now * 1e9), m)
                        if on_step is not None:
                            on_step(res)
                        if res.error is not None:
                            error = res.error
                            break
                else:
                    finished = True
                health = _health(rig, seq, expected)
            finally:
                # The file may be gone (disk full) or finalized (SIGINT/SIGTERM): the rig
                # still goes to its safe state and stops; nothing here may raise over that.
                rig.set_background(None)
                lost = _try_write(writer, ev.pump)
                if lost is not None:
                    _safe_stop(rig)
                tm = rig.timing()
                clock_timing = rig.loop.clock.timing  # type: ignore[union-attr]
                rig.stop()
                for name, hist in (("wakeup_latency", clock_timing.wakeup),
                                   ("compute", clock_timing.compute),
                                   ("compute_on_time", clock_timing.compute_on_time)):
                    d = hist.as_dict()
                    # The summary names its stats p99_us etc.; the schema (unit us) p99.
                    stats = {k.removesuffix("_us"): v for k, v in tm[name].items()
                             if v is not None}
                    _try_write(writer, lambda n=name, d=d, st=stats: writer.write_timing(
                        int(rig.now * 1e9), n, "us", d["edges_us"], d["counts"], **st))
        except LearigError as err:
            if isinstance(err, EvidenceError) and not writer.closed:
                raise EvidenceError(err.source, err.field, f"{err.reason}; run aborted, the "
                                    "rig was brought to its safe state (E-stop)") from err
            error = f"{type(err).__name__}: {err}"
            health = RigHealth(clock=cfg.clock)
        result = RunResult(
            sequence=seq.name, steps=tuple(steps), rig_health=health, finished=finished,
            error=error, run_id=run_id, started_utc=started,
            duration_s=time.monotonic() - t_wall,
            info={"seed": cfg.seed, "clock": cfg.clock, "bus": cfg.bus, "dut": cfg.dut,
                  "model": cfg.model, "description": seq.description,
                  "sim_time_s": rig.now if rig.loop is not None else 0.0})
        writer.write_result(result)
        restore()
    bar.close()
    report = write_reports(evidence, out)
    return RunOutcome(result=result, report=report, evidence=evidence)


def summary_line(outcome: RunOutcome) -> str:
    """One line for the terminal: verdict, checks, files."""
    r = outcome.result
    checks = r.checks()
    failed = [c.name for c in checks if str(c.outcome) in ("FAIL", "ERROR")]
    text = f"{r.sequence}: {outcome.report.verdict} ({len(checks)} checks"
    text += f", not passed: {', '.join(failed)})" if failed else ")"
    if r.error:
        text += f" - {r.error}"
    return text + f"\n  report: {outcome.report.html}"


def load_any(name_or_file: str) -> Sequence:
    """A library sequence by name, or a sequence file by path."""
    from learig.test_sequences.library import find

    return find(name_or_file)


__all__ = ["RunOutcome", "load_any", "run_sequence", "summary_line"]


