"""The result record: measurements, step results and the run result with its verdict.

Modelled on OpenHTF: a check is *declared* as data (name, unit, a
:class:`Validator`) and judged by one pure function, :func:`judge`. The
evidence writer, the HTML report, ``summary.json`` and JUnit all consume the
same :class:`RunResult`; none of them holds verdict logic of its own.

Outcomes of one measurement: ``PASS``, ``MARGINAL`` (inside the limits but
outside the marginal band; still a pass), ``FAIL`` and ``ERROR`` (not measured,
or the measurement raised). Verdicts of a run: ``PASS``, ``FAIL``, ``ERROR``
and ``INCOMPLETE``, in this order of precedence::

    ERROR       any measurement ERROR, a run-level error, or broken rig health
    INCOMPLETE  the run did not finish (aborted, or its evidence file is truncated)
    FAIL        any measurement FAIL
    PASS        everything else (MARGINAL counts as a pass)

ERROR is never PASS, and a run whose rig health broke its timing contract is an
ERROR: the rig, not the DUT, is at fault, so the DUT cannot be judged.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from enum import StrEnum
from typing import Any

from learig.errors import EvidenceError


class Outcome(StrEnum):
    """Outcome of one measurement (or of one step: the worst of its measurements)."""

    PASS = "PASS"
    MARGINAL = "MARGINAL"
    FAIL = "FAIL"
    ERROR = "ERROR"


class Verdict(StrEnum):
    """Overall verdict of a run."""

    PASS = "PASS"
    FAIL = "FAIL"
    ERROR = "ERROR"
    INCOMPLETE = "INCOMPLETE"


#: Exit status of ``learig run`` and ``learig report`` per verdict.
EXIT_STATUS: dict[Verdict, int] = {
    Verdict.PASS: 0, Verdict.FAIL: 1, Verdict.ERROR: 2, Verdict.INCOMPLETE: 2,
}

_SEVERITY = {Outcome.PASS: 0, Outcome.MARGINAL: 1, Outcome.FAIL: 2, Outcome.ERROR: 3}

#: Validator kinds and the parameters each one needs.
VALIDATOR_KINDS: dict[str, tuple[str, ...]] = {
    "in_range": ("low", "high"),
    "at_most": ("high",),
    "at_least": ("low",),
    "within_pct_of_reference": ("reference", "pct"),
    "record_only": (),
}


@dataclass(frozen=True)
class Validator:
    """The limits of a measurement, as data (serializable, judged by :func:`judge`).

    Attributes
    ----------
    kind : str
        One of :data:`VALIDATOR_KINDS`.
    low, high : float or None
        Limits, in the measurement's unit (inclusive).
    reference : float or None
        Reference value (e.g. from a passive run) for ``within_pct_of_reference``.
    pct : float or None
        Allowed deviation from ``reference``, percent of ``|reference|``.
    marginal_low, marginal_high : float or None
        The marginal band: a value inside the limits but below ``marginal_low``
        or above ``marginal_high`` is ``MARGINAL``.
    marginal_pct : float or None
        For ``within_pct_of_reference``: deviations beyond this percentage
        (but within ``pct``) are ``MARGINAL``.
    """

    kind: str
    low: float | None = None
    high: float | None = None
    reference: float | None = None
    pct: float | None = None
    marginal_low: float | None = None
    marginal_high: float | None = None
    marginal_pct: float | None = None

    def __post_init__(self) -> None:
        need = VALIDATOR_KINDS.get(self.kind)
        if need is None:
            raise ValueError(f"validator kind {self.kind!r} is not one of "
                             f"{sorted(VALIDATOR_KINDS)}")
        missing = [p for p in need if getattr(self, p) is None]
        if missing:
            raise ValueError(f"validator {self.kind!r} needs {', '.join(missing)}")

    def bounds(self) -> tuple[float, float]:
        """The pass band ``(low, high)``; unbounded sides are ``-inf``/``+inf``."""
        if self.kind == "within_pct_of_reference":
            assert self.reference is not None and self.pct is not None
            d = abs(self.reference) * self.pct / 100.0
            return self.reference - d, self.reference + d
        lo = -math.inf if self.low is None else float(self.low)
        hi = math.inf if self.high is None else float(self.high)
        return lo, hi

    def marginal_bounds(self) -> tuple[float, float]:
        """The inner (non-marginal) band ``(low, high)``; equal to :meth:`bounds` if none."""
        lo, hi = self.bounds()
        if self.kind == "within_pct_of_reference" and self.marginal_pct is not None:
            assert self.reference is not None
            d = abs(self.reference) * self.marginal_pct / 100.0
            return self.reference - d, self.reference + d
        return (lo if self.marginal_low is None else float(self.marginal_low),
                hi if self.marginal_high is None else float(self.marginal_high))

    def describe(self, unit: str = "") -> str:
        """The limits in words, e.g. ``"0.5 <= x <= 0.7 m/s^2 (marginal above 0.65)"``."""
        u = f" {unit}" if unit else ""
        if self.kind == "record_only":
            return "recorded, not judged"
        if self.kind == "within_pct_of_reference":
            text = f"within {self.pct:g} % of {self.reference:.6g}{u}"
            if self.marginal_pct is not None:
                text += f" (marginal beyond {self.marginal_pct:g} %)"
            return text
        if self.kind == "in_range":
            text = f"{self.low:.6g} <= x <= {self.high:.6g}{u}"
        elif self.kind == "at_most":
            text = f"x <= {self.high:.6g}{u}"
        else:
            text = f"x >= {self.low:.6g}{u}"
        bands = []
        if self.marginal_low is not None:
            bands.append(f"below {self.marginal_low:.6g}")
        if self.marginal_high is not None:
            bands.append(f"above {self.marginal_high:.6g}")
        return text + (f" (marginal {' and '.join(bands)})" if bands else "")

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form: the kind and the parameters that are set."""
        return {k: v for k, v in asdict(self).items() if v is not None}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Validator:
        """Inverse of :meth:`as_dict`."""
        return cls(**dict(data))


