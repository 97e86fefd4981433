"""A real-time sequence run: what writing its evidence costs the loop.

``learig bench --suite sequence_rt`` (opt-in: about 100 s a repeat). The ride sequence
of ``learig run`` (``ride_b_road_22``, 44 s simulated) runs in real time with the
emulated drive, once with the evidence written in the loop's idle time (the default,
see :class:`~learig.plant_rt.clock.RealtimeClock`) and once only between the runner's
0.5 s chunks, as before; the two runs alternate, ``--repeat`` pairs.

``rt_sequence_overruns``, ``rt_sequence_overruns_between_chunks``
    Deadline overruns of the run (of 44,000 cycles) each way.
``rt_sequence_overrun_ratio``
    Between chunks over idle time, medians: what the idle-time writing saves (> 1).
``rt_sequence_compute_us``, ``rt_sequence_wakeup_latency_us``
    The cycle's compute time and wake-up latency (p50, p99, max) with the idle-time
    writing.
``rt_sequence_evidence_complete``
    1 when every run's evidence held every cycle once, in order.

The rig-alone loop figures (``learig bench --suite loop``) bound what is left: the
machine's stalls, not the evidence.
"""

from __future__ import annotations

import itertools
import tempfile
from pathlib import Path
from typing import Any

from learig.benchmarks import Figure, median
from learig.logs.reader import EvidenceReader
from learig.rig.api import RigConfig
from learig.test_sequences.library import find
from learig.test_sequences.runner import run_sequence

#: The sequence run: the one ``learig run`` runs by default.
SEQUENCE = "ride_b_road_22"


def sequence_run(idle_evidence: bool) -> dict[str, Any]:
    """One real-time run of :data:`SEQUENCE`: its overruns and cycles, its timing
    histograms' stats from the evidence (``/rig/timing``, by name), and whether the
    evidence holds every cycle once, in order (``complete``)."""
    with tempfile.TemporaryDirectory(prefix="learig-bench-seq-") as d:
        out = run_sequence(find(SEQUENCE), d,
                           RigConfig(clock="realtime", rig_id="bench-seq", telemetry=False),
                           progress=False, idle_evidence=idle_evidence)
        health = out.result.rig_health
        ev = EvidenceReader(Path(d) / "evidence.mcap")
        times = [m["t"] for _, m in ev.messages("/plant/cycle")]
        hists = {m["name"]: m for _, m in ev.messages("/rig/timing")}
    ordered = all(b > a for a, b in itertools.pairwise(times))
    return {"overruns": health.overruns, "cycles": health.cycles, "timing": hists,
            "complete": len(times) == health.cycles and ordered}


def _stats(name: str, runs: list[dict[str, Any]], hist: str) -> Figure:
    h = [r["timing"][hist] for r in runs]
    return Figure(name, median([x["p50"] for x in h]), "us", p99=median([x["p99"] for x in h]),
                  max=max(x["max"] for x in h))


def run(repeat: int = 3) -> list[Figure]:
    """The figures (see the module docstring)."""
    idle: list[dict[str, Any]] = []
    between: list[dict[str, Any]] = []
    for _ in range(repeat):
        idle.append(sequence_run(True))
        between.append(sequence_run(False))
    o_idle = median([float(r["overruns"]) for r in idle])
    o_between = median([float(r["overruns"]) for r in between])
    return [
        Figure("rt_sequence_overruns", o_idle, "cycles",
               max=float(max(r["overruns"] for r in idle))),
        Figure("rt_sequence_overruns_between_chunks", o_between, "cycles",
               max=float(max(r["overruns"] for r in between))),
        Figure("rt_sequence_overrun_ratio", o_between / max(o_idle, 1.0), "x",
               better="higher"),
        _stats("rt_sequence_compute_us", idle, "compute"),
        _stats("rt_sequence_wakeup_latency_us", idle, "wakeup_latency"),
        Figure("rt_sequence_evidence_complete",
               float(all(r["complete"] for r in idle + between)), "", target=1.0,
               better="higher"),
    ]
