"""Soak: a long real-time run with the emulated drive; overruns, dropped samples, memory.

``learig bench --soak`` (or ``--suite soak``); not in the default suite and not in the
test suite. The rig runs in real time at 1 kHz, the emulated drive in-process, active
ride control on an ISO 8608 class-B road (driven again from its start every minute), for
``LEARIG_SOAK_SECONDS`` (default 1800 s, 30 minutes; ``learig bench --soak-seconds``
sets it). The rig keeps no cycle records (``keep_records=False``, as ``learig plant``
runs), so the memory figure is the loop's own growth, not the run's record store.
Telemetry runs as the rig's default for the real-time clock
(on; ``LEARIG_SOAK_TELEMETRY=0`` turns it off).

Figures:

``soak_seconds``
    Run time soaked, s.
``soak_overruns``, ``soak_overrun_share_pct``
    Cycles that ended after their deadline, and their share of all cycles.
``soak_skipped_cycles``
    Cycles the real-time clock gave up (a stall longer than its catch-up).
``soak_dropped_samples``
    Cycle records the sample ring had no room for.
``soak_wakeup_latency_us``, ``soak_cycle_compute_us``
    Median, p99 and max over the run.
``soak_safe_trips``
    Times the rig went to its safe state (a VM stall past the demand timeout); each is
    re-armed and counted.
``soak_memory_growth_mb``
    Resident memory at the end minus after the first tenth of the run (warm-up), MiB.
"""

from __future__ import annotations

import os
import time

from learig.benchmarks import Figure
from learig.rig.api import Rig, RigConfig

#: Default soak length, s (30 minutes).
DEFAULT_SECONDS = 1800.0


def soak_seconds() -> float:
    """The soak length: ``LEARIG_SOAK_SECONDS`` or :data:`DEFAULT_SECONDS`, s."""
    return float(os.environ.get("LEARIG_SOAK_SECONDS", DEFAULT_SECONDS))


def rss_mb() -> float:
    """Resident set size of this process, MiB (``/proc/self/statm``; 0 where absent)."""
    try:
        with open("/proc/self/statm") as f:
            pages = int(f.read().split()[1])
    except (OSError, ValueError, IndexError):
        return 0.0
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def soak(seconds: float, telemetry: bool | None = None) -> dict[str, float]:
    """Run the rig in real time for ``seconds``; the soak figures (see the module docstring)."""
    port = 7447
    if telemetry is None or telemetry:
        from learig.telemetry.config import free_port

        port = free_port()
    rig = Rig(RigConfig(clock="realtime", seed=1, rig_id="soak", telemetry=telemetry,
                        telemetry_port=port, keep_records=False))
    rig.start()
    trips = 0
    rss_warm = None
    try:
        rig.set_mode("active")
        t_wall = time.monotonic()
        done = 0.0
        last_road = 0.0
        while done < seconds - 1e-9:
            step = min(1.0, seconds - done)
            rig.advance(step)
            done += step
            if rig.safe:  # a stall past the demand timeout: count, re-arm, go on
                trips += 1
                rig.rearm()
            if done - last_road >= 60.0:
                rig.set_road(rig.profile)
                last_road = done
            if rss_warm is None and done >= 0.1 * seconds:
                rss_warm = rss_mb()
        wall = time.monotonic() - t_wall
        t = rig.timing()
    finally:
        rig.stop()
    cycles = max(1, int(t["cycles"]))
    return {"seconds": done, "wall_s": wall, "cycles": cycles, "overruns": t["overruns"],
            "skipped_cycles": t.get("skipped_cycles", 0), "dropped": t["dropped_samples"],
            "wakeup": t["wakeup_latency"], "compute": t["compute"], "trips": trips,
            "memory_growth_mb": rss_mb() - (rss_warm if rss_warm is not None else rss_mb())}


def run(repeat: int = 1) -> list[Figure]:
    """The soak figures (one run whatever ``repeat``: it is long)."""
    env = os.environ.get("LEARIG_SOAK_TELEMETRY")
    s = soak(soak_seconds(), telemetry=None if env is None else env not in ("0", ""))
    w, c = s["wakeup"], s["compute"]
    return [
        Figure("soak_seconds", s["seconds"], "s"),
        Figure("soak_overruns", float(s["overruns"]), "cycles"),
        Figure("soak_overrun_share_pct", 100.0 * s["overruns"] / s["cycles"], "%",
               target=1.0),
        Figure("soak_skipped_cycles", float(s["skipped_cycles"]), "cycles"),
        Figure("soak_dropped_samples", float(s["dropped"]), "samples"),
        Figure("soak_wakeup_latency_us", w["p50_us"], "us", p99=w["p99_us"], max=w["max_us"]),
        Figure("soak_cycle_compute_us", c["p50_us"], "us", target=250.0, p99=c["p99_us"],
               max=c["max_us"]),
        Figure("soak_safe_trips", float(s["trips"]), "trips"),
        Figure("soak_memory_growth_mb", s["memory_growth_mb"], "MiB"),
    ]