def in_range(low: float, high: float, *, marginal_low: float | None = None,
             marginal_high: float | None = None) -> Validator:
    """``low <= x <= high``, optionally with a marginal band inside."""
    return Validator("in_range", low=low, high=high, marginal_low=marginal_low,
                     marginal_high=marginal_high)


def at_most(high: float, *, marginal: float | None = None) -> Validator:
    """``x <= high``; values above ``marginal`` (but within ``high``) are MARGINAL."""
    return Validator("at_most", high=high, marginal_high=marginal)


def at_least(low: float, *, marginal: float | None = None) -> Validator:
    """``x >= low``; values below ``marginal`` (but above ``low``) are MARGINAL."""
    return Validator("at_least", low=low, marginal_low=marginal)


def within_pct(reference: float, pct: float, *, marginal_pct: float | None = None) -> Validator:
    """``|x - reference| <= pct % of |reference|``, optionally with a marginal band."""
    return Validator("within_pct_of_reference", reference=reference, pct=pct,
                     marginal_pct=marginal_pct)


def record_only() -> Validator:
    """No limits: the value is recorded and always passes."""
    return Validator("record_only")


def judge(validator: Validator, value: float | None, error: str | None = None) -> Outcome:
    """The outcome of ``value`` against ``validator``: the only verdict logic for a value.

    Parameters
    ----------
    validator : Validator
        The declared limits.
    value : float or None
        The measured value, in the validator's unit; ``None`` or NaN means
        "not measured".
    error : str or None
        Why the measurement could not be taken, if it could not.

    Returns
    -------
    Outcome
        ``ERROR`` if there is an error or no finite value, ``FAIL`` outside the
        limits, ``MARGINAL`` outside the marginal band, else ``PASS``.
    """
    if error is not None or value is None or not math.isfinite(value):
        return Outcome.ERROR
    if validator.kind == "record_only":
        return Outcome.PASS
    lo, hi = validator.bounds()
    if not lo <= value <= hi:
        return Outcome.FAIL
    mlo, mhi = validator.marginal_bounds()
    return Outcome.PASS if mlo <= value <= mhi else Outcome.MARGINAL


def worst(outcomes: Iterable[Outcome]) -> Outcome:
    """The most severe of ``outcomes`` (``PASS`` for none)."""
    return max(outcomes, key=_SEVERITY.__getitem__, default=Outcome.PASS)


