"""Telemetry figures: end-to-end latency over loopback and the publisher's cost per cycle.

``telemetry_latency_us``: publish -> receive, a subscriber in another process
on 127.0.0.1 (one Zenoh hop, TCP loopback); the sample carries its send time
on the system-wide monotonic clock. Median, p99 and max over the samples.

``telemetry_cycle_cost_us``: the publisher's own cost per 1 kHz plant cycle,
as the telemetry side of the plant would pay it: each cycle offers a plant
state sample (the loop's 54-field record), a drive status and a health
sample at the default rates (100, 100 and 10 Hz), with a monitor connected.
The median is the calling thread's CPU time per cycle over batches of 1000
cycles (so it includes the encode and put of every cycle that sends, and not
the time other processes take the CPU on a shared machine), the median over
batches; p99 and max are wall-clock times of single cycles (the cycles that
send, and any preemption).

``telemetry_cycle_cost_stopped_us`` and ``telemetry_cycle_cost_killed_us``: the
same cost per cycle with a monitor process that is SIGSTOPped (a hung monitor: its
socket stops reading, and its buffers and Zenoh's queues were filled first with
~80 MB of events), then with that monitor killed; target 5 us as above.

``telemetry_stalled_publish_us``: the wall-clock time of one publish of a ~4 kB
event while a subscriber is stuck in its callback (its queue full, DROP dropping):
median, p99 and max over 30 000 publishes.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np

from learig.benchmarks import Figure
from learig.telemetry import CORNERS, TelemetryPublisher
from learig.telemetry.config import default_config, free_port
from learig.telemetry.session import open_session

_RIG = "bench"
_BATCH = 1000


def plant_sample() -> dict[str, float]:
    """A plant-state sample shaped like the plant loop's cycle record (54 floats)."""
    out: dict[str, float] = {"safe": 0.0, "wakeup_us": 12.5, "compute_us": 85.0,
                             "e2e_failures": 0.0, "demand_timeouts": 0.0}
    rng = np.random.default_rng(1)
    for c in CORNERS:
        for n in ("x1", "x2", "x3", "x4", "force", "demand", "body_accel", "wheel_accel"):
            out[f"{n}_{c}"] = float(rng.normal())
    out.update(roll=0.8, roll_rate=0.1, pitch=0.2, heave=0.004, lat_accel=1.5, speed=20.0)
    return out


def _drive_sample() -> dict[str, float]:
    out: dict[str, float] = {}
    for c in CORNERS:
        out.update({f"force_{c}": 512.0, f"current_{c}": 3.2, f"temp_{c}": 41.5,
                    f"derate_{c}": 0, f"fault_{c}": 0})
    return out


def _health_sample() -> dict[str, float]:
    return {"cycles": 0, "overruns": 0, "wake_p50_us": 14.0, "wake_p99_us": 48.0,
            "wake_max_us": 95.0, "compute_p99_us": 120.0, "dropped": 0, "can_timeouts": 0}


def _subscriber(port: int) -> None:
    """Child process: receive until stdin closes, then print the latencies (us) as JSON."""
    lat: list[float] = []
    session = open_session(default_config("monitor", port), "the latency subscriber")

    def on_sample(sample: object) -> None:
        now = time.monotonic_ns()
        sent = json.loads(sample.payload.to_bytes()).get("sent_ns")  # type: ignore[attr-defined]
        if sent is not None:
            lat.append((now - sent) / 1e3)

    sub = session.declare_subscriber(f"learig/{_RIG}/**", on_sample)
    print("ready", flush=True)
    sys.stdin.read()  # the parent closes stdin when it is done
    sub.undeclare()
    session.close()
    print(json.dumps(lat), flush=True)


