"""The ``learig bench`` suite: speed figures with medians, targets and ratios.

Each benchmark module defines functions that return :class:`Figure` records;
:data:`SUITES` maps a suite name to ``module:function``. The figure names are
an interface (``learig bench --json`` keys); keep them stable.
"""

from __future__ import annotations

import importlib
import inspect
import statistics
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Literal

#: Suite name -> "module:function" returning a list of figures.
SUITES: dict[str, str] = {
    "quarter_car": "learig.benchmarks.quarter_car:run",
    "evidence": "learig.benchmarks.evidence:run",
    "loop": "learig.benchmarks.loop:run",
    "can": "learig.benchmarks.can:run",
    "full_vehicle": "learig.benchmarks.full_vehicle:run",
    "telemetry": "learig.benchmarks.telemetry:run",
    "soak": "learig.benchmarks.soak:run",
    "instructions": "learig.benchmarks.instructions:run",
    "sequence_rt": "learig.benchmarks.sequence_rt:run",
}

#: Suites run only when named (``--suite soak`` or ``learig bench --soak``): too long.
OPT_IN = frozenset({"soak", "instructions", "sequence_rt"})


@dataclass(frozen=True)
class Figure:
    """One measured figure.

    Attributes
    ----------
    name : str
        Stable key, e.g. ``quarter_car_step_us``.
    median : float
        Median over the repeats, in ``unit``.
    unit : str
        Unit of the figure.
    target : float or None
        The target it must meet, in ``unit``.
    better : {"lower", "higher"}
        Which direction meets the target.
    p99, max : float or None
        Tail figures where measured.
    """

    name: str
    median: float
    unit: str
    target: float | None = None
    better: Literal["lower", "higher"] = "lower"
    p99: float | None = None
    max: float | None = None

    @property
    def ratio(self) -> float | None:
        """How far inside the target: > 1 meets it (target/median or median/target)."""
        if self.target is None or self.median == 0:
            return None
        return self.target / self.median if self.better == "lower" else self.median / self.target

    def as_json(self) -> dict[str, float | str | None]:
        """The ``--json`` record: median, unit, and p99/max/target/ratio where known."""
        out: dict[str, float | str | None] = {"median": self.median, "unit": self.unit}
        for key in ("p99", "max", "target"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        if self.ratio is not None:
            out["ratio"] = self.ratio
        return out


def time_per_call(fn: Callable[[], object], calls: int, repeats: int = 7) -> list[float]:
    """Seconds per call of ``fn`` for each of ``repeats`` batches of ``calls`` calls."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        out.append((time.perf_counter() - t0) / calls)
    return out


def median(values: Iterable[float]) -> float:
    """Median of ``values``."""
    return float(statistics.median(list(values)))


def run_suites(names: Iterable[str] | None = None, repeat: int = 3) -> list[Figure]:
    """Run the named suites (all but :data:`OPT_IN` by default) and return their figures.

    A suite function may take ``repeat``, the number of repeats of its
    whole-run figures (micro-benchmarks choose their own batch counts).
    """
    figures: list[Figure] = []
    for name in names or [n for n in SUITES if n not in OPT_IN]:
        module, func = SUITES[name].split(":")
        fn = getattr(importlib.import_module(module), func)
        takes_repeat = bool(inspect.signature(fn).parameters)
        figures.extend(fn(repeat) if takes_repeat else fn())
    return figures
