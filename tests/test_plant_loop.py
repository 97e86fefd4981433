"""The closed loop: plant and emulated drive over CAN, both clocks, safety."""

from __future__ import annotations

import ast
import json
import re
import sys
from pathlib import Path

import can
import numpy as np
import pytest

from learig import metrics
from learig.control.ride import RideController
from learig.drivers.emulated import DriveNode, EmulatedDrive, default_gains
from learig.plant_rt.clock import VirtualClock
from learig.plant_rt.loop import RECORD_FIELDS, PlantLoop
from learig.plant_rt.offline import simulate_corner
from learig.plant_rt.physics import road
from learig.plant_rt.physics.corner import CornerPlant
from learig.plant_rt.physics.four_corner import FourCornerModel
from learig.plant_rt.supervisor import SafetyLimits
from learig.rig.api import Rig, RigConfig

from . import netns

COL = {n: i for i, n in enumerate(RECORD_FIELDS)}


def test_closed_loop_reproduces_offline_quarter_car(params):
    seconds, settle = 30.0, 2.0
    rig = Rig(RigConfig(seed=1), params)
    with rig:
        rig.set_mode("active")
        rig.advance(seconds)
        rec = rig.records()
        assert not rig.safe
    keep = rec[:, 0] >= settle
    loop_accel = metrics.rms(rec[keep, COL["body_accel_FL"]])
    loop_x1 = metrics.rms(rec[keep, COL["x1_FL"]])
    # Offline: the same front-left corner, road, gains and actuator model.
    gain = default_gains(params)["front"]
    prof = rig.profile
    n = int(seconds / 1e-3)
    rv = road.wheel_velocity_input(prof.left, prof.dx, 22.0, 1e-3, n)
    run = simulate_corner(CornerPlant(params.quarter_car("front", active=True), params.actuator),
                          rv, RideController(gain, params.actuator.peak_force).update)
    run = run.window(settle)
    assert loop_accel == pytest.approx(metrics.rms(run.body_accel), rel=0.02)
    assert loop_x1 == pytest.approx(metrics.rms(run.state[:, 0]), rel=0.02)
    assert metrics.rms(rec[keep, COL["force_FL"]]) == pytest.approx(metrics.rms(run.force),
                                                                     rel=0.02)


def _lockstep_run(params, seed):
    rig = Rig(RigConfig(seed=seed, rig_id=f"det{seed}"), params)
    rig.start(record_frames=True)
    rig.set_mode("passive")
    rig.advance(1.0)
    rig.set_mode("active")
    rig.advance(2.0)
    rec = rig.records().copy()
    frames = list(rig.frames)
    rig.stop()
    return rec, frames


def test_lockstep_runs_are_bit_for_bit_reproducible(params):
    a, fa = _lockstep_run(params, 5)
    b, fb = _lockstep_run(params, 5)
    assert a.shape == b.shape == (3000, len(RECORD_FIELDS))
    assert np.array_equal(a, b)
    assert fa == fb and len(fa) > 9000
    c, _ = _lockstep_run(params, 6)
    assert not np.array_equal(a[:, COL["x1_FL"]], c[:, COL["x1_FL"]])


def test_passive_mode_ignores_the_drive_and_runs_the_production_strut(params):
    with Rig(RigConfig(seed=2, rig_id="pas"), params) as rig:
        rig.set_mode("passive")
        rig.advance(2.0)
        assert np.all(rig.signal("force_FL") == 0.0)
        passive = metrics.rms(rig.signal("body_accel_FL", since=0.5))
    assert 0.2 < passive < 1.0


def test_lost_demand_stream_drives_plant_to_safe_state(params):
    model = FourCornerModel(params, road.synthesize("B", 200, 1), 22.0)
    pbus = can.Bus(interface="virtual", channel="lost", fd=True)
    dbus = can.Bus(interface="virtual", channel="lost", fd=True)
    node = DriveNode(dbus, EmulatedDrive(params))
    loop = PlantLoop(model, pbus, VirtualClock(1e-3), dut=node)
    loop.records = []
    loop.run(500)
    assert not loop.supervisor.safe
    loop.dut = None  # the drive stops answering
    loop.run(100)
    assert loop.supervisor.safe
    ev = loop.supervisor.events[0]
    assert ev.kind == "demand_timeout" and 0.5 < ev.time <= 0.5 + 0.025
    rows = np.array(loop.records)
    after = rows[rows[:, 0] > ev.time + 1e-9]
    assert np.all(after[:, COL["force_FL"]] == 0.0)
    assert not loop.rearm()  # no healthy stream: stays safe
    loop.dut = node
    loop.run(5)
    assert loop.rearm()
    pbus.shutdown()
    dbus.shutdown()


