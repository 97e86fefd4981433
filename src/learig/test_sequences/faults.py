"""The ``fault`` step: inject a fault, judge the DUT's reaction, and recover.

A fault step schedules one fault (:mod:`learig.drivers.faults`) ``start`` s
after the step begins, for ``duration`` s, on one message and direction (CAN),
one strut sensor (plant) or one drive corner (emulated drive). With ``expect``
it runs the fault and judges the reaction; with ``recover`` it then re-arms
the rig and re-enables the drive and judges the recovery::

    - fault:
        type: drop                 # see learig.drivers.faults.FAULT_TYPES
        message: ForceDemand       # direction rx (DUT to plant) from the DBC sender
        start: 0.1                 # s after the step starts
        duration: 0.05
        expect:
          safe_within: 0.06        # s from the fault's start to a settled safe state
          fault_flag: FaultEStop   # set in DriveStatus (as the DUT sent it)
          max_force: 5000          # N, peak |force| from the fault on
        recover: {within: 1.0}     # s from the re-enable to the drive active again

Measurements are named ``<fault name>.<quantity>`` (the name defaults to
``<type>_<target>_<duration>ms``, e.g. ``drop_ForceDemand_50ms``), so a
campaign of fault steps reads as a table in the report:

``reaction_ms``
    fault start to the first safe reaction: the plant's supervisor in its safe
    state, or the DUT reporting ``RAMP_DOWN``/``SAFE`` (``react_within``).
``safe_state_ms``
    fault start to a settled safe state: reacted, and every applied strut
    force within ``settle_force`` (default 50 N) from then to the window's end
    (``safe_within``).
``tripped``
    with ``tolerated: true``: 1 when the rig or DUT went safe (limit 0).
``peak_force_N``
    largest applied strut force from the fault's start to the window's end
    (``max_force``, default the actuator's peak force).
``flag_ms``
    fault start to the first ``DriveStatus`` with ``fault_flag`` set.
``rejected_frames``
    frames the plant and the drive refused in the window (E2E), recorded.
``active_before_reenable_ms``
    time the DUT was active between its reaction (or, when it reported none,
    the plant's safe state) and the re-enable (limit 0: no recovery on a
    faulty stream or without an explicit re-enable); not for a tolerated fault.
``recovery_ms``
    the re-enable (a 0 -> 1 edge of ``RigEnable``, after the fault's end and
    the plant's re-arm) to the DUT active again (``within``).

The step sets :attr:`~learig.test_sequences.steps.RunContext.expect_safe`
while the fault acts (a fault's safe state is not a rig fault) and clears it
once the rig has recovered.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from learig.drivers.faults import FaultSpec, make_fault
from learig.errors import ConfigError
from learig.logs.results import Measurement, StepResult, at_most, record_only
from learig.rig.api import RECORD_FIELDS
from learig.test_sequences.steps import STEPS, RunContext, Step, Where, _number, _only

#: DriveState values that are a safe reaction (RAMP_DOWN, SAFE), and ACTIVE.
SAFE_STATES = (3, 4)
ACTIVE = 2

EXPECT_KEYS = {"window", "react_within", "safe_within", "fault_flag", "max_force",
               "settle_force", "tolerated"}
RECOVER_KEYS = {"within"}


@dataclass(frozen=True)
class Expect:
    """The reaction a fault step expects (see the module docstring)."""

    window: float | None = None
    react_within: float | None = None
    safe_within: float | None = None
    fault_flag: tuple[str, ...] = ()
    max_force: float | None = None
    settle_force: float = 50.0
    tolerated: bool = False


@dataclass
class FaultStep(Step):
    """``fault: {type, start, duration, ..., expect, recover}``: see the module docstring."""

    spec: FaultSpec
    expect: Expect | None = None
    recover_within: float | None = None
    kind: ClassVar[str] = "fault"
    #: A fault's safe state is expected: not a rig fault, and no unexpected timeout.
    expects_safe: ClassVar[bool] = True

    @classmethod
    def parse(cls, params: Any, where: Where, base_dir: Path) -> FaultStep:
        """Validate the fault (type, message, signal, numbers) and its expectations."""
        if not isinstance(params, dict) and not hasattr(params, "items"):
            raise where.error("parameters must be a mapping")
        p = dict(params.items())
        ln = getattr(params, "line_of", lambda k: where.line)
        expect_raw = p.pop("expect", None)
        recover_raw = p.pop("recover", None)
        kind = p.pop("type", None)
        if kind is None:
            raise where.error("missing", "type")
        start = _number(params, "start", where, default=0.0, minimum=0.0)
        p.pop("start", None)
        duration = _number(params, "duration", where, positive=True)
        p.pop("duration")
        try:
            spec = make_fault(str(kind), start, duration, source=where.source, **p)
        except ConfigError as err:
            key = err.field if err.field in params else ("type" if err.field == "type" else "")
            raise where.error(err.reason, err.field, ln(key) if key else where.line) from None
        expect = None
        if expect_raw is not None:
            sub = Where(where.source, f"{where.field}.expect", ln("expect"))
            _only(expect_raw, EXPECT_KEYS, sub)
            flag = expect_raw.get("fault_flag", ())
            flags = (flag,) if isinstance(flag, str) else tuple(flag)
            from learig.drivers.database import load_database

            known = [s.name for s in load_database()["DriveStatus"].message.signals
                     if s.name.startswith(("Fault", "Derate_"))]
            for f in flags:
                if f not in known:
                    raise sub.error(f"{f!r}: not a DriveStatus flag; known: {', '.join(known)}",
                                    "fault_flag")
            tolerated = expect_raw.get("tolerated", False)
            if not isinstance(tolerated, bool):
                raise sub.error(f"must be true or false, got {tolerated!r}", "tolerated")

            def opt(key: str) -> float | None:
                return _number(expect_raw, key, sub, positive=True) if key in expect_raw \
                    else None

            expect = Expect(window=opt("window"), react_within=opt("react_within"),
                            safe_within=opt("safe_within"), fault_flag=flags,
                            max_force=opt("max_force"),
                            settle_force=_number(expect_raw, "settle_force", sub, default=50.0,
                                                 positive=True),
                            tolerated=tolerated)
            if tolerated and (expect.safe_within or expect.react_within):
                raise sub.error("a tolerated fault has no safe state to time; drop "
                                "safe_within/react_within or tolerated")
        within = None
        if recover_raw is not None:
            sub = Where(where.source, f"{where.field}.recover", ln("recover"))
            _only(recover_raw or {}, RECOVER_KEYS, sub)
            within = _number(recover_raw or {}, "within", sub, default=1.0, positive=True)
        return cls(spec, expect, within)

    @property
    def duration(self) -> float:
        """Start, window and recovery time, s (0 for a bare injection)."""
        if self.expect is None and self.recover_within is None:
            return 0.0
        return self.spec.start + self._window() + (self.recover_within or 0.0)

    def _window(self) -> float:
        w = self.expect.window if self.expect is not None else None
        return w if w is not None else self.spec.duration + 0.2

    def check_names(self) -> tuple[str, ...]:
        """The checks a run of this step judges, in the order its result holds them.

        Returns
        -------
        tuple of str
            ``<fault name>.<quantity>`` for each quantity its ``expect`` and
            ``recover`` declare (see the module docstring); empty for a bare
            injection.
        """
        q: list[str] = []
        ex = self.expect
        if ex is not None:
            q += ["tripped"] if ex.tolerated else ["reaction_ms", "safe_state_ms"]
            q.append("peak_force_N")
            q += (["flag_ms"] if len(ex.fault_flag) == 1
                  else [f"{flag}_ms" for flag in ex.fault_flag])
            q.append("rejected_frames")
        if self.recover_within is not None:
            if not (ex is not None and ex.tolerated):
                q.append("active_before_reenable_ms")
            q.append("recovery_ms")
        return tuple(f"{self.spec.name}.{x}" for x in q)

    def reaction_end(self, t_step: float) -> float:
        """End of the fault's reaction window for the step started at ``t_step``.

        Parameters
        ----------
        t_step : float
            When the step started, s (run clock).

        Returns
        -------
        float
            The fault's start plus its window (``expect.window``, default the
            fault's duration + 0.2 s), s: until then the fault's safe state and
            its demand timeouts are expected, in the steps after a bare injection too.
        """
        return t_step + self.spec.start + self._window()

    # -- run ------------------------------------------------------------------------------
    def run(self, ctx: RunContext) -> StepResult | None:
        """Inject; with ``expect``/``recover`` run it and judge the reaction."""
        rig = ctx.rig
        t_step = rig.now
        spec = rig.inject_fault(replace(self.spec, start=t_step + self.spec.start))
        ctx.expect_safe = True
        if self.expect is None and self.recover_within is None:
            return None
        inj = rig.faults
        assert inj is not None
        sup = rig.loop.supervisor if rig.loop is not None else None
        drive = rig.drive
        rejected0 = (sup.e2e_failures if sup else 0) + (drive.rx_failures if drive else 0)
        t_f = spec.start
        t_w = t_f + self._window()
        ctx.advance(max(0.0, t_w - rig.now))
        ms: list[Measurement] = []
        name = spec.name
        t_react = self._reaction(ctx, t_f, t_w)

        def add(quantity: str, unit: str, value: float | None, limit: float | None,
                text: str, error: str | None = None) -> None:
            v = at_most(limit) if limit is not None else record_only()
            ms.append(Measurement(f"{name}.{quantity}", unit, v, value, text, step=name,
                                  window_s=(t_f, t_w), error=error).judged())

        ex = self.expect
        if ex is not None:
            force = _force_columns(rig.records(), t_f, t_w)
            if ex.tolerated:
                add("tripped", "1", 0.0 if t_react is None else 1.0, 0.0,
                    f"{spec.describe()}: tolerated, no safe state")
            else:
                err = None if t_react is not None else "no safe reaction in the window"
                add("reaction_ms", "ms", None if t_react is None else 1e3 * (t_react - t_f),
                    None if ex.react_within is None else 1e3 * ex.react_within,
                    f"{spec.describe()}: to the first safe reaction", err)
                t_safe = _settled(force, t_react, ex.settle_force)
                add("safe_state_ms", "ms", None if t_safe is None else 1e3 * (t_safe - t_f),
                    None if ex.safe_within is None else 1e3 * ex.safe_within,
                    f"to a safe state (|force| <= {ex.settle_force:g} N)",
                    None if t_safe is not None else "no settled safe state in the window")
            peak = float(np.max(np.abs(force[:, 1:]))) if force.shape[0] else None
            limit = ex.max_force if ex.max_force is not None else rig.params.actuator.peak_force
            add("peak_force_N", "N", peak, limit, "largest applied strut force from the fault on",
                None if peak is not None else "no samples")
            for flag in ex.fault_flag:
                t_flag = inj.observer.first_flag(flag, t_f, t_w)
                add("flag_ms" if len(ex.fault_flag) == 1 else f"{flag}_ms", "ms",
                    None if t_flag is None else 1e3 * (t_flag - t_f), 1e3 * (t_w - t_f),
                    f"{flag} set in DriveStatus",
                    None if t_flag is not None else f"{flag} not reported on CAN in the window")
            rejected = (sup.e2e_failures if sup else 0) + (drive.rx_failures if drive else 0)
            add("rejected_frames", "frames", float(rejected - rejected0), None,
                "frames the plant and the drive refused (E2E)")
        error = None
        if self.recover_within is not None:
            error = self._recover(ctx, spec, add, t_react)
        if not rig.safe and inj.observer.state_at(rig.now) == ACTIVE:
            ctx.expect_safe = False
        return StepResult(name, kind=self.kind, start_s=t_step, end_s=rig.now,
                          measurements=tuple(ms), error=error)

    @staticmethod
    def _reaction(ctx: RunContext, t0: float, t1: float) -> float | None:
        """First safe reaction in ``[t0, t1]``: plant safe state or DUT ramp-down/safe."""
        rig = ctx.rig
        times = []
        for ev in rig.health()["safety_events"]:
            if t0 - 1e-9 <= ev["time"] <= t1:
                times.append(ev["time"])
        rec = rig.records()
        sel = (rec[:, 0] >= t0 - 1e-9) & (rec[:, 0] <= t1) & (rec[:, 1] > 0)
        if sel.any():
            times.append(float(rec[sel, 0][0]))
        t_dut = rig.faults.observer.first_state(SAFE_STATES, t0, t1) if rig.faults else None
        if t_dut is not None:
            times.append(t_dut)
        return min(times) if times else None

    def _recover(self, ctx: RunContext, spec: FaultSpec, add: Any,
                 t_react: float | None) -> str | None:
        """Re-arm and re-enable after the fault; judge that the DUT waited for both.

        ``t_react``: the first safe reaction (plant or DUT), s, or None. Every path
        judges the checks :meth:`check_names` lists (an ERROR where one could not be
        taken), so pytest and JUnit get the same entries.
        """
        rig = ctx.rig
        loop = rig.loop
        assert loop is not None and rig.faults is not None
        obs = rig.faults.observer
        within = self.recover_within or 1.0
        judge_active = not (self.expect is not None and self.expect.tolerated)
        if rig.now < spec.end:
            ctx.advance(spec.end - rig.now, chunk=0.01)
        ctx.advance(0.03, chunk=0.01)  # frames a delay fault still holds arrive
        deadline = rig.now + within
        while rig.safe and not rig.rearm():
            if rig.now >= deadline:
                if judge_active:
                    add("active_before_reenable_ms", "ms", None, 0.0,
                        "DUT active after its reaction and before the re-enable",
                        "no re-enable: the re-arm was refused")
                add("recovery_ms", "ms", None, 1e3 * within, "re-arm and re-enable",
                    "re-arm refused: the demand stream stayed unhealthy")
                return None
            ctx.advance(0.01, chunk=0.01)
        # An explicit re-enable: a 0 -> 1 edge of RigEnable, two RigControl frames apart.
        loop.enable = False
        ctx.advance(0.02, chunk=0.01)
        t_edge = rig.now
        loop.enable = True
        t_active = None
        while rig.now < deadline:
            ctx.advance(0.005, chunk=0.005)
            if not rig.safe and obs.state_at(rig.now) == ACTIVE:
                t_active = obs.first_state((ACTIVE,), t_edge, rig.now)
                break
        # From the DUT's own reaction (the plant's may come first); a DUT that reported
        # none, from the plant's (its safe state told the DUT so: E-stop).
        t_dut = obs.first_state(SAFE_STATES, spec.start, t_edge)
        t_from = t_dut if t_dut is not None else t_react
        if judge_active:
            add("active_before_reenable_ms", "ms",
                None if t_from is None else _time_in_state(obs.states, ACTIVE, t_from,
                                                           t_edge) * 1e3, 0.0,
                "DUT active after its reaction and before the re-enable",
                None if t_from is not None else "no safe reaction to recover from")
        add("recovery_ms", "ms", None if t_active is None else 1e3 * (t_active - t_edge),
            1e3 * within, "re-enable edge to the DUT active again",
            None if t_active is not None else "the DUT did not become active again")
        return None


def _force_columns(records: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """``[t, force_FL..RR]`` rows over ``t0 <= t <= t1``."""
    idx = [0, *(RECORD_FIELDS.index(f"force_{c}") for c in ("FL", "FR", "RL", "RR"))]
    t = records[:, 0]
    return records[(t >= t0 - 1e-9) & (t <= t1 + 1e-9)][:, idx]


def _settled(force: np.ndarray, t_react: float | None, threshold: float) -> float | None:
    """First time at or after ``t_react`` from which every force stays within ``threshold``."""
    if t_react is None or force.shape[0] == 0:
        return None
    after = force[force[:, 0] >= t_react - 1e-9]
    if after.shape[0] == 0:
        return None
    over = np.nonzero(np.max(np.abs(after[:, 1:]), axis=1) > threshold)[0]
    if over.size == 0:
        return float(after[0, 0])
    last = over[-1]
    if last + 1 >= after.shape[0]:
        return None
    return float(after[last + 1, 0])


def _time_in_state(states: list[tuple[float, int]], state: int, t0: float, t1: float) -> float:
    """Seconds the DUT spent in ``state`` within ``[t0, t1]``."""
    total = 0.0
    for i, (ts, s) in enumerate(states):
        te = states[i + 1][0] if i + 1 < len(states) else math.inf
        if s == state:
            total += max(0.0, min(te, t1) - max(ts, t0))
    return total


STEPS[FaultStep.kind] = FaultStep

__all__ = ["Expect", "FaultStep"]
