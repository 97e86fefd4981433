"""Checks: declared measurements over a window of recorded signals.

A check is data (OpenHTF style): a name, the signal(s), a statistic, a unit
and limits. The runner measures it over a ``measure`` step's window; the
validators of :mod:`learig.logs.results` judge it; the evidence, the report
and JUnit all consume the one result record.

In a sequence file::

    checks:
      - name: body_accel_ratio
        signal: body_accel_*        # the four corners; combined by `combine`
        stat: rms
        combine: mean               # max (default), min or mean over the signals
        relative_to: passive_body_accel   # divide by an earlier measurement
        limits: {at_most: 0.80, marginal: 0.75}
      - {name: peak_force, signal: force_*, stat: peak, unit: N, limits: {at_most: 5000}}

Statistics (:data:`STATS`): ``rms``, ``peak`` (largest absolute value),
``mean``, ``max``, ``min``, ``std``, ``final`` (mean of the window's last
10 %: the steady value), ``fraction_above`` (share of samples with ``|x|``
above ``threshold``), ``wk_rms`` and ``vdv`` (ISO 2631-1). Limits:
``at_most``, ``at_least`` (with ``marginal``), ``in_range: [lo, hi]`` (with
``marginal_low``/``marginal_high``), ``within_pct: {reference | of, pct}``
(``of`` names an earlier measurement; with ``marginal_pct``); no limits:
recorded only.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from learig import metrics
from learig.errors import SequenceError
from learig.logs.results import (
    Measurement,
    Validator,
    at_least,
    at_most,
    in_range,
    record_only,
    within_pct,
)
from learig.rig.api import RECORD_FIELDS

Array = NDArray[np.float64]
CORNERS = ("FL", "FR", "RL", "RR")


def _final(x: Array, fs: float) -> float:
    n = max(1, x.size // 10)
    return float(np.mean(x[-n:]))


#: Statistic name -> ``f(samples, sample_rate_hz, threshold) -> value``.
STATS: dict[str, Callable[[Array, float, float], float]] = {
    "rms": lambda x, fs, th: metrics.rms(x),
    "peak": lambda x, fs, th: metrics.peak(x),
    "mean": lambda x, fs, th: float(np.mean(x)),
    "max": lambda x, fs, th: float(np.max(x)),
    "min": lambda x, fs, th: float(np.min(x)),
    "std": lambda x, fs, th: float(np.std(x)),
    "final": lambda x, fs, th: _final(x, fs),
    "fraction_above": lambda x, fs, th: metrics.fraction_above(x, th),
    "wk_rms": lambda x, fs, th: metrics.wk_rms(x, fs),
    "vdv": lambda x, fs, th: metrics.vdv(x, fs),
}

#: Combinations over several signals.
COMBINE: dict[str, Callable[[list[float]], float]] = {
    "max": max, "min": min, "mean": lambda v: float(np.mean(v)),
}

#: Signals derived from the record fields: name -> (field, scale).
DERIVED = {"roll_deg": ("roll", 180.0 / math.pi), "pitch_deg": ("pitch", 180.0 / math.pi),
           "roll_rate_deg": ("roll_rate", 180.0 / math.pi)}


def known_signals() -> list[str]:
    """Every signal a check may name."""
    return list(RECORD_FIELDS) + list(DERIVED)


def expand_signals(spec: str | Sequence[str]) -> list[str]:
    """Signal names, with ``*`` standing for the four corners (``force_*``)."""
    names = [spec] if isinstance(spec, str) else list(spec)
    out: list[str] = []
    for n in names:
        out += [n.replace("*", c) for c in CORNERS] if "*" in n else [n]
    return out


@dataclass(frozen=True)
class Check:
    """A declared measurement.

    Attributes
    ----------
    name : str
        Unique name in the sequence.
    signals : tuple of str
        Record signals measured.
    stat : str
        Statistic (:data:`STATS`).
    unit : str
        Unit of the value (``"1"`` for a ratio).
    validator : Validator
        Limits (a ``within_pct`` of an earlier measurement is resolved at run time).
    combine : str
        How several signals' values combine (:data:`COMBINE`).
    relative_to : str or None
        Divide by this earlier measurement's value (a ratio).
    threshold : float
        For ``fraction_above``, in the signal's unit.
    reference_of : str or None
        ``within_pct`` reference taken from this earlier measurement.
    description : str
        For the report.
    """

    name: str
    signals: tuple[str, ...]
    stat: str
    unit: str = ""
    validator: Validator = field(default_factory=record_only)
    combine: str = "max"
    relative_to: str | None = None
    threshold: float = 0.0
    reference_of: str | None = None
    description: str = ""

    def measure(self, columns: Mapping[str, Array], fs: float,
                earlier: Mapping[str, float | None]) -> tuple[float | None, str | None,
                                                              Validator]:
        """Value, error and (resolved) validator over the window's ``columns``."""
        try:
            values = []
            for s in self.signals:
                x = columns[s]
                if x.size == 0:
                    return None, "no samples in the window", self.validator
                values.append(STATS[self.stat](x, fs, self.threshold))
            v = COMBINE[self.combine](values)
            if self.relative_to is not None:
                ref = earlier.get(self.relative_to)
                if ref is None or ref == 0 or not math.isfinite(ref):
                    return None, f"reference {self.relative_to!r} has no usable value", \
                        self.validator
                v = v / ref
            validator = self.validator
            if self.reference_of is not None:
                ref = earlier.get(self.reference_of)
                if ref is None:
                    return None, f"reference {self.reference_of!r} was not measured", validator
                validator = within_pct(ref, self.validator.pct or 0.0,
                                       marginal_pct=self.validator.marginal_pct)
            return float(v), None, validator
        except (ValueError, FloatingPointError) as err:
            return None, f"could not compute {self.stat}: {err}", self.validator

    def measurement(self, value: float | None, error: str | None, validator: Validator,
                    step: str, window: tuple[float, float]) -> Measurement:
        """The judged :class:`~learig.logs.results.Measurement`."""
        m = Measurement(self.name, self.unit, validator, value, self.description, step=step,
                        window_s=window, error=error)
        return m.judged()


