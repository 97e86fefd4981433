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
``cycle_compute_{back_to_back,after_spin,after_sleep,after_warm_up}_us``
    One and the same loop cycle (the real-time default: four-corner model, the
    drive in-process, every cycle recorded), in one lockstep rig under the
    real-time scheduling, timed run back to back, after a period of busy
    waiting, after a period asleep as the real-time clock waits (sleep, then
    the clock's short spin), and after the same sleep with the clock's warm-up
    (the rig's rehearsal of the cycle on its shadow loop) in the spin.
    ``cycle_wake_penalty_ratio`` is the median after sleep over the median back
    to back: what waking from idle costs this machine, apart from the loop's
    code, under the loop's set-up (pinned, the CPU idle latency held at 0). On
    the development VM the cycle ran 3-6 times slower after sleeping before the
    idle latency request, 1.5 times with it; a core of the loop's own should
    come close to 1. ``cycle_warm_up_gain_ratio``: the p99 after sleep over the
    p99 after the warm-up.
``rt_cycle_compute_on_time_us``, ``rt_cycles_behind_pct``
    The compute time of the cycles that started less than a period after their
    deadline, and the share of the others: the cycles run behind, back to back,
    after the machine stalled the loop (catching up; see the clock). Those start
    cold, as the machine has just had the CPU, so the two apart tell the cycle's
    own cost from the machine's stalls. ``rt_cycle_compute_us`` holds them all.
``rt_warm_ups_pct``
    The share of the cycles the clock warmed up for (the others woke too late for
    one, or ran back to back catching up).
``..._no_warm_up``
    The real-time run with the warm-up off (``--no-warm-up``), for comparison.
``..._busy_wait``
    The real-time run with the clock busy-waiting the whole period
    (``--spin-us 1000``), as on a core of the loop's own: no wake from idle.
    Under the kernel's default real-time budget (95 %) it is also stopped for
    50 ms every second (the rig warns); a rig lifts the budget on its isolated
    core.
``..._monitor``, ``..._stalled_monitor``
    The same run with a ``learig monitor`` process attached to the telemetry,
    and with one attached and then stopped (SIGSTOP) for the whole run: a
    monitor that reads nothing must not slow the loop.

``machine_stalls_per_s``, ``machine_stall_max_us``, ``machine_stalled_periods_pct``
    The machine alone: a busy loop that only reads the clock (under the loop's
    real-time scheduling), and the gaps in its reads longer than 250 us:
    per second, the longest, and the share of 1 ms periods one touches. A gap
    there is time the machine took from a process that never waited. A
    deadline that falls in one is woken late, so the share of periods touched
    qualifies the machine for the wake-up latency: above 1 %, no loop's
    ``rt_wakeup_latency_us`` p99 can be within 250 us. A gap costs a cycle's
    compute time only when it starts inside the cycle, which at a few tens of
    gaps a second and a cycle of tens of microseconds is well under 1 % of the
    cycles: the compute tail is the cycle's own slowness on a busy machine (its
    caches taken while it waited, see ``cycle_compute_*``), not the gaps.

The real-time figures are noisy on a shared VM: read the tails as what this
machine gives, not as the code's limit.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from contextlib import ExitStack
from typing import Any

import numpy as np

from learig.benchmarks import Figure, median
from learig.plant_rt.clock import default_loop_cpu, realtime_setup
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


def wake_penalty(cycles: int = 2000, realtime: bool = True) -> dict[str, list[float]]:
    """Compute times (us) of ``cycles`` loop cycles for each way of waiting before them:
    ``back_to_back``, ``after_spin`` (a period busy), ``after_sleep`` (a period as the
    real-time clock waits) and ``after_warm_up`` (that, with the rig's rehearsal of the
    cycle in the spin, as the real-time clock warms up), interleaved in blocks of 100 so
    that drift in the machine's speed hits them all alike; the first block of each is a
    warm-up, not kept.
    ``realtime``: under the loop's real-time scheduling (:func:`realtime_setup`)."""
    out: dict[str, list[float]] = {"back_to_back": [], "after_spin": [], "after_sleep": [],
                                   "after_warm_up": []}
    with ExitStack() as setup:  # the real-time set-up and the rig, given back at the end
        if realtime:
            realtime_setup(cpu=default_loop_cpu(), warn=False, stack=setup)
        rig = Rig(RigConfig(seed=1, rig_id="bench-wake"))
        rig.start()
        setup.callback(rig.stop)
        rig.set_mode("active")
        rig.advance(0.2)  # past the start-up transients
        loop = rig.loop
        rehearsal = rig._rehearsal()  # the real-time clock's warm-up (see the rig)
        rehearsal.loop.set_mode("active")
        period_ns = round(loop.clock.period * 1e9)
        spin_ns = round(rig.config.spin_us * 1e3)  # the real-time clock's spin, as configured
        clock = time.perf_counter_ns
        for block in range(cycles // 100):
            for mode, times in out.items():
                for _ in range(100):
                    if mode != "back_to_back":
                        deadline = clock() + period_ns
                        if mode != "after_spin":
                            time.sleep((period_ns - spin_ns) / 1e9)
                        if mode == "after_warm_up":
                            rehearsal()
                        while clock() < deadline:
                            pass
                    t0 = clock()
                    loop.run_cycle()
                    times.append((clock() - t0) / 1e3)
                    loop.clock.end_cycle()
                if block == 0:
                    times.clear()  # the first block warms each mode up
                rig.records()  # drains the records ring, as advance() does: it never fills
    return out


def _wake_figures(t: dict[str, list[float]]) -> list[Figure]:
    med = {k: float(np.median(v)) for k, v in t.items()}
    figs = [Figure(f"cycle_compute_{k}_us", med[k], "us", p99=float(np.percentile(v, 99)),
                   max=max(v)) for k, v in t.items()]
    figs.append(Figure("cycle_wake_penalty_ratio", med["after_sleep"] / med["back_to_back"],
                       "x"))
    p99 = {k: float(np.percentile(v, 99)) for k, v in t.items()}
    figs.append(Figure("cycle_warm_up_gain_ratio", p99["after_sleep"] / p99["after_warm_up"],
                       "x", better="higher"))
    return figs


#: The real-time compute budget (the issue's p99 target), us: what a machine stall is
#: measured against.
STALL_US = 250.0


def stalled_periods(gaps: list[tuple[int, int]], period_ns: int, periods: int) -> int:
    """How many of ``periods`` periods of ``period_ns`` a list of stalls touches.

    ``gaps``: ``(start, end)`` of each stall, ns since the start of the measurement; a
    period counts once however many stalls touch it.
    """
    hit: set[int] = set()
    for a, b in gaps:
        hit.update(range(a // period_ns, min(b // period_ns, periods - 1) + 1))
    return len(hit)


def machine_stalls(seconds: float = 10.0, stall_us: float = STALL_US,
                   realtime: bool = True) -> dict[str, float]:
    """Spin reading the monotonic clock for ``seconds``; the gaps between two reads
    longer than ``stall_us``: ``per_s`` (stalls a second), ``periods_pct`` (share of
    1 ms periods touched, %), ``max_us`` (the longest).

    ``realtime``: under the loop's real-time scheduling (:func:`realtime_setup`). The
    spin runs in rounds of 0.9 s with 0.1 s asleep between them, so that at
    ``SCHED_FIFO`` it stays within the kernel's real-time budget (95 % by default),
    as the loop does, and measures the machine rather than the kernel's throttling
    (which stops a task spinning at ``SCHED_FIFO`` for 50 ms every second).
    """
    with ExitStack() as setup:  # the real-time set-up, given back at the end
        if realtime:
            realtime_setup(cpu=default_loop_cpu(), warn=False, stack=setup)
        return _spin_gaps(seconds, stall_us)


def _spin_gaps(seconds: float, stall_us: float) -> dict[str, float]:
    ns = time.perf_counter_ns
    limit = round(stall_us * 1e3)
    stalls = periods = hit = 0
    longest = 0
    left = seconds
    while left > 0:
        spin = min(left, 0.9)
        gaps: list[tuple[int, int]] = []
        t0 = last = ns()
        end = t0 + round(spin * 1e9)
        while last < end:
            t = ns()
            if t - last > limit:
                gaps.append((last - t0, t - t0))
            last = t
        n = max(1, round(spin * 1e3))
        stalls += len(gaps)
        periods += n
        hit += stalled_periods(gaps, 1_000_000, n)
        longest = max([longest, *(b - a for a, b in gaps)])
        left -= spin
        if left > 0:
            time.sleep(0.1)
    return {"per_s": stalls / seconds, "periods_pct": 100.0 * hit / periods,
            "max_us": longest / 1e3}


def realtime_timing(seconds: float, monitor: str | None = None,
                    spin_us: float = RigConfig.spin_us,
                    warm_up: bool = RigConfig.warm_up) -> dict[str, Any]:
    """Timing summary of one real-time run of ``seconds`` (telemetry recorder on, as the
    real-time default, on a free loopback port so a busy default port cannot fail it).

    ``monitor``: ``None``, ``"live"`` (a ``learig monitor`` process attached) or
    ``"stalled"`` (attached, then stopped with SIGSTOP until the run ends). ``spin_us``:
    the clock's busy wait before each deadline (the period: it never sleeps).
    ``warm_up``: the clock's warm-up (the rig's default, on).
    """
    port = free_port()
    rig = Rig(RigConfig(clock="realtime", seed=1, rig_id="bench-rt", telemetry_port=port,
                        spin_us=spin_us, warm_up=warm_up))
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


def _stall_figures(m: dict[str, float]) -> list[Figure]:
    return [Figure("machine_stalls_per_s", m["per_s"], "1/s"),
            Figure("machine_stall_max_us", m["max_us"], "us"),
            Figure("machine_stalled_periods_pct", m["periods_pct"], "%", target=1.0)]


def _rt_figures(t: dict[str, Any], suffix: str = "") -> list[Figure]:
    w, c, o = t["wakeup_latency"], t["compute"], t["compute_on_time"]
    return [
        Figure(f"rt_wakeup_latency_us{suffix}", w["p50_us"], "us", p99=w["p99_us"],
               max=w["max_us"]),
        Figure(f"rt_cycle_compute_us{suffix}", c["p50_us"], "us", p99=c["p99_us"],
               max=c["max_us"]),
        Figure(f"rt_cycle_compute_p99_us{suffix}", c["p99_us"], "us", target=STALL_US),
        Figure(f"rt_cycle_compute_on_time_us{suffix}", o["p50_us"], "us", p99=o["p99_us"],
               max=o["max_us"]),
        Figure(f"rt_cycles_behind_pct{suffix}",
               100.0 * (c["count"] - o["count"]) / max(1, c["count"]), "%"),
        Figure(f"rt_overruns{suffix}", float(t["overruns"]), "cycles"),
        Figure(f"rt_dropped_samples{suffix}", float(t["dropped_samples"]), "samples"),
        Figure(f"rt_warm_ups_pct{suffix}", 100.0 * t["warm_ups"] / max(1, t["cycles"]), "%"),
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
        *_wake_figures(wake_penalty()),
        *_stall_figures(machine_stalls()),
        *_rt_figures(realtime_timing(seconds)),
        *_rt_figures(realtime_timing(seconds, "live"), "_monitor"),
        *_rt_figures(realtime_timing(seconds, "stalled"), "_stalled_monitor"),
        *_rt_figures(realtime_timing(seconds, warm_up=False), "_no_warm_up"),
        *_rt_figures(realtime_timing(seconds, spin_us=1000.0), "_busy_wait"),
    ]