@dataclass(frozen=True)
class Measurement:
    """One declared, measured and judged quantity.

    Attributes
    ----------
    name : str
        Stable name, e.g. ``body_accel_rms_ratio``.
    unit : str
        Unit of ``value`` (``"1"`` for a ratio).
    validator : Validator
        The declared limits.
    value : float or None
        The measured value; ``None`` until measured.
    description : str
        What it means, for the report.
    step : str
        Name of the step that took it.
    window_s : tuple of float or None
        Measurement window ``(start, end)``, seconds of run time.
    error : str or None
        Why it could not be measured, if so.
    on_fail : Outcome
        The outcome a failed judgement turns into: ``FAIL`` for the DUT,
        ``ERROR`` for rig-health checks (the rig is at fault).
    outcome : Outcome or None
        The judged outcome, set by :meth:`judged`.
    """

    name: str
    unit: str
    validator: Validator
    value: float | None = None
    description: str = ""
    step: str = ""
    window_s: tuple[float, float] | None = None
    error: str | None = None
    on_fail: Outcome = Outcome.FAIL
    outcome: Outcome | None = None

    def judged(self) -> Measurement:
        """A copy with :attr:`outcome` set by :func:`judge` (and :attr:`on_fail`)."""
        out = judge(self.validator, self.value, self.error)
        if out is Outcome.FAIL:
            out = self.on_fail
        return replace(self, outcome=out)

    def with_value(self, value: float | None, error: str | None = None) -> Measurement:
        """A judged copy holding ``value`` (or ``error``)."""
        v = None if value is None else float(value)
        return replace(self, value=v, error=error).judged()

    @property
    def limits(self) -> str:
        """The limits in words (see :meth:`Validator.describe`)."""
        return self.validator.describe(self.unit)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form (the ``/run/measurements`` message)."""
        v = self.value
        return {
            "name": self.name, "unit": self.unit, "step": self.step,
            "value": v if v is None or math.isfinite(v) else None,
            "validator": self.validator.as_dict(), "limits": self.limits,
            "description": self.description,
            "window_s": list(self.window_s) if self.window_s else None,
            "error": self.error, "on_fail": str(self.on_fail),
            "outcome": str(self.outcome) if self.outcome else None,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Measurement:
        """Inverse of :meth:`as_dict`; the outcome is judged anew, not copied."""
        w = data.get("window_s")
        return cls(
            name=data["name"], unit=data.get("unit", ""),
            validator=Validator.from_dict(data["validator"]), value=data.get("value"),
            description=data.get("description", ""), step=data.get("step", ""),
            window_s=(float(w[0]), float(w[1])) if w else None, error=data.get("error"),
            on_fail=Outcome(data.get("on_fail", "FAIL")),
        ).judged()


@dataclass(frozen=True)
class StepResult:
    """The result of one sequence step.

    Attributes
    ----------
    name : str
        Step name (unique in the sequence).
    kind : str
        Step type, e.g. ``ride``, ``step_steer``.
    start_s, end_s : float
        Start and end, seconds of run time.
    measurements : tuple of Measurement
        The step's judged measurements.
    error : str or None
        Why the step could not run to its end, if so.
    """

    name: str
    kind: str = ""
    start_s: float = 0.0
    end_s: float = 0.0
    measurements: tuple[Measurement, ...] = ()
    error: str | None = None

    @property
    def outcome(self) -> Outcome:
        """The worst measurement outcome; ``ERROR`` if the step itself erred."""
        if self.error is not None:
            return Outcome.ERROR
        return worst(_judged(m).outcome for m in self.measurements)  # type: ignore[misc]

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"name": self.name, "kind": self.kind, "start_s": self.start_s,
                "end_s": self.end_s, "error": self.error, "outcome": str(self.outcome),
                "measurements": [m.as_dict() for m in self.measurements]}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> StepResult:
        """Inverse of :meth:`as_dict`."""
        return cls(name=data["name"], kind=data.get("kind", ""),
                   start_s=float(data.get("start_s", 0.0)), end_s=float(data.get("end_s", 0.0)),
                   measurements=tuple(Measurement.from_dict(m)
                                      for m in data.get("measurements", ())),
                   error=data.get("error"))


@dataclass(frozen=True)
class RigHealth:
    """The rig's timing contract and how the run kept it.

    Attributes
    ----------
    cycles : int
        Plant cycles run.
    overruns : int
        Cycles that missed their deadline.
    overrun_budget : int
        Overruns the contract allows.
    dropped_samples : int
        Plant-cycle or evidence samples lost (the contract allows none).
    unexpected_can_timeouts : int
        CAN receive timeouts that no fault step asked for (the contract allows none).
    max_wake_latency_us, max_compute_us : float or None
        Worst wake-up latency and cycle compute time, microseconds (real-time clock).
    clock : str
        ``virtual`` or ``realtime``.
    """

    cycles: int = 0
    overruns: int = 0
    overrun_budget: int = 0
    dropped_samples: int = 0
    unexpected_can_timeouts: int = 0
    max_wake_latency_us: float | None = None
    max_compute_us: float | None = None
    clock: str = "virtual"

    def checks(self) -> tuple[Measurement, ...]:
        """The contract as judged measurements; a broken one is an ``ERROR``."""
        def m(name: str, value: int, high: int, unit: str, text: str) -> Measurement:
            return Measurement(name, unit, at_most(high), float(value), text, step="rig_health",
                               on_fail=Outcome.ERROR).judged()
        return (
            m("rig.overruns", self.overruns, self.overrun_budget, "cycles", "deadline overruns"),
            m("rig.dropped_samples", self.dropped_samples, 0, "samples", "samples lost"),
            m("rig.unexpected_can_timeouts", self.unexpected_can_timeouts, 0, "timeouts",
              "CAN timeouts no fault step asked for"),
        )

    @property
    def ok(self) -> bool:
        """Whether the timing contract held."""
        return all(c.outcome is Outcome.PASS for c in self.checks())

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RigHealth:
        """Inverse of :meth:`as_dict` (unknown keys are ignored)."""
        known = {k: data[k] for k in cls.__dataclass_fields__ if k in data}
        return cls(**known)


@dataclass(frozen=True)
class RunResult:
    """The result of one run: the one record every output consumes.

    Attributes
    ----------
    sequence : str
        Sequence name.
    steps : tuple of StepResult
        Step results in run order.
    rig_health : RigHealth or None
        The timing contract and how it was kept; None when unknown (a result
        rebuilt from a truncated file), which adds no rig checks.
    finished : bool
        Whether the sequence ran to its end (False when aborted).
    error : str or None
        Run-level error (bad input, rig fault, DUT missing).
    run_id : str
        Unique id of the run.
    started_utc : str
        ISO 8601 start time.
    duration_s : float
        Run time, seconds.
    info : dict
        Free-form extras (seed, clock, DUT), shown in the report.
    """

    sequence: str
    steps: tuple[StepResult, ...] = ()
    rig_health: RigHealth | None = field(default_factory=RigHealth)
    finished: bool = True
    error: str | None = None
    run_id: str = ""
    started_utc: str = ""
    duration_s: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def measurements(self) -> tuple[Measurement, ...]:
        """All step measurements, judged, in order."""
        return tuple(_judged(m) for s in self.steps for m in s.measurements)

    def checks(self) -> tuple[Measurement, ...]:
        """Every judged check: the step measurements, then the rig-health checks."""
        rig = self.rig_health.checks() if self.rig_health is not None else ()
        return self.measurements + rig

    def verdict_for(self, complete: bool = True) -> Verdict:
        """The verdict, treating the run as unfinished when ``complete`` is False.

        Parameters
        ----------
        complete : bool
            False when the evidence file was truncated (the run never closed it).
        """
        outcomes = [c.outcome for c in self.checks()] + [s.outcome for s in self.steps]
        if self.error is not None or Outcome.ERROR in outcomes:
            return Verdict.ERROR
        if not (self.finished and complete):
            return Verdict.INCOMPLETE
        if Outcome.FAIL in outcomes:
            return Verdict.FAIL
        return Verdict.PASS

    @property
    def verdict(self) -> Verdict:
        """The overall verdict (see the module docstring for the precedence)."""
        return self.verdict_for(True)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form (the ``/run/result`` message)."""
        return {"sequence": self.sequence, "run_id": self.run_id,
                "started_utc": self.started_utc, "duration_s": self.duration_s,
                "finished": self.finished, "error": self.error, "verdict": str(self.verdict),
                "steps": [s.as_dict() for s in self.steps],
                "rig_health": self.rig_health.as_dict() if self.rig_health else None,
                "info": dict(self.info)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "<result>") -> RunResult:
        """Inverse of :meth:`as_dict`; the stored verdict is recomputed, not trusted.

        Raises
        ------
        EvidenceError
            If a field is missing or malformed (names ``source`` and the field).
        """
        try:
            return cls(sequence=str(data["sequence"]),
                       steps=tuple(StepResult.from_dict(s) for s in data.get("steps", ())),
                       rig_health=(None if data.get("rig_health", {}) is None
                                   else RigHealth.from_dict(data.get("rig_health", {}))),
                       finished=bool(data.get("finished", True)), error=data.get("error"),
                       run_id=str(data.get("run_id", "")),
                       started_utc=str(data.get("started_utc", "")),
                       duration_s=float(data.get("duration_s", 0.0)),
                       info=dict(data.get("info", {})))
        except (KeyError, TypeError, ValueError) as err:
            raise EvidenceError(source, "/run/result", f"malformed run result: {err!r}") from err


def _judged(m: Measurement) -> Measurement:
    return m if m.outcome is not None else m.judged()


def step_from(name: str, measurements: Sequence[Measurement], **kw: Any) -> StepResult:
    """A :class:`StepResult` with every measurement judged and tagged with the step name.

    Parameters
    ----------
    name : str
        Step name.
    measurements : sequence of Measurement
        The step's measurements (judged here if not yet).
    **kw
        Other :class:`StepResult` fields (``kind``, ``start_s``, ``end_s``, ``error``).
    """
    ms = tuple(replace(m, step=name).judged() for m in measurements)
    return StepResult(name=name, measurements=ms, **kw)
