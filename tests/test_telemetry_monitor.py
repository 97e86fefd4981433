"""The monitor: its state model rendering real received data, liveliness, staleness, CLI."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest
from rich.console import Console

from learig.telemetry import CORNERS, TelemetryPublisher
from learig.telemetry.config import free_port
from learig.telemetry.monitor import Monitor, MonitorState

from .polling import wait

RIG = "t2"


def text(state: MonitorState, now=None) -> str:
    console = Console(width=130, record=True, file=open("/dev/null", "w"))  # noqa: SIM115
    console.print(state.render(now))
    return console.export_text()


def plant_state(t: float) -> dict:
    out = {f"{q}_{c}": 0.0 for q in ("x2", "force", "demand", "body_accel") for c in CORNERS}
    out.update(x2_FL=0.061, force_FR=-4600.0, demand_FR=-4700.0, body_accel=0.42, roll=1.75,
               pitch=-0.3, heave=0.004, lat_accel=3.2, speed=20.0)
    return out


@pytest.fixture
def port():
    return free_port()


def test_renders_real_received_data(port):
    with TelemetryPublisher(RIG, "plant", port=port) as pub, Monitor(RIG, port=port) as mon:
        assert wait(lambda: pub.has_subscribers("plant/state"))
        pub.publish("plant/state", plant_state(1.0), 1.0)
        drive = {f"{q}_{c}": 0.0 for q in ("force", "current", "derate", "fault")
                 for c in CORNERS}
        drive.update({f"temp_{c}": 40.0 + i for i, c in enumerate(CORNERS)}, fault_RL=1,
                     derate_FR=1)
        pub.publish("drive/status", drive, 1.0)
        pub.publish("rig/health", {"cycles": 123456, "overruns": 2, "wake_p50_us": 11.0,
                                   "wake_p99_us": 47.0, "wake_max_us": 88.0,
                                   "compute_p99_us": 130.0, "dropped": 0, "can_timeouts": 0},
                    1.0)
        pub.publish("sequence/progress", {"step": "step_steer_40", "index": 3, "count": 5,
                                          "fraction": 0.6}, 1.0)
        pub.event("fault injected: CAN timeout FL", 1.0, level="warn")
        assert wait(lambda: len(mon.state.latest) == 5)
        out = text(mon.state)
    assert "LIVE" in out and "rig t2" in out and "plant up" in out
    assert "limits ±65 mm, ±5000 N" in out
    assert "+61.0 ( 94%)" in out          # FL travel against the 65 mm limit
    assert "-4600 ( 92%)" in out          # FR force against 5000 N
    assert "FAULT" in out and "DERATE" in out
    assert "123456" in out and "+1.75" in out and "+0.42" in out
    assert "step_steer_40" in out and "3/5" in out and "60%" in out
    assert "fault injected: CAN timeout FL" in out


def test_stale_detection_on_real_data(port):
    with TelemetryPublisher(RIG, "plant", port=port) as pub, \
            Monitor(RIG, port=port, stale_after=0.3) as mon:
        assert wait(lambda: pub.has_subscribers("plant/state"))
        pub.publish("plant/state", plant_state(0.0), 0.0)
        assert wait(lambda: mon.state.status() == "LIVE")
        assert "STALE" not in text(mon.state)
        assert wait(lambda: mon.state.status() == "STALE", 2.0)  # no sample for > 0.3 s
        out = text(mon.state)
        assert "STALE" in out and "no sample for" in out
        pub.publish("plant/state", plant_state(0.5), 0.5)
        assert wait(lambda: mon.state.status() == "LIVE")


def test_state_model_status_with_an_injected_clock():
    now = [100.0]
    st = MonitorState("r", stale_after=0.5, clock=lambda: now[0])
    assert st.status() == "WAITING" and "waiting for the rig" in text(st)
    st.ingest("plant/state", {"t": 0.0, "x2_FL": 0.0})
    now[0] += 0.4
    assert st.status() == "LIVE"
    now[0] += 0.2
    assert st.status() == "STALE" and st.is_stale("plant/state")
    assert not st.ingest_payload("learig/other/plant/state", b'{"t": 0}')  # another rig
    assert not st.ingest_payload("learig/r/plant/state", b"not json")
    assert not st.ingest_payload("learig/r/config", b"{}")
    st.set_alive("plant", False)
    assert st.status() == "DOWN" and "plant process gone" in text(st)
    st.set_alive("plant", True)
    assert st.restarts == 1


def test_liveliness_appears_and_disappears_and_a_restart_is_survived(port):
    with Monitor(RIG, port=port) as mon:  # waits: no rig yet
        time.sleep(0.2)
        assert mon.state.status() == "WAITING" and mon.state.alive == {}
        pub = TelemetryPublisher(RIG, "plant", port=port)
        assert wait(lambda: mon.state.alive.get("plant") is True, 10)
        seq = TelemetryPublisher(RIG, "sequence", port=port)  # a member, via the hub
        assert wait(lambda: mon.state.alive.get("sequence") is True)
        seq.close()
        assert wait(lambda: mon.state.alive.get("sequence") is False)
        pub.close()  # the plant goes away
        assert wait(lambda: mon.state.alive.get("plant") is False)
        assert mon.state.status() == "DOWN"
        pub = TelemetryPublisher(RIG, "plant", port=port)  # and comes back
        try:
            assert wait(lambda: mon.state.alive.get("plant") is True, 10)
            assert wait(lambda: pub.has_subscribers("plant/state"), 10)
            pub.publish("plant/state", plant_state(0.0), 0.0)
            assert wait(lambda: mon.state.status() == "LIVE")
            assert mon.state.restarts == 1
        finally:
            pub.close()


_PLANT = """
import sys, time
from learig.telemetry import TelemetryPublisher
p = TelemetryPublisher("t2", "plant", port=int(sys.argv[1]))
print("up", flush=True)
k = 0
while True:
    p.publish("plant/state", {"x2_FL": 0.01, "roll": 0.5}, k * 1e-3)
    k += 10
    time.sleep(0.01)