def test_estop_reaches_the_drive(params):
    with Rig(RigConfig(seed=3, rig_id="estop"), params) as rig:
        rig.set_mode("active")
        rig.advance(0.5)
        rig.estop()
        rig.advance(0.1)
        assert rig.safe
        assert rig.drive is not None and rig.drive.faults
        assert np.all(rig.signal("force_FL", since=0.501) == 0.0)


#: The plant's demand timeout, ms: no valid force demand for longer sends it to its safe state.
DEMAND_TIMEOUT_MS = 1e3 * SafetyLimits().demand_timeout


def _drive_up(log: Path, drive_args: str = "") -> str:
    """Shell: ``learig drive --bus udp_multicast`` (plus ``drive_args``) in the background,
    its pid in ``$DRIVE``, logging to ``log``; then wait until it has opened its bus (it
    builds gains and loads compiled code first, which a loaded machine makes slow) or
    ended."""
    return (f"{sys.executable} -m learig drive --bus udp_multicast {drive_args} >{log} 2>&1 &"
            f" DRIVE=$!; until grep -q 'opened bus' {log} || ! kill -0 $DRIVE 2>/dev/null;"
            " do sleep 0.05; done;")


def _rc(stdout: str) -> int:
    found = re.findall(r"^rc=(\d+)$", stdout, re.M)
    assert len(found) == 1, stdout
    return int(found[0])


def _drive_e2e(log: str) -> dict[str, dict[str, int]]:
    """The E2E counts per stream the drive logged when it stopped."""
    found = re.search(r"drive stopped after \d+ steps; .*; E2E (\{.*\})$", log, re.M)
    assert found, log[-2000:]
    return ast.literal_eval(found.group(1))


def _drive_gap_ms(log: str) -> float:
    """The drive loop's longest gap between two steps, ms: logged when it overran a
    deadline by more than a step; without that, under two steps."""
    found = re.search(r"longest gap between steps ([0-9.]+) ms", log)
    return float(found.group(1)) if found else 2.0


def test_realtime_plant_and_drive_as_processes_over_udp_multicast(tmp_path):
    assert netns.available(), "unshare -n is needed for the udp_multicast tests"
    out = tmp_path / "rt"
    log = tmp_path / "drive.log"
    script = (_drive_up(log)
              + f" {sys.executable} -m learig plant --clock realtime --bus udp_multicast"
              f" --dut external --duration 3 --out {out} > {tmp_path}/plant.out;"
              " echo rc=$?; kill $DRIVE; wait")
    r = netns.run_in_namespace(script, timeout=600)
    summary = json.loads((out / "plant.json").read_text())
    health, drive_log = summary["health"], log.read_text()
    t = health["timing"]
    safe = health["safe"]
    # Its exit status says whether the rig went to its safe state (1) or not (0).
    assert _rc(r.stdout) == int(safe), r.stdout + r.stderr
    # 3000 cycles ran; a stall beyond the catch-up budget (100 cycles) skips cycles,
    # which move the clock on as the overrun policy says (and are counted).
    assert t["clock"] == "realtime" and t["cycles"] == 3000
    assert summary["sim_time"] == pytest.approx(3.0 + 1e-3 * t["skipped_cycles"], abs=1e-6)
    assert t["wakeup_latency"]["count"] > 0 and t["compute"]["p99_us"] > 0
    # The closed loop ran over the bus both ways, all along: the drive took the plant's
    # strut state and rig control, the plant the drive's force demands (a loaded machine
    # stalls either, and a stalled receiver's socket drops frames: a tenth of each stream).
    e2e = _drive_e2e(drive_log)
    assert e2e["StrutState"]["OK"] >= 300 and e2e["RigControl"]["OK"] >= 30, e2e
    assert health["demands_received"] >= 300
    # The only way to the safe state here is the demand stream's: a timeout, latched once.
    assert [e["kind"] for e in health["safety_events"]] == ["demand_timeout"] * safe
    assert health["demand_timeouts"] == int(safe)
    assert [e["kind"] for e in summary["events"]].count("safe_state") == int(safe)
    # And it comes only from a stall: for no valid demand in DEMAND_TIMEOUT_MS of plant
    # time, the plant ran that far behind (its latest start after a deadline, plus its
    # longest cycle) or the drive sent nothing that long (its longest gap between steps),
    # or both together; a machine that stalls neither keeps the loop closed.
    stall_ms = (t["wakeup_latency"]["max_us"] + t["compute"]["max_us"]) / 1e3 \
        + _drive_gap_ms(drive_log)
    print(f"realtime closed loop: safe={safe}, stalls {stall_ms:.1f} ms in all")
    assert not safe or stall_ms + 2 >= DEMAND_TIMEOUT_MS, (health, drive_log[-1500:])