def _wait_matching(pub: TelemetryPublisher, stream: str, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pub.has_subscribers(stream):
            return True
        time.sleep(0.01)
    return False


def cycle_costs(pub: TelemetryPublisher, cycles: int, t0: float = 0.0,
                dt: float = 1e-3) -> tuple[list[float], np.ndarray]:
    """Publish ``cycles`` plant cycles back to back; per-batch mean and per-cycle costs.

    Parameters
    ----------
    pub : TelemetryPublisher
        The publisher (default rates are what a plant pays).
    cycles : int
        Number of cycles, a multiple of 1000 for whole batches.
    t0 : float
        Plant time of the first cycle, s.
    dt : float
        Cycle period, s.

    Returns
    -------
    batch_means : list of float
        Calling-thread CPU time per cycle of each batch of 1000 cycles, µs.
    per_cycle : numpy.ndarray
        Wall-clock cost of every single cycle, µs.
    """
    state, drive, health = plant_sample(), _drive_sample(), _health_sample()
    per = np.empty(cycles)
    clock, cpu = time.perf_counter_ns, time.thread_time_ns
    publish = pub.publish
    cpu_marks = []
    for k in range(cycles):
        if k % _BATCH == 0:
            cpu_marks.append(cpu())
        t = t0 + k * dt
        a = clock()
        state["x2_FL"] = t  # a changing value, as in a run
        publish("plant/state", state, t)
        publish("drive/status", drive, t)
        health["cycles"] = k
        publish("rig/health", health, t)
        per[k] = clock() - a
    cpu_marks.append(cpu())
    per /= 1e3
    n = cycles // _BATCH
    means = [(cpu_marks[i + 1] - cpu_marks[i]) / 1e3 / _BATCH for i in range(n)]
    return means, per


def _event_flood(pub: TelemetryPublisher, count: int) -> np.ndarray:
    """Publish ``count`` ~4 kB events back to back; wall-clock time of each, us."""
    big = {f"f{i}": float(i) for i in range(200)}
    per = np.empty(count)
    clock = time.perf_counter_ns
    for k in range(count):
        a = clock()
        pub.publish("sequence/events", big, 0.0)  # never decimated
        per[k] = clock() - a
    return per / 1e3


def stalled_publish_us(count: int = 30000) -> np.ndarray:
    """Per-publish wall-clock times (us) of ``count`` ~4 kB events while a subscriber
    is stuck in its first callback (see ``telemetry_stalled_publish_us``)."""
    port = free_port()
    release = threading.Event()
    with TelemetryPublisher(_RIG, "plant", port=port) as pub:
        session = open_session(default_config("monitor", port), "the stalled subscriber")
        try:
            session.declare_subscriber(f"learig/{_RIG}/**", lambda _s: release.wait(120))
            _wait_matching(pub, "sequence/events")
            return _event_flood(pub, count)
        finally:
            release.set()
            session.close()


def stopped_and_killed_costs(cycles: int) -> tuple[list[float], list[float]]:
    """Per-batch cycle costs (as :func:`cycle_costs`) with a SIGSTOPped monitor process
    whose buffers are full, then with it killed."""
    port = free_port()
    with TelemetryPublisher(_RIG, "plant", port=port) as pub:
        child = subprocess.Popen(
            [sys.executable, "-m", "learig.benchmarks.telemetry", str(port)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        try:
            assert child.stdout is not None
            child.stdout.readline()  # "ready"
            _wait_matching(pub, "plant/state")
            os.kill(child.pid, signal.SIGSTOP)
            _event_flood(pub, 20000)  # ~80 MB: socket buffers and queues are full
            stopped, _ = cycle_costs(pub, cycles, t0=10.0)
            os.kill(child.pid, signal.SIGKILL)
            child.wait(30)
            killed, _ = cycle_costs(pub, cycles, t0=20.0 + cycles * 1e-3)
        finally:
            if child.poll() is None:
                child.kill()
                child.wait()
    return stopped, killed


def run(repeat: int = 3) -> list[Figure]:
    """The telemetry figures (see the module docstring)."""
    port = free_port()
    count = 300 * max(1, repeat)
    with TelemetryPublisher(_RIG, "plant", port=port) as pub:
        child = subprocess.Popen(
            [sys.executable, "-m", "learig.benchmarks.telemetry", str(port)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        try:
            assert child.stdout is not None
            child.stdout.readline()  # "ready"
            _wait_matching(pub, "sequence/events")
            # Latency: one event-sized sample every 2 ms (events are never decimated).
            for _ in range(count):
                pub.publish("sequence/events", {"text": "latency", "level": "debug",
                                                "sent_ns": time.monotonic_ns()}, 0.0)
                time.sleep(0.002)
            time.sleep(0.1)
            # Cycle cost with the monitor connected and receiving.
            means, per = cycle_costs(pub, _BATCH * 5 * max(1, repeat), t0=10.0)
            out, _ = child.communicate("", timeout=30)
            lat = np.asarray(json.loads(out.strip().splitlines()[-1]))
        finally:
            if child.poll() is None:
                child.kill()
                child.wait()
    stopped, killed = stopped_and_killed_costs(_BATCH * 3 * max(1, repeat))
    stalled = stalled_publish_us()
    return [
        Figure("telemetry_latency_us", float(np.median(lat)), "us",
               p99=float(np.percentile(lat, 99)), max=float(lat.max())),
        Figure("telemetry_cycle_cost_us", float(np.median(means)), "us", target=5.0,
               p99=float(np.percentile(per, 99)), max=float(per.max())),
        Figure("telemetry_cycle_cost_stopped_us", float(np.median(stopped)), "us",
               target=5.0, max=float(max(stopped))),
        Figure("telemetry_cycle_cost_killed_us", float(np.median(killed)), "us",
               target=5.0, max=float(max(killed))),
        Figure("telemetry_stalled_publish_us", float(np.median(stalled)), "us",
               p99=float(np.percentile(stalled, 99)), max=float(stalled.max())),
    ]


if __name__ == "__main__":
    _subscriber(int(sys.argv[1]))
