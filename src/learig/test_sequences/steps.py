"""Sequence steps: one class per kind, registered by name.

A step in a sequence file is a one-key mapping, ``{kind: parameters}``::

    steps:
      - mode: passive
      - settle: 2.0
      - measure: {name: passive, duration: 20, checks: [...]}

:data:`STEPS` maps each kind to its class; an unknown kind is an error that
lists the known ones. Each class parses its parameters (errors name the file,
line and field), estimates its duration and runs against the rig API. The
fault-injection steps add themselves to the same registry.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from learig import numerics as nm
from learig.errors import LearigError, SequenceError
from learig.logs.results import StepResult
from learig.plant_rt.physics import road as road_mod
from learig.rig.api import Rig
from learig.test_sequences.checks import Check, parse_check, window_columns


def _no_progress(dt: float) -> None:
    """Progress sink that shows nothing."""


@dataclass
class RunContext:
    """What the steps of one run share.

    Attributes
    ----------
    rig : Rig
        The running rig.
    values : dict
        Value of every measurement taken so far, by name (for ratios and references).
    results : list of StepResult
        Step results so far.
    base_dir : Path
        Folder of the sequence file (relative paths in it resolve here).
    expect_safe : bool
        A step asked for the safe state (E-stop, a fault): it is not a rig fault.
    progress : callable
        Called with the simulated time advanced, s.
    """

    rig: Rig
    values: dict[str, float | None] = field(default_factory=dict)
    results: list[StepResult] = field(default_factory=list)
    base_dir: Path = Path(".")
    expect_safe: bool = False
    progress: Callable[[float], None] = field(default_factory=lambda: _no_progress)

    def advance(self, seconds: float, chunk: float = 0.5) -> None:
        """Run the rig for ``seconds``, reporting progress every ``chunk`` s."""
        left = seconds
        while left > 1e-9:
            dt = min(chunk, left)
            self.rig.advance(dt)
            self.progress(dt)
            left -= dt
            if self.rig.safe and not self.expect_safe:
                raise RigFaultError(self.rig.health()["safety_events"])


class RigFaultError(LearigError):
    """The rig went to its safe state without a step asking for it."""

    def __init__(self, events: Sequence[Mapping[str, Any]]) -> None:
        self.events = list(events)
        text = "; ".join(f"{e['kind']} at {e['time']:.3f} s ({e['detail']})" for e in events)
        super().__init__(f"rig went to its safe state: {text or 'unknown reason'}")


@dataclass
class Where:
    """Where a step's parameters are in the file, for error messages."""

    source: str
    field: str
    line: int

    def error(self, reason: str, key: str = "", line: int | None = None) -> SequenceError:
        """A :class:`SequenceError` at this place (``key`` under it)."""
        return SequenceError(self.source, f"{self.field}.{key}" if key else self.field, reason,
                             line or self.line)


def _number(params: Any, key: str, where: Where, *, default: float | None = None,
            minimum: float | None = None, positive: bool = False) -> float:
    if not isinstance(params, Mapping):
        raise where.error("parameters must be a mapping")
    if key not in params:
        if default is None:
            raise where.error("missing", key)
        return default
    v = params[key]
    line = params.line_of(key) if hasattr(params, "line_of") else where.line
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise where.error(f"not a number: {v!r}", key, line)
    if positive and v <= 0:
        raise where.error(f"must be positive, got {v}", key, line)
    if minimum is not None and v < minimum:
        raise where.error(f"must be >= {minimum}, got {v}", key, line)
    return float(v)


def _scalar(params: Any, where: Where, ok: Callable[[float], bool], expect: str) -> float:
    """A step whose parameter is one number: check it, or say what was expected."""
    if isinstance(params, bool) or not isinstance(params, int | float) \
            or not math.isfinite(params) or not ok(float(params)):
        raise where.error(f"must be {expect}, got {params!r}")
    return float(params)