def test_killing_the_drive_process_sends_plant_to_safe_state(tmp_path):
    assert netns.available(), "unshare -n is needed for the udp_multicast tests"
    out = tmp_path / "kill"
    log = tmp_path / "drive.log"
    done = tmp_path / "plant.rc"
    script = (
        _drive_up(log)
        + f" ({sys.executable} -m learig plant --clock realtime --bus udp_multicast"
        f" --dut external --duration 4 --out {out} > {tmp_path}/plant.out; echo $? > {done})"
        # Kill the drive once it has had the plant's frames: it went active (clean streams
        # and the enable), or latched a fault on one of them (an E-stop, a timeout or an
        # E2E failure: each needs a frame of the plant's first).
        f" & until grep -qE 'drive active at|drive fault' {log} || [ -e {done} ];"
        " do sleep 0.02; done;"
        f" [ -e {done} ] && echo 'the plant ended before the kill';"
        f" cp {log} {tmp_path}/drive_at_kill.log; kill -9 $DRIVE; wait; echo rc=$(cat {done})")
    r = netns.run_in_namespace(script, timeout=600)
    assert "the plant ended before the kill" not in r.stdout, r.stdout + r.stderr
    at_kill = (tmp_path / "drive_at_kill.log").read_text()
    heard = re.findall(r"drive active at t=[0-9.]+|drive fault \w+", at_kill)
    assert heard, at_kill
    assert "drive stopped" not in log.read_text()  # it was killed, not stopped
    assert _rc(r.stdout) == 1, r.stdout + r.stderr
    summary = json.loads((out / "plant.json").read_text())
    health = summary["health"]
    # The drive's frames had reached the plant (none can come after the kill) ...
    assert health["demands_received"] > 0
    # ... and once they stopped, the plant went to its safe state for the lost stream, and
    # ran on in it to the end of its time.
    assert health["safe"]
    assert [e["kind"] for e in health["safety_events"]] == ["demand_timeout"]
    assert health["demand_timeouts"] == 1
    skipped = health["timing"]["skipped_cycles"]
    assert summary["sim_time"] == pytest.approx(4.0 + 1e-3 * skipped, abs=1e-6)
    print(f"drive killed after: {heard}")


_LOCKSTEP_SEQ = """\
name: lockstep_bus
description: passive then active, for the lockstep-over-a-bus comparison
rig: {model: four_corner, speed: 22.0, road: {class: B, length: 300, seed: 2}}
steps:
  - mode: passive
  - settle: 0.3
  - mode: active
  - measure:
      name: active
      duration: 1.0
      checks:
        - {name: force_peak, signal: force_*, stat: peak, unit: N, limits: {at_most: 5000}}
"""


def test_lockstep_over_udp_multicast_with_the_drive_in_another_process(tmp_path):
    """``learig drive --lockstep`` answers each plant cycle at the plant's time: the run
    over a real bus with the DUT in another process is the in-process lockstep run, to
    the bit, with no cycle left unanswered."""
    import subprocess

    from learig.logs.reader import EvidenceReader

    assert netns.available(), "unshare -n is needed for the udp_multicast tests"
    py = sys.executable
    seq = tmp_path / "seq.yaml"
    seq.write_text(_LOCKSTEP_SEQ)
    subprocess.run([py, "-m", "learig", "run", str(seq), "--out", str(tmp_path / "a")],
                   check=True, capture_output=True, timeout=600)
    script = (_drive_up(tmp_path / "drive.log", "--lockstep")
              + f" {py} -m learig run {seq} --bus udp_multicast --dut external --lockstep"
              f" --out {tmp_path}/b; echo rc=$?; kill $DRIVE; wait")
    r = netns.run_in_namespace(script, timeout=600)
    assert "rc=0" in r.stdout, r.stdout + r.stderr
    a = EvidenceReader(tmp_path / "a" / "evidence.mcap")
    b = EvidenceReader(tmp_path / "b" / "evidence.mcap")
    for topic in ("/plant/cycle", "/can/signals/ForceDemand", "/can/signals/StrutState"):
        ma, mb = a.messages(topic), b.messages(topic)
        assert len(ma) > 1000 and ma == mb, topic
    summary = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert summary["verdict"] == "PASS"
    drive_log = (tmp_path / "drive.log").read_text()
    assert "drive stopped after 1300 steps; state ACTIVE" in drive_log


