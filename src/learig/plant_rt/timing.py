"""Cycle timing of the fixed-rate loop: histograms and counters kept as evidence.

Histograms have fixed log-spaced bins from 0.1 us to 1 s, allocated once, so
recording a sample in the cycle is a bisection and an increment. Percentiles
come from the bins (upper edge of the bin holding the quantile, at most 5 %
high); the maximum is exact.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass


class LatencyHistogram:
    """A fixed-bin histogram of durations in microseconds.

    Parameters
    ----------
    lo_us, hi_us : float
        Range of the bins, us; values outside land in the end bins.
    per_decade : int
        Bins per decade (48: each bin about 5 % wide).
    """

    __slots__ = ("count", "counts", "edges", "max_us", "sum_us")

    def __init__(self, lo_us: float = 0.1, hi_us: float = 1e6, per_decade: int = 48) -> None:
        n = round(math.log10(hi_us / lo_us) * per_decade)
        self.edges = [lo_us * 10 ** (i / per_decade) for i in range(n + 1)]
        self.counts = [0] * (n + 2)
        self.count = 0
        self.max_us = 0.0
        self.sum_us = 0.0

    def record(self, value_us: float) -> None:
        """Add one duration, us."""
        self.counts[bisect.bisect_left(self.edges, value_us)] += 1
        self.count += 1
        self.sum_us += value_us
        if value_us > self.max_us:
            self.max_us = value_us

    def percentile(self, q: float) -> float:
        """The ``q``-th percentile (0..100), us: the upper edge of its bin."""
        if self.count == 0:
            return math.nan
        rank = q / 100.0 * self.count
        seen = 0
        for i, c in enumerate(self.counts):
            seen += c
            if seen >= rank and c:
                return min(self.edges[min(i, len(self.edges) - 1)], self.max_us)
        return self.max_us

    def summary(self) -> dict[str, float | None]:
        """``count``, ``p50_us``, ``p99_us``, ``max_us``, ``mean_us`` (None when empty)."""
        if self.count == 0:
            return {"count": 0, "p50_us": None, "p99_us": None, "max_us": None, "mean_us": None}
        return {
            "count": self.count,
            "p50_us": self.percentile(50),
            "p99_us": self.percentile(99),
            "max_us": self.max_us,
            "mean_us": self.sum_us / self.count,
        }

    def as_dict(self) -> dict[str, list[float] | list[int]]:
        """Bin edges (us) and counts for the evidence: ``len(edges) == len(counts) + 1``.

        The two end bins run from 0 and to 1e12 us (values outside the range).
        """
        return {"edges_us": [0.0, *self.edges, 1e12], "counts": list(self.counts)}


@dataclass
class CycleCounters:
    """Counters of the loop's timing contract."""

    #: Cycles run (ended); skipped cycles are not among them.
    cycles: int = 0
    overruns: int = 0
    skipped_cycles: int = 0
    catch_up_cycles: int = 0
    dropped_samples: int = 0
    #: Cycles the real-time clock warmed up for before their deadline (see clock).
    warm_ups: int = 0
    #: Waits the real-time clock gave idle time to background work in (see clock).
    idle_work: int = 0


class CycleTiming:
    """Wake-up latency and compute time per cycle, and the contract counters.

    ``compute`` holds every cycle; ``compute_on_time`` only the cycles that started
    less than a period after their deadline, not those run behind (catching up after
    a stall, when the machine has just had the CPU and the caches are cold): the two
    apart tell slow cycles from a stalling machine.
    """

    __slots__ = ("compute", "compute_on_time", "counters", "wakeup")

    def __init__(self) -> None:
        self.wakeup = LatencyHistogram()
        self.compute = LatencyHistogram()
        self.compute_on_time = LatencyHistogram()
        self.counters = CycleCounters()

    def summary(self) -> dict[str, object]:
        """Everything as plain numbers, for reports and telemetry."""
        c = self.counters
        return {
            "cycles": c.cycles,
            "overruns": c.overruns,
            "skipped_cycles": c.skipped_cycles,
            "catch_up_cycles": c.catch_up_cycles,
            "dropped_samples": c.dropped_samples,
            "warm_ups": c.warm_ups,
            "idle_work": c.idle_work,
            "wakeup_latency": self.wakeup.summary(),
            "compute": self.compute.summary(),
            "compute_on_time": self.compute_on_time.summary(),
        }