def _only(params: Any, allowed: set[str], where: Where) -> None:
    if not isinstance(params, Mapping):
        raise where.error("parameters must be a mapping")
    extra = sorted(set(params) - allowed)
    if extra:
        line = params.line_of(extra[0]) if hasattr(params, "line_of") else where.line
        raise where.error(f"unknown parameter; known: {sorted(allowed)}", extra[0], line)


class Step:
    """Base class of the steps."""

    kind: ClassVar[str] = ""
    #: Short description for listings.
    label: str = ""

    @classmethod
    def parse(cls, params: Any, where: Where, base_dir: Path) -> Step:
        """Build the step from its parameters."""
        raise NotImplementedError

    @property
    def duration(self) -> float:
        """Simulated time the step takes, s."""
        return 0.0

    def run(self, ctx: RunContext) -> StepResult | None:
        """Run the step; a measuring step returns its result."""
        raise NotImplementedError


@dataclass
class ModeStep(Step):
    """``mode: passive | active | off``: the struts and what the drive is asked to do."""

    mode: str
    kind: ClassVar[str] = "mode"

    @classmethod
    def parse(cls, params: Any, where: Where, base_dir: Path) -> ModeStep:
        """``params`` is the mode name."""
        if params not in ("passive", "active", "off"):
            raise where.error(f"{params!r}: expected passive, active or off")
        return cls(params)

    def run(self, ctx: RunContext) -> None:
        """Switch the mode."""
        ctx.rig.set_mode(self.mode)


@dataclass
class SpeedStep(Step):
    """``speed: 22.0``: forward speed to hold, m/s."""

    speed: float
    kind: ClassVar[str] = "speed"

    @classmethod
    def parse(cls, params: Any, where: Where, base_dir: Path) -> SpeedStep:
        """``params`` is the speed, m/s."""
        return cls(_scalar(params, where, lambda v: v >= 0, "a number >= 0 m/s"))

    def run(self, ctx: RunContext) -> None:
        """Set the speed."""
        ctx.rig.set_speed(self.speed)


@dataclass
class RollCancellationStep(Step):
    """``roll_cancellation: 50``: the share of roll the drive cancels, percent."""

    percent: float
    kind: ClassVar[str] = "roll_cancellation"

    @classmethod
    def parse(cls, params: Any, where: Where, base_dir: Path) -> RollCancellationStep:
        """``params`` is 0..100."""
        return cls(_scalar(params, where, lambda v: 0 <= v <= 100, "a number from 0 to 100 %"))

    def run(self, ctx: RunContext) -> None:
        """Send the cancellation to the drive."""
        ctx.rig.set_roll_cancellation(self.percent)


@dataclass
class SettleStep(Step):
    """``settle: 2.0``: run for a while without measuring, s."""

    seconds: float
    kind: ClassVar[str] = "settle"

    @classmethod
    def parse(cls, params: Any, where: Where, base_dir: Path) -> SettleStep:
        """``params`` is the time, s."""
        return cls(_scalar(params, where, lambda v: v > 0, "a positive number of s"))

    @property
    def duration(self) -> float:
        """The settle time, s."""
        return self.seconds

    def run(self, ctx: RunContext) -> None:
        """Advance."""
        ctx.advance(self.seconds)