def test_wake_penalty_times_one_cycle_four_ways():
    """The bench's attribution of the real-time compute time: the same loop cycle timed
    back to back, after busy waiting, after sleeping and after sleeping with the clock's
    warm-up (no timing asserted)."""
    from learig.benchmarks.loop import _wake_figures, wake_penalty

    t = wake_penalty(300, realtime=False)
    assert set(t) == {"back_to_back", "after_spin", "after_sleep", "after_warm_up"}
    assert all(len(v) == 200 and min(v) > 0 for v in t.values())  # warm-up block dropped
    figs = {f.name: f for f in _wake_figures(t)}
    ratio = figs["cycle_wake_penalty_ratio"].median
    assert ratio == pytest.approx(np.median(t["after_sleep"]) / np.median(t["back_to_back"]))
    gain = figs["cycle_warm_up_gain_ratio"].median
    assert gain == pytest.approx(np.percentile(t["after_sleep"], 99)
                                 / np.percentile(t["after_warm_up"], 99))


def test_rt_figures_keep_the_cycles_run_behind_apart():
    """The bench's real-time figures from a clock's own summary: the on-time compute
    time and the share of the cycles run behind (a stall made here; no timing
    asserted)."""
    import time

    from learig.benchmarks.loop import _rt_figures
    from learig.plant_rt.clock import RealtimeClock

    c = RealtimeClock(1e-3)
    c.start()
    stalled = False
    while c.cycle < 100:
        for _ in range(c.wait()):
            c.end_cycle()
        if c.cycle >= 50 and not stalled:  # (a VM stall may already have run past 50)
            stalled = True
            time.sleep(0.02)  # about 20 cycles run behind
    t = c.timing.summary()
    figs = {f.name: f for f in _rt_figures(t)}
    timed = c.timing.compute.count
    behind = timed - c.timing.compute_on_time.count
    assert behind >= 19
    assert figs["rt_cycles_behind_pct"].median == pytest.approx(100 * behind / timed)
    on_time = figs["rt_cycle_compute_on_time_us"]
    assert on_time.median == t["compute_on_time"]["p50_us"]
    assert on_time.p99 == t["compute_on_time"]["p99_us"] <= t["compute"]["max_us"]