"""


def test_a_killed_plant_process_is_seen_going_down(port):
    with Monitor(RIG, port=port) as mon:
        child = subprocess.Popen([sys.executable, "-c", _PLANT, str(port)],
                                 stdout=subprocess.PIPE, text=True)
        try:
            assert child.stdout.readline().strip() == "up"
            assert wait(lambda: mon.state.status() == "LIVE", 10)
            assert mon.state.alive == {"plant": True}
            child.kill()  # SIGKILL: no goodbye, the link drop withdraws the token
            child.wait(5)
            assert wait(lambda: mon.state.alive.get("plant") is False, 5)
            assert mon.state.status() == "DOWN"
        finally:
            if child.poll() is None:
                child.kill()
                child.wait()


def test_learig_monitor_once_prints_a_frame(port, tmp_path):
    cfg = tmp_path / "zenoh.json5"
    cfg.write_text('{mode: "peer", listen: {endpoints: []}, '
                   f'connect: {{endpoints: ["tcp/127.0.0.1:{port}"]}}, '
                   'scouting: {multicast: {enabled: false}, gossip: {enabled: false}}}')
    child = subprocess.Popen([sys.executable, "-c", _PLANT, str(port)],
                             stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "up"
        r = subprocess.run([sys.executable, "-m", "learig", "monitor", "--rig", RIG, "--once",
                            "--zenoh-config", str(cfg), "--duration", "10"],
                           capture_output=True, text=True, timeout=60)
    finally:
        child.kill()
        child.wait()
    assert r.returncode == 0, r.stderr
    assert "LIVE" in r.stdout and "rig t2" in r.stdout and "+10.0" in r.stdout
    assert f"connect tcp/127.0.0.1:{port}" in r.stdout


def test_learig_monitor_once_without_a_rig_says_waiting(port):
    r = subprocess.run([sys.executable, "-m", "learig", "monitor", "--rig", RIG, "--once",
                        "--port", str(port), "--duration", "0.5"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and "WAITING" in r.stdout