@dataclass
class WaitUntilStep(Step):
    """``wait_until: {signal, above | below, timeout}``: run until a condition holds.

    The step errs when ``timeout`` (s) passes first.
    """

    signal: str
    above: float | None
    below: float | None
    timeout: float
    kind: ClassVar[str] = "wait_until"

    @classmethod
    def parse(cls, params: Any, where: Where, base_dir: Path) -> WaitUntilStep:
        """Parse signal, above/below and timeout."""
        from learig.test_sequences.checks import known_signals

        _only(params, {"signal", "above", "below", "timeout"}, where)
        sig = params.get("signal")
        if sig not in known_signals():
            raise where.error(f"unknown signal {sig!r}", "signal")
        if ("above" in params) == ("below" in params):
            raise where.error("give exactly one of above, below")
        above = _number(params, "above", where) if "above" in params else None
        below = _number(params, "below", where) if "below" in params else None
        return cls(sig, above, below, _number(params, "timeout", where, positive=True))

    @property
    def duration(self) -> float:
        """At most the timeout, s."""
        return self.timeout

    def run(self, ctx: RunContext) -> StepResult | None:
        """Advance in 10 ms steps until the condition holds."""
        t0 = ctx.rig.now
        while ctx.rig.now - t0 < self.timeout:
            ctx.advance(0.01, chunk=0.01)
            v = window_columns(ctx.rig.records()[-1:], -math.inf, math.inf, [self.signal])
            x = float(v[self.signal][-1])
            if (self.above is not None and x > self.above) or \
                    (self.below is not None and x < self.below):
                return None
        cond = f"> {self.above}" if self.above is not None else f"< {self.below}"
        return StepResult(f"wait_until_{self.signal}", kind=self.kind, start_s=t0,
                          end_s=ctx.rig.now,
                          error=f"{self.signal} {cond} not reached in {self.timeout} s")


@dataclass
class MeasureStep(Step):
    """``measure: {name, duration, checks}``: run and judge the declared checks."""

    name: str
    seconds: float
    checks: tuple[Check, ...]
    kind: ClassVar[str] = "measure"

    @classmethod
    def parse(cls, params: Any, where: Where, base_dir: Path) -> MeasureStep:
        """Parse the window and its checks."""
        _only(params, {"name", "duration", "checks"}, where)
        name = params.get("name")
        if not isinstance(name, str) or not name:
            raise where.error("a measure step needs a name", "name")
        raw = params.get("checks", [])
        if not isinstance(raw, list):
            raise where.error("checks must be a list", "checks")
        lines = getattr(raw, "item_lines", [where.line] * len(raw))
        checks = tuple(parse_check(c, f"{where.field}.checks[{i}]", where.source, lines[i])
                       for i, c in enumerate(raw))
        return cls(name, _number(params, "duration", where, positive=True), checks)

    @property
    def duration(self) -> float:
        """The window, s."""
        return self.seconds

    def run(self, ctx: RunContext) -> StepResult:
        """Advance over the window, then measure and judge."""
        t0 = ctx.rig.now
        ctx.advance(self.seconds)
        t1 = ctx.rig.now
        records = ctx.rig.records()
        names = sorted({s for c in self.checks for s in c.signals})
        cols = window_columns(records, t0, t1, names)
        fs = 1.0 / ctx.rig.config.dt
        ms = []
        for c in self.checks:
            value, error, validator = c.measure(cols, fs, ctx.values)
            ctx.values[c.name] = value
            ms.append(c.measurement(value, error, validator, self.name, (t0, t1)))
        return StepResult(self.name, kind=self.kind, start_s=t0, end_s=t1,
                          measurements=tuple(ms))


def _profile(kind: str, params: Mapping[str, Any], where: Where, ctx_speed: float,
             base_dir: Path) -> road_mod.RoadProfile:
    if kind == "iso":
        return road_mod.synthesize(str(params.get("class", "B")),
                                   _number(params, "length", where, default=2000.0,
                                           positive=True),
                                   int(_number(params, "seed", where, default=1.0)))
    raise where.error(f"unknown road kind {kind!r}")


@dataclass
class RoadStep(Step):
    """``road: {class, length, seed}`` (ISO 8608), ``{csv: FILE}`` or ``{restart: true}``.

    ``restart`` drives the same road again from its start (so two phases see
    the same input).
    """

    profile: road_mod.RoadProfile | None
    kind: ClassVar[str] = "road"

    @classmethod
    def parse(cls, params: Any, where: Where, base_dir: Path) -> RoadStep:
        """Build the profile now, so a bad CSV fails before anything runs."""
        _only(params, {"class", "length", "seed", "csv", "restart"}, where)
        if params.get("restart"):
            return cls(None)
        if "csv" in params:
            from learig.plant_rt.road_io import read_csv

            path = Path(str(params["csv"]))
            path = path if path.is_absolute() else base_dir / path
            return cls(read_csv(path))
        cls_name = str(params.get("class", "B"))
        try:
            road_mod.iso8608_gd_n0(cls_name)
        except LearigError as err:
            raise where.error(str(err), "class") from None
        return cls(_profile("iso", params, where, 0.0, base_dir))

    def run(self, ctx: RunContext) -> None:
        """Drive onto the road."""
        ctx.rig.set_road(self.profile if self.profile is not None else ctx.rig.profile)


