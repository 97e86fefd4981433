"""CAN loop latency (``learig calibrate latency``): plant -> DUT -> plant round trip.

Each ``StrutState`` the plant sends carries its cycle count
(``StrutState_PlantTick``); each ``ForceDemand`` the DUT sends back echoes the
tick of the last strut state it had used (``ForceDemand_StateTick``). The round
trip of a tick is the time from the plant sending it to the plant receiving the
first force demand that echoes it, both on the plant's clock, so the resolution
is one plant cycle (1 ms): a demand that answers within the cycle counts 0.

Under the virtual clock with the in-process emulated drive the answer is
deterministic: the drive steps in lockstep after the plant's frames and
answers in the same cycle, so every round trip is exactly 0 cycles, plus any
delay put on the DUT side. (The LEA's own 10 ms delay and 100 Hz lag are inside
the drive, after the demand, and are not part of this figure: see
:mod:`learig.calibration.conformance`.)
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from learig.calibration.records import CalibrationRecord, arrays_sha256, make_record
from learig.calibration.report import Series, svg_plot, table, write_report
from learig.errors import DesignError

ROUTINE = "latency"
#: Stimulus: active ride on the road for this long (after settling).
DEFAULT_SETTINGS: dict[str, Any] = {"mode": "active", "speed": 22.0, "duration": 2.0,
                                    "settle": 0.2}
#: Stated recovery tolerance of an injected delay, plant cycles (virtual clock: exact).
TOLERANCE_CYCLES = 0
VALID_DAYS = 90.0


@dataclass(frozen=True)
class LatencyFigures:
    """Round-trip distribution.

    Attributes
    ----------
    count : int
        Round trips measured.
    cycle : float
        Plant cycle, s.
    min, p50, p99, max, mean : float
        Round trip, s.
    min_cycles, p50_cycles, p99_cycles, max_cycles : float
        The same in plant cycles.
    histogram : dict
        Round trip in cycles -> count.
    """

    count: int
    cycle: float
    min: float
    p50: float
    p99: float
    max: float
    mean: float
    min_cycles: float
    p50_cycles: float
    p99_cycles: float
    max_cycles: float
    histogram: dict[str, int]


def round_trips(sent_t: ArrayLike, sent_tick: ArrayLike, recv_t: ArrayLike,
                recv_tick: ArrayLike) -> np.ndarray:
    """Round trip of each echoed tick, s (first echo only).

    Parameters
    ----------
    sent_t, sent_tick : array_like
        Time (s) the plant sent each ``StrutState`` and its tick.
    recv_t, recv_tick : array_like
        Time (s) the plant received each ``ForceDemand`` and the tick it echoes.
    """
    st, sk = np.asarray(sent_t, dtype=float), np.asarray(sent_tick, dtype=np.int64)
    rt, rk = np.asarray(recv_t, dtype=float), np.asarray(recv_tick, dtype=np.int64)
    first_sent = {int(k): float(t) for t, k in zip(st[::-1], sk[::-1], strict=True)}
    seen: set[int] = set()
    out = []
    for t, k in zip(rt, rk, strict=True):
        k = int(k)
        if k in seen or k not in first_sent:
            continue
        seen.add(k)
        out.append(t - first_sent[k])
    return np.asarray(out, dtype=float)


def latency_figures(rtt: ArrayLike, cycle: float) -> LatencyFigures:
    """Distribution figures of round trips ``rtt`` (s) on a plant cycle ``cycle`` (s).

    Raises
    ------
    DesignError
        With no round trip (the DUT never answered a strut state).
    """
    r = np.asarray(rtt, dtype=float)
    if r.size == 0:
        raise DesignError("no round trip measured: no ForceDemand echoed a StrutState tick")
    cyc = np.rint(r / cycle).astype(int)
    vals, counts = np.unique(cyc, return_counts=True)
    p50, p99 = (float(np.percentile(r, q)) for q in (50, 99))
    return LatencyFigures(
        count=int(r.size), cycle=cycle, min=float(r.min()), p50=p50, p99=p99,
        max=float(r.max()), mean=float(r.mean()), min_cycles=float(r.min() / cycle),
        p50_cycles=p50 / cycle, p99_cycles=p99 / cycle, max_cycles=float(r.max() / cycle),
        histogram={str(int(v)): int(n) for v, n in zip(vals, counts, strict=True)})


def latency_record(fig: LatencyFigures, data: Mapping[str, ArrayLike], *, rig_id: str,
                   settings: Mapping[str, Any], source: str,
                   valid_days: float | None = VALID_DAYS) -> CalibrationRecord:
    """The ``latency`` record: the round-trip figures (s and cycles)."""
    return make_record(
        ROUTINE, {"round_trip": asdict(fig)}, settings=dict(settings),
        data_sha256=arrays_sha256(data),
        data=f"{source}: StrutState (tx) send times and ticks, ForceDemand (rx) receive "
             "times and echoed ticks",
        rig_id=rig_id, valid_days=valid_days)


def write_latency_report(path: str | Path, record: CalibrationRecord,
                         data: Mapping[str, ArrayLike]) -> Path:
    """Report: figures and the round trip of every tick over time."""
    f = record.payload["round_trip"]
    blocks = [table([(k, f[k], f[f"{k}_cycles"]) for k in ("min", "p50", "p99", "max")]
                    + [("mean", f["mean"], f["mean"] / f["cycle"]), ("count", f["count"], "")],
                    ("round trip", "s", "cycles")),
              table(sorted(f["histogram"].items(), key=lambda kv: int(kv[0])),
                    ("cycles", "count"))]
    rtt = np.asarray(data["round_trip"], dtype=float)
    blocks.append(svg_plot([Series(np.arange(rtt.size), 1e3 * rtt, "round trip", points=True)],
                           title="round trip plant -> DUT -> plant", xlabel="echoed tick",
                           ylabel="ms"))
    return write_report(path, "CAN loop latency (latency)", record, blocks, notes=[
        "From StrutState_PlantTick sent to the first ForceDemand_StateTick that echoes it, on "
        "the plant's clock (resolution one plant cycle)."])