def test_lockstep_drive_steps_once_per_plant_cycle_at_the_plant_time():
    """``DriveNode.run_lockstep`` on python-can virtual buses (the drive in a thread): one
    step and one answer per cycle, at ``tick * dt`` whatever the wall clock does; a cycle
    whose frames did not all come is stepped when the next one starts."""
    import threading

    from learig.drivers.bus import open_bus
    from learig.drivers.emulated import RigMode
    from learig.drivers.rigside import (
        RigSide,
        corner_map,
        rig_control_values,
        strut_state_values,
        strut_truth_values,
    )

    plant_bus, drive_bus = open_bus("virtual:lockstep-dut"), open_bus("virtual:lockstep-dut")
    drive = EmulatedDrive()
    node = DriveNode(drive_bus, drive)
    stopping = threading.Event()
    steps: list[int] = []
    times: list[float] = []
    real_step = node.step

    def step(now, msgs=None):
        times.append(now)
        real_step(now, msgs)

    node.step = step
    th = threading.Thread(target=lambda: steps.append(node.run_lockstep(stop=stopping.is_set)))
    th.start()
    rig = RigSide(drive.db)
    z = corner_map(0.0)
    answered = []
    try:
        for k in range(40):
            # the plant's messages in its order, each when the DBC's cycle time makes it due
            frames = [(name, values) for name, values in (
                ("StrutState", strut_state_values(k, z, z)),
                ("StrutTruth", strut_truth_values(k, z, z, z)),
                ("BodyMotion", {"VehicleSpeed": 22.0}),
                ("RigControl", rig_control_values(RigMode.RIDE, True)))
                if k % round(drive.db[name].cycle_time / 1e-3) == 0
                and not (k == 25 and name == "StrutTruth")]  # lost: 25 steps when 26 starts
            for name, values in frames:
                fid, data = rig.frame(name, values)
                plant_bus.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False,
                                           is_fd=True, bitrate_switch=True))
            if k == 25:
                continue  # its answer comes once cycle 26 has started it
            while not answered or answered[-1] < k:  # as the plant waits: for this cycle
                msg = plant_bus.recv(5.0)
                assert msg is not None, f"no answer to cycle {k}"
                if msg.arbitration_id == rig.rx_force.frame_id:
                    answered.append(int(rig.rx_force.codec.decode_values(msg.data)[
                        rig.rx_force.index("ForceDemand_StateTick")]))
    finally:
        stopping.set()
        th.join(10)
        plant_bus.shutdown()
        drive_bus.shutdown()
    assert steps == [40]
    assert times == pytest.approx([k * 1e-3 for k in range(40)])
    # one answer per cycle, each with its cycle's tick (25's late, after 26 began)
    assert answered == list(range(40))
    assert drive.faults.name == "NONE" and drive.state.name == "ACTIVE"


def test_stalled_periods_count_each_period_a_stall_touches_once():
    from learig.benchmarks.loop import stalled_periods

    ms = 1_000_000
    # one inside period 0, one spanning periods 2..4, one more in period 3, one past the end
    gaps = [(100_000, 400_000), (2 * ms + 900_000, 4 * ms + 10), (3 * ms + 5, 3 * ms + 300_000),
            (9 * ms + 1, 12 * ms)]
    assert stalled_periods(gaps, ms, 10) == 1 + 3 + 1
    assert stalled_periods([], ms, 10) == 0


def test_machine_stall_figures_come_from_a_real_spin():
    """The machine qualification runs (no timing asserted: only its form)."""
    from learig.benchmarks.loop import _stall_figures, machine_stalls

    m = machine_stalls(0.2, realtime=False)
    assert m["per_s"] >= 0 and 0 <= m["periods_pct"] <= 100 and m["max_us"] >= 0
    assert m["periods_pct"] == 0 or m["max_us"] > 250
    figs = {f.name: f for f in _stall_figures(m)}
    assert figs["machine_stalled_periods_pct"].target == 1.0


def test_rig_control_frames_carry_the_operator_state(params):
    """RigControl (100 Hz) carries the mode, enable, E-stop, heartbeat, roll cancellation
    and, in force-test mode only, the setpoints: as :func:`rig_control_values` says."""
    from learig.drivers.rigside import RigSide, rig_control_values

    rig = Rig(RigConfig(seed=1, rig_id="rigcontrol"), params)
    rig.start(record_frames=True)
    loop = rig.loop
    loop.force_setpoints = [100.0, -200.0, 300.5, -400.0]
    steps = [("active", 0.0, False), ("passive", 25.0, False), ("force_test", 0.0, False),
             ("active", 60.0, True)]
    for mode, roll, estop in steps:
        rig.set_mode(mode)
        rig.set_roll_cancellation(roll)
        if estop:
            rig.estop()
        rig.advance(0.05)
    decoder = RigSide(rig.database).tx["RigControl"].codec
    sent = [(t, decoder.decode(data)) for t, d, fid, data in rig.frames
            if d == "tx" and fid == decoder.frame_id]
    rig.stop()
    assert len(sent) == 20 and [round(t / 0.01) for t, _ in sent] == list(range(20))
    modes = {"active": 2, "passive": 1, "force_test": 3}
    for i, (_, got) in enumerate(sent):
        mode, roll, estop = steps[i // 5]
        sp = (dict(zip(("FL", "FR", "RL", "RR"), loop.force_setpoints, strict=True))
              if mode == "force_test" else None)
        want = rig_control_values(modes[mode], not estop, estop=estop, heartbeat=i + 1,
                                  setpoints=sp, roll_cancellation=roll)
        assert {k: got[k] for k in want} == pytest.approx(want, abs=0.01), (i, mode)