def _bump_profile(height: float, length: float, at: float, side: str,
                  dx: float = 0.02) -> road_mod.RoadProfile:
    """A flat road with one cosine bump (or pothole, negative height)."""
    s = np.arange(0.0, at + length + 50.0, dx)
    z = np.zeros_like(s)
    on = (s >= at) & (s <= at + length)
    z[on] = 0.5 * height * (1.0 - nm.cos_array(2 * np.pi * (s[on] - at) / length))
    left = z if side in ("left", "both") else np.zeros_like(z)
    right = z if side in ("right", "both") else np.zeros_like(z)
    kind = "bump" if height >= 0 else "pothole"
    return road_mod.RoadProfile(dx=dx, left=left, right=right,
                                description=f"{kind} {abs(height) * 1e3:.0f} mm x {length} m "
                                f"at {at} m ({side})")


@dataclass
class BumpStep(Step):
    """``bump: {height, length, at, side}``: a cosine bump ahead (m; side left/right/both)."""

    profile: road_mod.RoadProfile
    kind: ClassVar[str] = "bump"
    sign: ClassVar[float] = 1.0

    @classmethod
    def parse(cls, params: Any, where: Where, base_dir: Path) -> BumpStep:
        """Parse the bump."""
        _only(params, {"height", "depth", "length", "at", "side"}, where)
        key = "height" if cls.sign > 0 else "depth"
        h = _number(params, key, where, positive=True)
        side = params.get("side", "both")
        if side not in ("left", "right", "both"):
            raise where.error(f"{side!r}: expected left, right or both", "side")
        return cls(_bump_profile(cls.sign * h, _number(params, "length", where, positive=True),
                                 _number(params, "at", where, default=10.0, minimum=0.0), side))

    def run(self, ctx: RunContext) -> None:
        """Drive onto the bump road."""
        ctx.rig.set_road(self.profile)


class PotholeStep(BumpStep):
    """``pothole: {depth, length, at, side}``: a cosine dip ahead."""

    kind: ClassVar[str] = "pothole"
    sign: ClassVar[float] = -1.0


@dataclass
class SineSweepStep(Step):
    """``sine_sweep: {f_start, f_end, duration, amplitude}``: a road-input chirp (Hz, s, m).

    The road's elevation is a linear sine sweep in time at the speed the rig
    holds when the step starts (transmissibility); the step runs it to its end.
    """

    f_start: float
    f_end: float
    seconds: float
    amplitude: float
    kind: ClassVar[str] = "sine_sweep"

    @classmethod
    def parse(cls, params: Any, where: Where, base_dir: Path) -> SineSweepStep:
        """Parse the sweep."""
        _only(params, {"f_start", "f_end", "duration", "amplitude"}, where)
        return cls(_number(params, "f_start", where, positive=True),
                   _number(params, "f_end", where, positive=True),
                   _number(params, "duration", where, positive=True),
                   _number(params, "amplitude", where, positive=True))

    def profile(self, speed: float) -> road_mod.RoadProfile:
        """The sweep as a road at ``speed`` (m/s)."""
        if speed <= 0:
            raise SequenceError("sequence", "sine_sweep", "needs a forward speed > 0")
        dx = min(0.02, speed / (40.0 * self.f_end))
        s = np.arange(0.0, speed * (self.seconds + 2.0), dx)
        t = np.minimum(s / speed, self.seconds)
        phase = 2 * np.pi * (self.f_start * t + 0.5 * (self.f_end - self.f_start) * t**2
                             / self.seconds)
        z = self.amplitude * nm.sin_array(phase) * (s / speed <= self.seconds)
        return road_mod.RoadProfile(dx=dx, left=z, right=z.copy(),
                                    description=f"sine sweep {self.f_start}-{self.f_end} Hz, "
                                    f"{self.amplitude * 1e3:.1f} mm")

    def run(self, ctx: RunContext) -> None:
        """Drive the sweep road."""
        ctx.rig.set_road(self.profile(ctx.rig.config.speed))


