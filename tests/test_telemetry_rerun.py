"""Rerun views: .rrd files written live and from evidence, read back with the rerun SDK."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest
import rerun as rr
from rerun.chunk import RrdReader

from learig.telemetry import CORNERS
from learig.telemetry.config import free_port
from learig.telemetry.rerun_view import (
    APP_ID,
    close_recording,
    entity_of,
    log_records,
    open_recording,
)

PINNED_RERUN = "0.41.0"


def entities(path) -> set[str]:
    reader = RrdReader(path)
    assert [r.application_id for r in reader.recordings()] == [APP_ID]
    assert reader.blueprints(), "the learig blueprint is stored with the recording"
    return {c.entity_path for c in reader.stream().to_chunks()}


def test_rerun_sdk_is_the_pinned_version():
    assert rr.__version__ == PINNED_RERUN


def test_entity_mapping():
    assert entity_of("plant/state", "x2_FL") == "/corners/FL/travel"
    assert entity_of("plant/state", "demand_RR") == "/corners/RR/force/demand"
    assert entity_of("plant/state", "force_RR") == "/corners/RR/force/plant"
    assert entity_of("drive/status", "force_RR") == "/corners/RR/force/drive"
    assert entity_of("drive/status", "temp_FL") == "/corners/FL/drive/temp"
    assert entity_of("plant/state", "roll") == "/body/roll"
    assert entity_of("plant/state", "wakeup_us") == "/plant/wakeup_us"
    assert entity_of("rig/health", "wake_p99_us") == "/health/wake_p99_us"


def test_log_records_writes_the_expected_entities(tmp_path):
    records = []
    for k in range(2000):
        t = k * 1e-3
        state = {f"{q}_{c}": 0.001 * k for q in ("x2", "force", "demand") for c in CORNERS}
        state.update(roll=0.5, pitch=0.1, heave=0.002, body_accel=0.3)
        records.append((t, "plant/state", state))
        if k % 10 == 0:
            records.append((t, "drive/status", {f"force_{c}": 1.0 for c in CORNERS}))
        if k % 100 == 0:
            records.append((t, "rig/health", {"wake_p99_us": 40.0, "overruns": 0}))
    records.append((1.0, "sequence/events", {"text": "step_start ramp", "level": "info"}))
    records.append((1.0, "sequence/progress", {"step": "ramp", "index": 1, "count": 2,
                                               "fraction": 0.5}))
    path = tmp_path / "view.rrd"
    rec = open_recording("t3", save=path)
    assert log_records(rec, records) == len(records)
    close_recording(rec)
    got = entities(path)
    for c in CORNERS:
        for sub in ("travel", "force/demand", "force/plant", "force/drive"):
            assert f"/corners/{c}/{sub}" in got
    assert {"/body/roll", "/body/pitch", "/body/heave", "/body/body_accel", "/pose/body",
            "/pose/wheels", "/health/wake_p99_us", "/sequence/events",
            "/sequence/progress"} <= got


def test_learig_view_evidence_save_writes_a_readable_rrd(tmp_path):
    from learig.logs.example import write_example

    mcap = tmp_path / "run.mcap"
    write_example(mcap, step_s=0.5)
    rrd = tmp_path / "run.rrd"
    r = subprocess.run([sys.executable, "-m", "learig", "view", str(mcap), "--save", str(rrd)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    got = entities(rrd)
    # The example's plant record (x1_m, force_N, ...) and per-corner drive status.
    assert {"/plant/force_N", "/plant/x2_m", "/corners/FL/force/drive",
            "/corners/FL/drive/temp", "/sequence/events", "/pose/body"} <= got


_PLANT = """
import sys, time
from learig.telemetry import TelemetryPublisher, CORNERS
p = TelemetryPublisher("t3", "plant", port=int(sys.argv[1]))
print("up", flush=True)
k = 0
s = {f"{q}_{c}": 0.01 for q in ("x2", "force", "demand") for c in CORNERS}
s.update(roll=0.5, pitch=0.1, heave=0.0)
while True:
    p.publish("plant/state", s, k * 1e-3)
    p.publish("rig/health", {"wake_p99_us": 40.0}, k * 1e-3)
    k += 10
    time.sleep(0.01)
"""


@pytest.mark.slow
def test_learig_view_live_save(tmp_path):
    port = free_port()
    child = subprocess.Popen([sys.executable, "-c", _PLANT, str(port)], stdout=subprocess.PIPE,
                             text=True)
    rrd = tmp_path / "live.rrd"
    try:
        assert child.stdout.readline().strip() == "up"
        time.sleep(0.1)
        r = subprocess.run([sys.executable, "-m", "learig", "view", "--rig", "t3", "--port",
                            str(port), "--save", str(rrd), "--duration", "1.5"],
                           capture_output=True, text=True, timeout=120)
    finally:
        child.kill()
        child.wait()
    assert r.returncode == 0, r.stderr
    assert "live samples" in r.stderr
    got = entities(rrd)
    assert {"/corners/FL/travel", "/corners/RR/force/demand", "/body/roll", "/pose/body",
            "/pose/wheels", "/health/wake_p99_us"} <= got
