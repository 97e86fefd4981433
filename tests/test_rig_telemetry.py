"""The rig's telemetry: a recorder process publishes what the loop records; monitors
come and go without touching the loop."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from learig.rig.api import Rig, RigConfig
from learig.telemetry import TelemetryPublisher
from learig.telemetry.codec import decode
from learig.telemetry.config import default_config, free_port
from learig.telemetry.session import open_session

from .polling import run_until, wait


def _connected(pid: int, port: int) -> bool:
    """Whether process ``pid`` holds an established TCP connection to 127.0.0.1:``port``."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    for line in Path(f"/proc/{pid}/net/tcp").read_text().splitlines()[1:]:
        f = line.split()
        if f[9] in inodes and f[3] == "01" and f[2] == f"0100007F:{port:04X}":
            return True
    return False


def _sent_times(times) -> list[float]:
    """The plant-state times a publisher sends of records at ``times``, decided by a
    publisher's own decimation (one of its own, on a port of its own, as the recorder
    offers them)."""
    out = []
    with TelemetryPublisher("oracle", "plant", port=free_port()) as pub:
        for t in times:
            if pub.due("plant/state", t) and pub.publish("plant/state", {}, t):
                out.append(t)
    return out


def test_three_monitors_receive_the_runs_telemetry_and_a_killed_one_changes_nothing():
    port = free_port()
    rig = Rig(RigConfig(clock="realtime", rig_id="telem", telemetry=True, telemetry_port=port))
    rig.start()
    sessions, got = [], [[], [], []]  # the plant time of each sample each monitor got
    try:
        assert rig.recorder is not None, rig.warnings
        for i in range(3):
            s = open_session(default_config("monitor", port))
            s.declare_subscriber("learig/telem/plant/state",
                                 lambda smp, i=i: got[i].append(
                                     decode(smp.payload.to_bytes())["t"]))
            sessions.append(s)
        # A fourth monitor in its own process, killed mid-run: connected before the run
        # (the loop's clock starts with the first advance, so waiting here stalls nothing).
        mon = subprocess.Popen([sys.executable, "-m", "learig", "monitor", "--rig", "telem",
                                "--port", str(port), "--duration", "300"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        assert wait(lambda: mon.poll() is None and _connected(mon.pid, port), 60)
        rig.set_mode("active")
        # Until every monitor hears the stream (its subscription is through the hub): the
        # samples after this are the run's, and each monitor must get every one of them.
        assert run_until(lambda: all(got), lambda: rig.advance(0.05), 60)
        start = float(rig.records()[-1, 0])
        rig.advance(1.5)
        mon.kill()
        mon.wait(timeout=30)
        rig.advance(1.5)
        health = rig.health()
        sent = _sent_times(rig.records()[:, 0].tolist())
        # everything recorded is in the recorder's ring: the last sample reaches them all
        assert wait(lambda: all(c[-1] == sent[-1] for c in got), 60)
    finally:
        rig.stop()
        for s in sessions:
            s.close()
    t = health["timing"]
    assert t["cycles"] >= 3000 and t["dropped_samples"] == 0
    # 100 Hz decimation of the 3 s of plant state: every 10th cycle, 300 samples (a
    # stall past the catch-up limit skips cycles: a sample at most every 10 ms of plant
    # time, and at least one every 10 cycles run)
    run = [x for x in sent if x > start]
    gaps = np.diff(run)
    assert len(run) >= 300 and gaps.min() > 0.01 - 1e-6
    if t["skipped_cycles"] == 0:
        assert len(run) == 300 and np.allclose(gaps, 0.01)
    # each monitor got all of it, before the kill and after
    for c in got:
        assert [x for x in c if x > start] == run


def test_telemetry_is_off_in_virtual_time_by_default():
    rig = Rig(RigConfig(rig_id="notelem"))
    rig.start()
    try:
        assert rig.recorder is None
    finally:
        rig.stop()


def test_recorder_stops_with_the_rig():
    port = free_port()
    rig = Rig(RigConfig(rig_id="telem2", telemetry=True, telemetry_port=port))
    rig.start()
    proc = rig.recorder.process
    rig.advance(0.2)
    rig.stop()
    assert wait(lambda: not proc.is_alive(), 60)


_PINNED = """
import json, os
from learig.rig.api import Rig, RigConfig
from learig.telemetry.config import free_port

if __name__ == "__main__":
    cpu = max(os.sched_getaffinity(0))
    rig = Rig(RigConfig(clock="realtime", rig_id="pinned", telemetry=True,
                        telemetry_port=free_port(), cpu=cpu, spin_us=1000.0))
    rig.start()
    try:
        rig.set_mode("active")
        rig.advance(0.3)
        pid = rig.recorder.process.pid
        rec = sorted({c for t in os.listdir(f"/proc/{pid}/task")
                      for c in os.sched_getaffinity(int(t))})
        print(json.dumps({"cpu": cpu, "loop": sorted(os.sched_getaffinity(0)), "recorder": rec,
                          "threads": len(os.listdir(f"/proc/{pid}/task")),
                          "spin_ns": rig.loop.clock._spin_ns, "warnings": rig.warnings,
                          "cycles": rig.health()["timing"]["cycles"]}))
    finally:
        rig.stop()
"""


def test_realtime_loop_pinned_to_a_cpu_keeps_the_recorder_off_it(tmp_path):
    """``cpu``: the loop on its (isolated) core, the recorder and every Zenoh thread of it
    on the others; ``spin_us`` reaches the clock. In a process of its own: pinning and
    SCHED_FIFO must not leak into the test session."""
    import json

    script = tmp_path / "pinned.py"
    script.write_text(_PINNED)
    r = json.loads(subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                                  timeout=120, check=True).stdout.splitlines()[-1])
    cpu = r["cpu"]
    assert r["loop"] == [cpu] and not any("affinity" in w for w in r["warnings"])
    assert r["threads"] > 1  # Zenoh's threads are counted too
    if cpu > 0:  # more than one CPU: the recorder is elsewhere
        assert cpu not in r["recorder"] and r["recorder"]
    assert r["spin_ns"] == 1_000_000 and r["cycles"] >= 300


def test_rig_config_refuses_a_bad_cpu_or_spin():
    import pytest

    from learig.errors import ConfigError

    with pytest.raises(ConfigError, match="cpu"):
        RigConfig(cpu=-1)
    with pytest.raises(ConfigError, match="spin_us"):
        RigConfig(spin_us=float("nan"))


def test_the_health_window_counts_overruns_as_the_clock_does():
    """``rig/health`` from the records alone: a real-time clock through a stall (its
    cycles run behind, overrunning), its records made as the loop makes them, drained in
    uneven batches: the same overruns as the clock's own counter, from the start."""
    import numpy as np

    from learig.plant_rt.clock import RealtimeClock
    from learig.plant_rt.loop import RECORD_FIELDS
    from learig.rig.recorder import HealthWindow

    wake, comp = RECORD_FIELDS.index("wakeup_us"), RECORD_FIELDS.index("compute_us")
    c = RealtimeClock(1e-3)
    c.start()
    rows = []
    stalled = False
    while c.cycle < 120:
        for _ in range(c.wait()):
            row = np.zeros(len(RECORD_FIELDS))
            # as the loop: this cycle's start after its deadline, the previous compute time
            row[wake], row[comp] = c.last_wakeup_us, c.last_compute_us
            rows.append(row)
            c.end_cycle()
        if c.cycle >= 40 and not stalled:
            stalled = True
            time.sleep(0.015)  # the next cycles run behind: each ends past its next deadline
    last = np.zeros(len(RECORD_FIELDS))
    last[comp] = c.last_compute_us  # the next record carries the last cycle's compute time
    records = np.array([*rows, last])
    assert c.timing.counters.overruns >= 14
    h = HealthWindow(1000.0)
    h.add(records[:7])
    first = h.summary(dropped=3)
    assert first["cycles"] == 7 and first["dropped"] == 3 and "wake_p99_us" in first
    for a, b in ((7, 50), (50, 51), (51, 100), (100, len(records))):
        h.add(records[a:b])
    s = h.summary()
    assert s["overruns"] == c.timing.counters.overruns
    assert s["cycles"] == len(records)
    assert s["wake_max_us"] == records[7:, wake].max()  # this window only
    assert "wake_p99_us" not in h.summary()  # nothing since