@dataclass
class ManoeuvreStep(Step):
    """A full-vehicle manoeuvre: ``step_steer``, ``constant_radius``, ``sine_steer``.

    Angles are given in degrees in the file (``steer_deg``, ``amplitude_deg``).
    The manoeuvre starts now; later steps (``measure``) run while it goes on.
    """

    name: str
    kwargs: dict[str, float]
    kind: ClassVar[str] = ""
    #: file key -> (manoeuvre keyword, scale)
    keys: ClassVar[dict[str, tuple[str, float]]] = {}
    required: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def parse(cls, params: Any, where: Where, base_dir: Path) -> ManoeuvreStep:
        """Parse the manoeuvre's parameters."""
        _only(params, set(cls.keys), where)
        for r in cls.required:
            if r not in params:
                raise where.error("missing", r)
        kw = {cls.keys[k][0]: _number(params, k, where) * cls.keys[k][1] for k in params}
        return cls(cls.kind, kw)

    def run(self, ctx: RunContext) -> None:
        """Start the manoeuvre."""
        ctx.rig.set_manoeuvre(self.name, **self.kwargs)


class StepSteerStep(ManoeuvreStep):
    """``step_steer: {speed, steer_deg, ramp_time, start}``: ISO 7401 step steer."""

    kind: ClassVar[str] = "step_steer"
    keys: ClassVar[dict[str, tuple[str, float]]] = {
        "speed": ("speed", 1.0), "steer_deg": ("steer", math.pi / 180), "ramp_time":
        ("ramp_time", 1.0), "start": ("start", 1.0), "duration": ("duration", 1.0)}
    required: ClassVar[tuple[str, ...]] = ("speed", "steer_deg")


class ConstantRadiusStep(ManoeuvreStep):
    """``constant_radius: {radius, speed, acceleration}``: a steady circle (m, m/s, m/s^2)."""

    kind: ClassVar[str] = "constant_radius"
    keys: ClassVar[dict[str, tuple[str, float]]] = {
        "radius": ("radius", 1.0), "speed": ("speed", 1.0),
        "acceleration": ("acceleration", 1.0), "duration": ("duration", 1.0)}
    required: ClassVar[tuple[str, ...]] = ("radius", "speed")


class SineSteerStep(ManoeuvreStep):
    """``sine_steer: {speed, amplitude_deg, frequency, cycles, start}``."""

    kind: ClassVar[str] = "sine_steer"
    keys: ClassVar[dict[str, tuple[str, float]]] = {
        "speed": ("speed", 1.0), "amplitude_deg": ("amplitude", math.pi / 180),
        "frequency": ("frequency", 1.0), "cycles": ("cycles", 1.0), "start": ("start", 1.0)}
    required: ClassVar[tuple[str, ...]] = ("speed", "amplitude_deg", "frequency")