def _num(data: Mapping[str, Any], key: str, where: str, source: str, line: int) -> float:
    v = data[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise SequenceError(source, f"{where}.{key}", f"not a number: {v!r}", line)
    return float(v)


def parse_limits(data: Any, where: str, source: str, line: int) -> tuple[Validator, str | None]:
    """A validator from a ``limits`` mapping (and the name of a ``within_pct`` reference)."""
    if data is None:
        return record_only(), None
    if not isinstance(data, Mapping):
        raise SequenceError(source, where, "limits must be a mapping", line)
    ln = getattr(data, "line_of", lambda k: line)
    kinds = [k for k in ("at_most", "at_least", "in_range", "within_pct") if k in data]
    extra = set(data) - {"at_most", "at_least", "in_range", "within_pct", "marginal",
                         "marginal_low", "marginal_high"}
    if extra:
        raise SequenceError(source, f"{where}.{sorted(extra)[0]}",
                            "unknown limit; use at_most, at_least, in_range or within_pct",
                            ln(sorted(extra)[0]))
    if len(kinds) != 1:
        raise SequenceError(source, where, "give exactly one of at_most, at_least, in_range, "
                            "within_pct", line)
    kind = kinds[0]
    marginal = _num(data, "marginal", where, source, ln("marginal")) if "marginal" in data \
        else None
    if kind == "at_most":
        return at_most(_num(data, kind, where, source, ln(kind)), marginal=marginal), None
    if kind == "at_least":
        return at_least(_num(data, kind, where, source, ln(kind)), marginal=marginal), None
    if kind == "in_range":
        r = data[kind]
        if not (isinstance(r, Sequence) and len(r) == 2
                and all(isinstance(x, int | float) and not isinstance(x, bool) for x in r)
                and r[0] <= r[1]):
            raise SequenceError(source, f"{where}.in_range", "must be [low, high] numbers with "
                                "low <= high", ln(kind))
        lo = _num(data, "marginal_low", where, source, ln("marginal_low")) \
            if "marginal_low" in data else None
        hi = _num(data, "marginal_high", where, source, ln("marginal_high")) \
            if "marginal_high" in data else None
        return in_range(float(r[0]), float(r[1]), marginal_low=lo, marginal_high=hi), None
    w = data[kind]
    if not isinstance(w, Mapping) or "pct" not in w or ("reference" in w) == ("of" in w):
        raise SequenceError(source, f"{where}.within_pct",
                            "needs pct and one of reference (a number) or of (a measurement)",
                            ln(kind))
    pct = _num(w, "pct", f"{where}.within_pct", source, ln(kind))
    mpct = _num(w, "marginal_pct", f"{where}.within_pct", source, ln(kind)) \
        if "marginal_pct" in w else None
    if "of" in w:
        # The reference is known only at run time; keep pct in a placeholder.
        return within_pct(1.0, pct, marginal_pct=mpct), str(w["of"])
    return within_pct(_num(w, "reference", f"{where}.within_pct", source, ln(kind)), pct,
                      marginal_pct=mpct), None


CHECK_KEYS = {"name", "signal", "stat", "unit", "limits", "combine", "relative_to", "threshold",
              "description"}


def parse_check(data: Any, where: str, source: str, line: int) -> Check:
    """A :class:`Check` from its mapping in a sequence file.

    Raises
    ------
    SequenceError
        Naming the file, line, field and reason.
    """
    if not isinstance(data, Mapping):
        raise SequenceError(source, where, "a check must be a mapping", line)
    ln = getattr(data, "line_of", lambda k: line)
    unknown = sorted(set(data) - CHECK_KEYS)
    if unknown:
        raise SequenceError(source, f"{where}.{unknown[0]}",
                            f"unknown key; known: {sorted(CHECK_KEYS)}", ln(unknown[0]))
    for key in ("name", "signal", "stat"):
        if key not in data:
            raise SequenceError(source, f"{where}.{key}", "missing", line)
    name = data["name"]
    if not isinstance(name, str) or not name:
        raise SequenceError(source, f"{where}.name", "must be a non-empty string", ln("name"))
    signals = expand_signals(data["signal"])
    known = set(known_signals())
    for s in signals:
        if s not in known:
            raise SequenceError(source, f"{where}.signal", f"unknown signal {s!r}; known: "
                                f"{', '.join(known_signals())}", ln("signal"))
    stat = data["stat"]
    if stat not in STATS:
        raise SequenceError(source, f"{where}.stat", f"unknown statistic {stat!r}; known: "
                            f"{sorted(STATS)}", ln("stat"))
    combine = data.get("combine", "max")
    if combine not in COMBINE:
        raise SequenceError(source, f"{where}.combine", f"unknown {combine!r}; known: "
                            f"{sorted(COMBINE)}", ln("combine"))
    validator, ref_of = parse_limits(data.get("limits"), f"{where}.limits", source,
                                     ln("limits"))
    threshold = _num(data, "threshold", where, source, ln("threshold")) \
        if "threshold" in data else 0.0
    if stat == "fraction_above" and "threshold" not in data:
        raise SequenceError(source, f"{where}.threshold", "fraction_above needs a threshold",
                            line)
    unit = str(data.get("unit", "1" if data.get("relative_to") else ""))
    return Check(name=name, signals=tuple(signals), stat=stat, unit=unit, validator=validator,
                 combine=combine, relative_to=data.get("relative_to"), threshold=threshold,
                 reference_of=ref_of, description=str(data.get("description", "")))


def window_columns(records: Array, t0: float, t1: float,
                   names: Sequence[str]) -> dict[str, Array]:
    """The named signals over ``t0 <= t < t1`` (s) of the rig's records."""
    t = records[:, 0]
    sel = (t >= t0 - 1e-9) & (t < t1 - 1e-9)
    out: dict[str, Array] = {}
    for n in names:
        if n in DERIVED:
            base, scale = DERIVED[n]
            out[n] = records[sel, RECORD_FIELDS.index(base)] * scale
        else:
            out[n] = records[sel, RECORD_FIELDS.index(n)]
    return out
