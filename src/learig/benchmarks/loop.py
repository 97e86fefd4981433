"""Closed-loop figures: lockstep speed, and the real-time loop's timing.

``lockstep_realtime_factor``
    Simulated seconds per wall-clock second of the virtual-clock closed loop
    with the full-vehicle model (plant, CAN codec and E2E both ways, python-can
    virtual bus, emulated drive), with every cycle recorded and every raw frame
    kept. The issue's figure (target 20x).
``lockstep_realtime_factor_four_corner``
    The same with the four-corner model.
``rt_wakeup_latency_us``, ``rt_cycle_compute_us``, ``rt_overruns``, ``rt_dropped_samples``
    The real-time loop at 1 kHz with the emulated drive in-process and its
    telemetry recorder on, over ``LEARIG_BENCH_RT_SECONDS`` (default 60 s).
    ``rt_cycle_compute_p99_us`` is the issue's figure (target: p99 at most 250 us).
``..._monitor``, ``..._stalled_monitor``
    The same run with a ``learig monitor`` process attached to the telemetry,
    and with one attached and then stopped (SIGSTOP) for the whole run: a
    monitor that reads nothing must not slow the loop.

The real-time figures are noisy on a shared VM: read the tails as what this
machine gives, not as the code's limit.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from typing import Any

from learig.benchmarks import Figure, median
from learig.rig.api import Rig, RigConfig
from learig.telemetry.config import free_port


def lockstep_factor(seconds: float = 10.0, model: str = "full_vehicle") -> float:
    """Simulated / wall time of one lockstep run of ``seconds`` with ``model``."""
    rig = Rig(RigConfig(seed=1, rig_id="bench-lockstep", model=model))
    rig.start(record_frames=True)
    rig.set_mode("active")
    t0 = time.perf_counter()
    rig.advance(seconds)
    wall = time.perf_counter() - t0
    rig.stop()
    return seconds / wall


def realtime_timing(seconds: float, monitor: str | None = None) -> dict[str, Any]:
    """Timing summary of one real-time run of ``seconds`` (telemetry recorder on, as the
    real-time default, on a free loopback port so a busy default port cannot fail it).

    ``monitor``: ``None``, ``"live"`` (a ``learig monitor`` process attached) or
    ``"stalled"`` (attached, then stopped with SIGSTOP until the run ends).
    """
    port = free_port()
    rig = Rig(RigConfig(clock="realtime", seed=1, rig_id="bench-rt", telemetry_port=port))
    rig.start()
    proc = None
    try:
        if monitor is not None:
            proc = subprocess.Popen(
                [sys.executable, "-m", "learig", "monitor", "--rig", "bench-rt", "--port",
                 str(port), "--duration", str(seconds + 30)],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            time.sleep(3.0)  # let it connect and subscribe
            if monitor == "stalled":
                proc.send_signal(signal.SIGSTOP)
        rig.set_mode("active")
        rig.advance(seconds)
        t = rig.timing()
    finally:
        rig.stop()
        if proc is not None:
            proc.send_signal(signal.SIGCONT)
            proc.terminate()
            proc.wait(timeout=30)
    return t


def _rt_figures(t: dict[str, Any], suffix: str = "") -> list[Figure]:
    w, c = t["wakeup_latency"], t["compute"]
    return [
        Figure(f"rt_wakeup_latency_us{suffix}", w["p50_us"], "us", p99=w["p99_us"],
               max=w["max_us"]),
        Figure(f"rt_cycle_compute_us{suffix}", c["p50_us"], "us", p99=c["p99_us"],
               max=c["max_us"]),
        Figure(f"rt_cycle_compute_p99_us{suffix}", c["p99_us"], "us", target=250.0),
        Figure(f"rt_overruns{suffix}", float(t["overruns"]), "cycles"),
        Figure(f"rt_dropped_samples{suffix}", float(t["dropped_samples"]), "samples"),
    ]


def run(repeat: int = 3) -> list[Figure]:
    """The loop figures."""
    factors = [lockstep_factor() for _ in range(repeat)]
    factors_fc = [lockstep_factor(model="four_corner") for _ in range(repeat)]
    seconds = float(os.environ.get("LEARIG_BENCH_RT_SECONDS", "60"))
    return [
        Figure("lockstep_realtime_factor", median(factors), "x", target=20.0, better="higher",
               max=max(factors)),
        Figure("lockstep_realtime_factor_four_corner", median(factors_fc), "x", better="higher",
               max=max(factors_fc)),
        *_rt_figures(realtime_timing(seconds)),
        *_rt_figures(realtime_timing(seconds, "live"), "_monitor"),
        *_rt_figures(realtime_timing(seconds, "stalled"), "_stalled_monitor"),
    ]