@dataclass
class DriveStep(Step):
    """``drive: {csv: FILE}`` (time, steering, wheel speeds) or ``{synthetic: {...}}``.

    ``synthetic`` takes ``seed``, ``duration`` (s), ``mean_speed`` (m/s) and
    ``lateral_accel`` (m/s^2, what the driver accepts in corners).

    A logged drive like the paper's, or the synthetic B-road drive (corners
    at a mean speed of 22 m/s). The drive starts now; ``measure`` steps run on it.
    """

    manoeuvre: object
    seconds: float
    kind: ClassVar[str] = "drive"

    @classmethod
    def parse(cls, params: Any, where: Where, base_dir: Path) -> DriveStep:
        """Load the drive now, so a bad CSV fails before anything runs."""
        _only(params, {"csv", "synthetic"}, where)
        if ("csv" in params) == ("synthetic" in params):
            raise where.error("give exactly one of csv, synthetic")
        if "csv" in params:
            from learig.plant_rt.manoeuvre_io import load_drive_csv

            path = Path(str(params["csv"]))
            m = load_drive_csv(path if path.is_absolute() else base_dir / path)
            return cls(m, float(m.duration))
        from learig.plant_rt.physics.manoeuvres import synthetic_b_road_drive

        syn = params["synthetic"] or {}
        sub = Where(where.source, f"{where.field}.synthetic", where.line)
        _only(syn, {"seed", "duration", "mean_speed", "lateral_accel"}, sub)
        m = synthetic_b_road_drive(_number(syn, "duration", sub, default=60.0, positive=True),
                                   _number(syn, "mean_speed", sub, default=22.0, positive=True),
                                   int(_number(syn, "seed", sub, default=1.0)),
                                   lateral_accel=_number(syn, "lateral_accel", sub, default=4.0,
                                                         positive=True))
        return cls(m, float(m.duration))

    @property
    def duration(self) -> float:
        """0: measure steps after it take the time."""
        return 0.0

    def run(self, ctx: RunContext) -> None:
        """Start the drive."""
        ctx.rig.set_manoeuvre(self.manoeuvre)


@dataclass
class EstopStep(Step):
    """``estop: {}``: press the E-stop (the safe state is then expected)."""

    kind: ClassVar[str] = "estop"

    @classmethod
    def parse(cls, params: Any, where: Where, base_dir: Path) -> EstopStep:
        """No parameters."""
        if params not in (None, {}):
            raise where.error("takes no parameters")
        return cls()

    def run(self, ctx: RunContext) -> None:
        """E-stop."""
        ctx.expect_safe = True
        ctx.rig.estop()


@dataclass
class RearmStep(Step):
    """``rearm: {}``: leave the safe state (errs when the rig refuses)."""

    kind: ClassVar[str] = "rearm"

    @classmethod
    def parse(cls, params: Any, where: Where, base_dir: Path) -> RearmStep:
        """No parameters."""
        if params not in (None, {}):
            raise where.error("takes no parameters")
        return cls()

    def run(self, ctx: RunContext) -> StepResult | None:
        """Re-arm."""
        if not ctx.rig.rearm():
            return StepResult("rearm", kind=self.kind, start_s=ctx.rig.now, end_s=ctx.rig.now,
                              error="re-arm refused: the demand stream is not healthy")
        ctx.expect_safe = False
        return None


#: Step kind -> class. Fault steps register here too.
STEPS: dict[str, type[Step]] = {
    cls.kind: cls for cls in (
        ModeStep, SpeedStep, RollCancellationStep, SettleStep, WaitUntilStep, MeasureStep,
        RoadStep, BumpStep, PotholeStep, SineSweepStep, StepSteerStep, ConstantRadiusStep,
        SineSteerStep, DriveStep, EstopStep, RearmStep)
}


# The fault-injection step registers itself into STEPS (it builds on the classes above).
from learig.test_sequences import faults as _faults  # noqa: E402, F401


def parse_step(item: Any, index: int, source: str, line: int, base_dir: Path) -> Step:
    """One step from its ``{kind: params}`` mapping.

    Raises
    ------
    SequenceError
        For a malformed item or an unknown kind (the message lists the known ones).
    """
    field_name = f"steps[{index}]"
    if not isinstance(item, Mapping) or len(item) != 1:
        raise SequenceError(source, field_name, "a step is a mapping with one key, its kind "
                            "(e.g. `- settle: 2.0`)", line)
    (kind, params), = item.items()
    cls = STEPS.get(kind)
    if cls is None:
        raise SequenceError(source, f"{field_name}.{kind}",
                            f"unknown step kind; known: {', '.join(sorted(STEPS))}", line)
    return cls.parse(params, Where(source, f"{field_name}.{kind}", line), base_dir)
