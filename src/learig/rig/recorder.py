"""The recorder process: telemetry off the real-time loop.

The plant loop pushes one record per cycle into a shared-memory ring
(:class:`~learig.plant_rt.ring.SampleRing`); this process (``multiprocessing``
spawn, so it has its own interpreter and GIL) drains the ring in batches and
publishes decimated telemetry on Zenoh (:class:`~learig.telemetry.TelemetryPublisher`,
congestion control DROP). A slow, stalled or killed monitor therefore costs
the loop nothing but the ring push; a stalled recorder only fills its ring,
whose drops are counted apart from the rig's own samples.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
import time
from typing import Any

import numpy as np

from learig.plant_rt.loop import RECORD_FIELDS
from learig.plant_rt.ring import SampleRing

#: Seconds between drains of the ring.
POLL_S = 0.01


class RingTee:
    """Push each record into the rig's ring and the recorder's (``push`` like a ring).

    The primary's result is returned: a drop there breaks the timing contract;
    a drop in the secondary (a recorder that fell behind) is only counted.
    """

    __slots__ = ("primary", "secondary", "secondary_dropped")

    def __init__(self, primary: SampleRing, secondary: SampleRing) -> None:
        self.primary = primary
        self.secondary = secondary
        self.secondary_dropped = 0

    def push(self, values: list[float] | tuple[float, ...]) -> bool:
        """Write the record to both rings."""
        if not self.secondary.push(values):
            self.secondary_dropped += 1
        return self.primary.push(values)


class HealthWindow:
    """The ``rig/health`` figures from the cycle records, as the recorder drains them.

    ``cycles`` and ``overruns`` count from the start of the run, the percentiles cover the
    records since the last :meth:`summary`. An overrun is what the real-time clock counts:
    a cycle whose start after its deadline (``wakeup_us``) plus its compute time (the
    next record's ``compute_us``) exceeds the period, so the last record waits for the
    next batch. ``dropped`` is the records the recorder's ring dropped (telemetry that
    fell behind; the rig's own records are counted in its timing).

    Parameters
    ----------
    period_us : float
        The loop's period, us.
    """

    _WAKE = RECORD_FIELDS.index("wakeup_us")
    _COMPUTE = RECORD_FIELDS.index("compute_us")
    _TIMEOUTS = RECORD_FIELDS.index("demand_timeouts")

    def __init__(self, period_us: float = 1000.0) -> None:
        self.period_us = period_us
        self.cycles = 0
        self.overruns = 0
        self._pending_wake: float | None = None  # the last record's, awaiting its compute
        self._window: list[np.ndarray] = []
        self._can_timeouts = 0

    def add(self, rows: np.ndarray) -> None:
        """Take a batch of records (oldest first)."""
        if rows.shape[0] == 0:
            return
        wake, comp = rows[:, self._WAKE], rows[:, self._COMPUTE]
        if self._pending_wake is not None and self._pending_wake + comp[0] > self.period_us:
            self.overruns += 1
        self.overruns += int(np.count_nonzero(wake[:-1] + comp[1:] > self.period_us))
        self._pending_wake = float(wake[-1])
        self.cycles += rows.shape[0]
        self._window.append(rows[:, [self._WAKE, self._COMPUTE]])
        self._can_timeouts = int(rows[-1, self._TIMEOUTS])

    def summary(self, dropped: int = 0) -> dict[str, Any]:
        """The ``rig/health`` sample now (``dropped``: the recorder ring's drops); starts a
        new window."""
        out: dict[str, Any] = {"cycles": self.cycles, "overruns": self.overruns,
                               "dropped": int(dropped), "can_timeouts": self._can_timeouts}
        if self._window:
            w = np.concatenate(self._window)
            self._window = []
            out.update(wake_p50_us=float(np.percentile(w[:, 0], 50)),
                       wake_p99_us=float(np.percentile(w[:, 0], 99)),
                       wake_max_us=float(np.max(w[:, 0])),
                       compute_p99_us=float(np.percentile(w[:, 1], 99)))
        return out


def recorder_main(ring_name: str, rig_id: str, port: int, stop: Any, ready: Any,
                  failed: Any, avoid_cpu: int | None = None, period: float = 1e-3) -> None:
    """Body of the recorder process: drain the ring, publish telemetry, until ``stop``.

    Parameters
    ----------
    ring_name : str
        Shared-memory name of the recorder's ring.
    rig_id : str
        Rig id of the key space.
    port : int
        Hub port on 127.0.0.1.
    stop, ready, failed : multiprocessing.Event
        Set by the rig to stop; set here once publishing, or when Zenoh failed.
    avoid_cpu : int or None
        The loop's CPU: run on the others.
    period : float
        The loop's period, s (what an overrun is judged by).
    """
    from learig.errors import TelemetryError
    from learig.telemetry import TelemetryPublisher

    if avoid_cpu is not None:
        others = os.sched_getaffinity(0) - {avoid_cpu}
        if others:  # on a single CPU there is nowhere else to go
            # Every thread there is now (numpy's pool came with the imports); the ones
            # Zenoh starts below inherit it.
            for tid in os.listdir("/proc/self/task"):
                os.sched_setaffinity(int(tid), others)

    ring = SampleRing(len(RECORD_FIELDS), name=ring_name)
    try:
        pub = TelemetryPublisher(rig_id, "plant", port=port)
    except TelemetryError as err:
        print(f"learig recorder: {err}", file=sys.stderr)
        failed.set()
        ring.close()
        return
    ready.set()
    health = HealthWindow(period * 1e6)
    last_health = 0.0
    try:
        while not stop.is_set():
            rows = ring.pop_all()
            if rows.size:
                health.add(rows)
                for row in rows:
                    t = float(row[0])
                    if pub.due("plant/state", t):
                        pub.publish("plant/state", dict(zip(RECORD_FIELDS, row.tolist(),
                                                            strict=True)), t)
                t = float(rows[-1, 0])
                if t - last_health >= 0.1:
                    pub.publish("rig/health", health.summary(ring.dropped), t)
                    last_health = t
            else:
                time.sleep(POLL_S)
    finally:
        pub.close()
        ring.close()


class Recorder:
    """The recorder process and its ring, owned by the rig.

    Parameters
    ----------
    rig_id : str
        Rig id (telemetry key space).
    port : int
        Zenoh hub port on 127.0.0.1.
    capacity : int
        Records the recorder's ring holds (default 8 s at 1 kHz).
    avoid_cpu : int or None
        A CPU the recorder keeps off (the real-time loop's).
    period : float
        The loop's period, s.
    """

    def __init__(self, rig_id: str, port: int = 7447, capacity: int = 8192,
                 avoid_cpu: int | None = None, period: float = 1e-3) -> None:
        self.ring = SampleRing(len(RECORD_FIELDS), capacity=capacity)
        ctx = mp.get_context("spawn")
        self._stop = ctx.Event()
        self._ready = ctx.Event()
        self._failed = ctx.Event()
        self.port = port
        self.process = ctx.Process(target=recorder_main, name="learig-recorder",
                                   args=(self.ring.name, rig_id, port, self._stop, self._ready,
                                         self._failed, avoid_cpu, period), daemon=True)

    def start(self, timeout: float = 30.0) -> None:
        """Start the process and wait until it publishes.

        Raises
        ------
        TelemetryError
            When the Zenoh session cannot open (the port is taken, a bad config).
        """
        from learig.errors import TelemetryError

        self.process.start()
        deadline = time.monotonic() + timeout
        while not (self._ready.is_set() or self._failed.is_set()):
            if time.monotonic() > deadline or not self.process.is_alive():
                break
            time.sleep(0.01)
        if not self._ready.is_set():
            self.stop()
            raise TelemetryError(f"the telemetry recorder could not publish on "
                                 f"tcp/127.0.0.1:{self.port} (see its message above)")

    def stop(self, timeout: float = 10.0) -> None:
        """Let it drain and stop, then free the ring."""
        self._stop.set()
        self.process.join(timeout)
        if self.process.is_alive():
            self.process.kill()
        self.ring.close()
