"""The rig's telemetry: a recorder process publishes what the loop records; monitors
come and go without touching the loop."""

from __future__ import annotations

import subprocess
import sys
import time

from learig.rig.api import Rig, RigConfig
from learig.telemetry.config import default_config, free_port
from learig.telemetry.session import open_session


def test_three_monitors_receive_the_runs_telemetry_and_a_killed_one_changes_nothing():
    port = free_port()
    rig = Rig(RigConfig(clock="realtime", rig_id="telem", telemetry=True, telemetry_port=port))
    rig.start()
    sessions, counts = [], [[], [], []]
    try:
        for i in range(3):
            s = open_session(default_config("monitor", port))
            s.declare_subscriber("learig/telem/plant/state", lambda smp, i=i: counts[i].append(1))
            sessions.append(s)
        # A fourth monitor in its own process, killed mid-run.
        mon = subprocess.Popen([sys.executable, "-m", "learig", "monitor", "--rig", "telem",
                                "--port", str(port), "--duration", "30"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        rig.set_mode("active")
        rig.advance(1.5)
        mon.kill()
        mon.wait(timeout=10)
        rig.advance(1.5)
        health = rig.health()
    finally:
        rig.stop()
        for s in sessions:
            s.close()
    t = health["timing"]
    assert t["cycles"] >= 3000 and t["dropped_samples"] == 0
    # 100 Hz decimation of 3 s of plant state: each monitor got the stream.
    for c in counts:
        assert 150 <= len(c) <= 320, len(c)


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
    deadline = time.monotonic() + 10
    while proc.is_alive() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not proc.is_alive()
