"""Supervisor, sample ring, timing histograms and clocks."""

from __future__ import annotations

import itertools
import math
import multiprocessing as mp

import numpy as np
import pytest

from learig import numerics as nm
from learig.plant_rt.clock import RealtimeClock, VirtualClock, make_clock
from learig.plant_rt.ring import SampleRing
from learig.plant_rt.supervisor import SafetyLimits, SafetySupervisor
from learig.plant_rt.timing import LatencyHistogram

from .polling import run_until


def _one_wait(clock: RealtimeClock) -> None:
    """One wait of ``clock`` and the cycles it says are due."""
    for _ in range(clock.wait()):
        clock.end_cycle()


def _ok(sup: SafetySupervisor, t: float) -> bool:
    sup.demand_received(t)
    return sup.check(t, [0.0] * 4, [100.0] * 4)


def test_supervisor_travel_limits_both_ways():
    for (x2, kind), corner in itertools.product(((0.066, "rebound"), (-0.066, "bump")),
                                                range(4)):
        sup = SafetySupervisor(SafetyLimits())
        assert _ok(sup, 0.0)
        sup.demand_received(0.001)
        travel = [0.01, -0.01, 0.0, 0.02]
        travel[corner] = x2
        assert not sup.check(0.001, travel, [0.0] * 4), kind
        assert sup.events[0].kind == "travel" and f"corner {corner}" in sup.events[0].detail
    sup = SafetySupervisor()
    sup.demand_received(0.0)
    assert sup.check(0.0, [0.064, -0.064, 0, 0], [0.0] * 4)


def test_supervisor_force_plausibility():
    for bad in (5200.0, -5200.0, math.nan, math.inf, -math.inf):
        for corner in range(4):  # at every position (the range check comes first)
            sup = SafetySupervisor()
            sup.demand_received(0.0)
            forces = [100.0, -100.0, 0.0, 50.0]
            forces[corner] = bad
            assert not sup.check(0.0, [0.0] * 4, forces)
            assert sup.events[0].kind == "force" and f"corner {corner}" in sup.events[0].detail
    sup = SafetySupervisor()
    sup.demand_received(0.0)
    assert sup.check(0.0, [0.0] * 4, [5000.0, -5000.0, 0, 0])


def test_supervisor_demand_timeout_latches_and_rearm_needs_healthy_stream():
    sup = SafetySupervisor(SafetyLimits(demand_timeout=0.02))
    assert _ok(sup, 0.0)
    assert sup.check(0.019, [0.0] * 4, [0.0] * 4)
    assert not sup.check(0.021, [0.0] * 4, [0.0] * 4)
    assert sup.demand_timeouts == 1
    assert not sup.rearm(0.05)  # still no demand
    sup.demand_received(0.06)
    assert not sup.check(0.06, [0.0] * 4, [0.0] * 4)  # latched until re-armed
    assert sup.rearm(0.061)
    assert sup.check(0.061, [0.0] * 4, [0.0] * 4)


def test_supervisor_e2e_errors_in_a_row():
    sup = SafetySupervisor(SafetyLimits(max_e2e_errors=3))
    sup.demand_received(0.0)
    for _ in range(3):
        sup.demand_rejected(0.001, "ERROR")
    assert not sup.safe
    sup.demand_received(0.002)  # a good frame resets the run of errors
    for _ in range(3):
        sup.demand_rejected(0.003, "ERROR")
    assert not sup.safe
    sup.demand_rejected(0.004, "WRONG_SEQUENCE")
    assert sup.safe and sup.events[0].kind == "e2e" and sup.e2e_failures == 7


def test_supervisor_estop():
    sup = SafetySupervisor()
    assert _ok(sup, 0.0)
    sup.estop(0.001, "operator")
    assert not sup.check(0.001, [0.0] * 4, [0.0] * 4)
    assert sup.events[0].kind == "estop"


def test_ring_wraps_in_order_and_counts_drops():
    ring = SampleRing(3, capacity=8)
    try:
        for i in range(6):
            assert ring.push([i, i + 0.5, -i])
        assert ring.pop_all()[:, 0].tolist() == [0, 1, 2, 3, 4, 5]
        for i in range(6, 14):
            assert ring.push([i, 0, 0])
        assert not ring.push([99, 0, 0])  # full: dropped, never blocks
        assert ring.dropped == 1
        assert ring.pop_all(limit=5)[:, 0].tolist() == [6, 7, 8, 9, 10]
        assert ring.pop_all()[:, 0].tolist() == [11, 12, 13]
        assert ring.pop_all().shape == (0, 3)
    finally:
        ring.close()


def _reader(name: str, width: int, n: int, q: mp.Queue) -> None:
    ring = SampleRing(width, capacity=64, name=name)
    got: list[float] = []
    while len(got) < n:
        got += ring.pop_all()[:, 0].tolist()
    q.put(got)
    ring.close()


def test_ring_is_read_by_another_process():
    ring = SampleRing(4, capacity=64)
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    p = ctx.Process(target=_reader, args=(ring.name, 4, 2000, q))
    p.start()
    sent = 0
    while sent < 2000:
        if ring.push([float(sent), 1.0, 2.0, 3.0]):
            sent += 1
    got = q.get(timeout=60)
    p.join(timeout=30)
    ring.close()
    assert got == [float(i) for i in range(2000)]


def test_ring_width_mismatch_is_refused():
    ring = SampleRing(4, capacity=8)
    try:
        with pytest.raises(ValueError, match="4 floats"):
            SampleRing(5, capacity=8, name=ring.name)
    finally:
        ring.close()


def test_histogram_percentiles_track_numpy():
    rng = np.random.default_rng(0)
    values = rng.lognormal(mean=3.0, sigma=1.0, size=20000)
    h = LatencyHistogram()
    for v in values:
        h.record(float(v))
    for q in (50, 99):
        exact = np.percentile(values, q)
        assert exact <= h.percentile(q) <= exact * 1.06
    assert h.max_us == pytest.approx(values.max())
    assert h.summary()["count"] == 20000
    assert LatencyHistogram().summary()["p50_us"] is None


def test_virtual_clock_counts_cycles_without_waiting():
    c = make_clock("virtual", 1e-3)
    assert isinstance(c, VirtualClock)
    for _ in range(10):
        assert c.wait() == 1
        c.end_cycle()
    assert c.now == pytest.approx(0.010) and c.timing.counters.cycles == 10
    with pytest.raises(ValueError, match="virtual"):
        make_clock("sundial")


def test_realtime_clock_keeps_absolute_deadlines_and_catches_up():
    import time

    c = RealtimeClock(1e-3)
    period = c._period_ns
    before = time.monotonic_ns()
    c.start()
    done = 0
    stalled = False
    while done < 200:
        due = c.wait()
        # Absolute deadlines, one period apart from the start: the clock woke (its own
        # reading) no earlier than the first due cycle's deadline, and every deadline
        # that had passed is due now (caught up, or skipped beyond the catch-up limit).
        woke, first = c._started, c.cycle
        assert c._t0 + first * period <= woke < c._t0 + (first + due) * period
        for _ in range(due):
            c.end_cycle()
            done += 1
        if done >= 50 and not stalled:  # (a VM stall may already have run past 50)
            stalled = True
            time.sleep(0.02)  # a stall: the next wait reports the missed cycles as due
    cnt = c.timing.counters
    # None starts early: 200 cycles take at least 0.2 s, whatever the stall did.
    assert time.monotonic_ns() - before >= 200 * period
    assert cnt.catch_up_cycles >= 15
    # Every cycle counted once, run or skipped (a catch-up batch may run past 200).
    assert done >= 200 and c.cycle == cnt.cycles + cnt.skipped_cycles == done + cnt.skipped_cycles
    assert c.timing.wakeup.count > 0 and c.timing.compute.count == done


def test_a_catch_up_split_across_calls_counts_each_cycle_once():
    """A loop run in chunks (the rig advances in chunks) may stop in the middle of
    catching up: the next wait hands out the rest at once, not as a new wake-up, and no
    cycle is counted twice."""
    import time

    c = RealtimeClock(1e-3)
    c.start()
    for _ in range(c.wait()):
        c.end_cycle()
    first, on_time = c.cycle, c.timing.compute_on_time.count
    time.sleep(0.02)  # a stall: about 20 cycles are due at the next wait
    due = c.wait()
    assert due >= 15
    cnt, wakeups = c.timing.counters, c.timing.wakeup.count
    c.end_cycle()  # the chunk ends after one of them
    assert c.wait() == due - 1  # the rest, at once
    assert c.timing.wakeup.count == wakeups and cnt.cycles == first + 1  # cycles run
    for _ in range(due - 1):
        c.end_cycle()
    catch_up = cnt.catch_up_cycles
    assert catch_up >= due - 1
    # All of them ran behind: timed in `compute`, not in `compute_on_time`.
    assert c.timing.compute.count == first + due
    assert c.timing.compute_on_time.count == on_time
    more = c.wait()  # a new wake-up (more than 1 only if the machine stalled again)
    assert c.timing.wakeup.count == wakeups + 1
    assert cnt.catch_up_cycles == catch_up + more - 1
    for _ in range(more):
        c.end_cycle()
    assert cnt.cycles == first + due + more
    assert c.cycle == cnt.cycles + cnt.skipped_cycles  # (skips: a VM stall of 100 ms)
    assert c.timing.compute_on_time.count == on_time + (more == 1)
    assert c.timing.summary()["compute_on_time"]["count"] == on_time + (more == 1)


_RT_CHILD = """
import multiprocessing as mp, os, subprocess, sys, warnings
from learig.plant_rt.clock import realtime_setup

def policy(q):
    q.put(os.sched_getscheduler(0))

if __name__ == "__main__":
    with warnings.catch_warnings(record=True):
        refused = realtime_setup(50)
    fifo = not any(m.startswith("SCHED_FIFO") for m in refused)
    q = mp.get_context("spawn").Queue()
    p = mp.get_context("spawn").Process(target=policy, args=(q,))
    p.start()
    spawned = q.get(timeout=60)
    p.join()
    shell = int(subprocess.run([sys.executable, "-c", "import os; print(os.sched_getscheduler(0))"],
                               capture_output=True, text=True, check=True).stdout)
    print(int(fifo), os.sched_getscheduler(0) & 0xFF, spawned, shell, "|".join(refused))
"""


def test_realtime_setup_leaves_the_processes_it_starts_at_normal_priority(tmp_path):
    """The rig starts its recorder (and Zenoh threads) after the loop went SCHED_FIFO:
    they must not inherit the loop's priority, or they could hold its CPU."""
    import os
    import subprocess
    import sys

    script = tmp_path / "rt_child.py"  # a file: spawn re-imports the main module
    script.write_text(_RT_CHILD)
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         timeout=120, check=True).stdout.split(maxsplit=4)
    fifo, parent, spawned, shell = map(int, out[:4])
    if fifo:  # granted (root or CAP_SYS_NICE): the loop is FIFO, what it starts is not
        assert parent == os.SCHED_FIFO
    else:  # refused: said so, and nothing is real-time
        assert "SCHED_FIFO" in out[4] and parent == os.SCHED_OTHER
    assert spawned == os.SCHED_OTHER and shell == os.SCHED_OTHER


@pytest.mark.parametrize("name", ["four_corner", "full_vehicle"])
def test_model_snapshot_forms_agree_and_follow_the_state(name, params):
    from learig.plant_rt.models import make_model
    from learig.plant_rt.physics import four_corner as fc
    from learig.plant_rt.physics.road import synthesize

    road = synthesize("B", 300.0, 3, track_width=params.vehicle.track_front)
    model = make_model(name, params, road, 22.0, 1e-3)
    buf = np.full(fc.N_SNAP + 3, -1.0)
    prev_vw = None
    for k in range(200):
        model.step([200.0 * math.sin(0.05 * k), 0.0, -100.0, 50.0])
        snap = model.snapshot()
        model.snapshot_into(buf)
        assert buf[:fc.N_SNAP].tolist() == snap and np.all(buf[fc.N_SNAP:] == -1.0)
        assert model.snapshot() is not snap  # a fresh list each call (the loop extends it)
        if name == "full_vehicle":
            from learig.plant_rt.physics import vehicle as vh

            car = model.car  # type: ignore[attr-defined]
            assert snap[fc.SNAP_X2:fc.SNAP_X2 + 4] == car.aux[vh.OUT_X2:vh.OUT_X2 + 4].tolist()
            assert snap[fc.SNAP_SPEED] == car.x[vh.IU]
            vw = car.x[vh.IVW:vh.IVW + 4].copy()
            if prev_vw is not None:  # the wheel accelerations by finite difference
                assert snap[fc.SNAP_WHEEL_ACCEL:fc.SNAP_WHEEL_ACCEL + 4] == \
                    ((vw - prev_vw) / 1e-3).tolist()
            prev_vw = vw


class _CornerPlantsReference:
    """The four-corner model as plain Python on four CornerPlant objects (the model's
    algorithm before it was compiled): what the compiled model must match to the bit."""

    def __init__(self, params, road, speed, dt):
        from learig.plant_rt.physics.corner import CornerPlant

        v = params.vehicle
        axle = ("front", "front", "rear", "rear")
        self.dt, self.speed, self.passive = dt, speed, False
        self._active = [CornerPlant.force_input(params.quarter_car(a, active=True), dt)
                        for a in axle]
        self._passive = [CornerPlant.force_input(params.quarter_car(a), dt) for a in axle]
        self.corners = self._active
        self._offset = (0.0, 0.0, -v.wheelbase, -v.wheelbase)
        self._track = (v.track_front, v.track_rear)
        self._wheelbase = v.wheelbase
        self.set_road(road)
        self._z_body = [0.0] * 4
        self._roll_prev = self._roll_rate = 0.0

    def set_road(self, road):
        self._z, self._dx, self.distance = (road.left.tolist(), road.right.tolist()), road.dx, 0.0
        self._elev = [self._elevation(i, 0.0) for i in range(4)]

    def _elevation(self, corner, s):
        z = self._z[corner % 2]
        p = (s + self._offset[corner]) / self._dx
        if p <= 0.0:
            return z[0]
        i = int(p)
        if i >= len(z) - 1:
            return z[-1]
        return z[i] + (z[i + 1] - z[i]) * (p - i)

    def set_passive(self, passive):
        if passive != self.passive:
            new = self._passive if passive else self._active
            for old, nxt in zip(self.corners, new, strict=True):
                nxt.x = list(old.x)
            self.corners, self.passive = new, passive

    def step(self, forces):
        s_next = self.distance + self.speed * self.dt
        for i, c in enumerate(self.corners):
            z_next = self._elevation(i, s_next)
            v_road = (z_next - self._elev[i]) / self.dt
            self._elev[i] = z_next
            c.step(0.0 if self.passive else forces[i], v_road)
            self._z_body[i] = z_next + c.x[0] + c.x[1]
        self.distance = s_next
        roll = self._roll()
        self._roll_rate = (roll - self._roll_prev) / self.dt
        self._roll_prev = roll

    def _roll(self):
        zb, (tf, tr) = self._z_body, self._track
        return 0.5 * ((zb[0] - zb[1]) / tf + (zb[2] - zb[3]) / tr)

    def snapshot(self):
        xs = [c.x for c in self.corners]
        acc = [c.accels() for c in self.corners]
        zb = self._z_body
        front, rear = 0.5 * (zb[0] + zb[1]), 0.5 * (zb[2] + zb[3])
        return ([x[0] for x in xs] + [x[1] for x in xs] + [x[2] for x in xs]
                + [x[3] for x in xs] + [x[3] - x[2] for x in xs] + [a[0] for a in acc]
                + [a[1] for a in acc]
                + [0.0, 0.0, self._roll(), self._roll_rate, 0.0,
                   nm.atan2(rear - front, self._wheelbase), 0.25 * sum(zb), self.speed])


def test_four_corner_model_matches_four_corner_plants_to_the_bit(params):
    """The compiled model against CornerPlant (itself checked against closed forms),
    through every change the loop makes: forces, struts, speed, road."""
    from learig.plant_rt.physics import four_corner as fc
    from learig.plant_rt.physics.road import synthesize

    road = synthesize("B", 300.0, 4, track_width=params.vehicle.track_front)
    model = fc.FourCornerModel(params, road, 22.0, 1e-3)
    ref = _CornerPlantsReference(params, road, 22.0, 1e-3)
    rng = np.random.default_rng(7)
    assert model.snapshot() == ref.snapshot()
    for k in range(400):
        if k == 100:
            model.set_passive(True)
            ref.set_passive(True)
        if k == 150:
            model.speed = ref.speed = 12.5
        if k == 200:
            road2 = synthesize("C", 300.0, 5, track_width=params.vehicle.track_front)
            model.set_road(road2)
            ref.set_road(road2)
        if k == 250:
            model.set_passive(False)
            ref.set_passive(False)
        if k == 300:  # a short road, driven past its end (flat from there)
            model.speed = ref.speed = 60.0
            road3 = synthesize("D", 3.0, 6, track_width=params.vehicle.track_front)
            model.set_road(road3)
            ref.set_road(road3)
        assert model.snapshot() == ref.snapshot(), k  # the changes show before a step too
        forces = rng.normal(0.0, 800.0, 4).tolist()
        model.step(forces)
        ref.step(forces)
        assert model.snapshot() == ref.snapshot(), k
    assert model.signals().force == [c.x[4] for c in ref.corners]
    assert model.distance == ref.distance > 3.0 and model.speed == 60.0
    # the snapshot is not shared: a caller may keep or change the list it got
    snap = model.snapshot()
    snap[0] = 99.0
    assert model.snapshot()[0] != 99.0


def test_record_store_grows_keeps_order_and_reads_without_copying():
    from learig.rig.store import RecordStore

    store = RecordStore(3, capacity=2)
    ref = []
    rng = np.random.default_rng(3)
    for k in (1, 0, 5, 2, 40, 7):
        rows = rng.normal(size=(k, 3))
        before = store.view()
        snapshot = before.copy()
        store.append(rows)
        ref.append(rows)
        assert np.array_equal(before, snapshot)  # a view already read never changes
    assert np.array_equal(store.view(), np.concatenate(ref)) and len(store) == 55
    assert np.shares_memory(store.view(), store.view())  # a read is a view, not a copy
    with pytest.raises(ValueError, match="rows of 3"):
        store.append(np.zeros((2, 4)))
    store.clear()
    assert store.view().shape == (0, 3) and store.rows_seen == 55
    dropping = RecordStore(3, keep=False)
    dropping.append(np.ones((10, 3)))
    assert dropping.view().shape == (0, 3) and dropping.rows_seen == 10


def test_rig_records_are_every_cycle_and_a_plant_run_keeps_none():
    from learig.rig.api import Rig, RigConfig

    kept = Rig(RigConfig(rig_id="store-a"))
    dropped = Rig(RigConfig(rig_id="store-b", keep_records=False))
    for rig in (kept, dropped):
        rig.start()
        rig.set_mode("active")
        rig.advance(1.2)  # past two drains and a part one
    try:
        r = kept.records()
        assert r.shape[0] == 1200 and np.array_equal(r[:, 0], np.arange(1200) * 1e-3)
        assert np.shares_memory(kept.records(), r)
        assert dropped.records().shape == (0, r.shape[1])
        # the ring is still drained: nothing dropped, the loop's contract holds
        assert dropped.timing()["dropped_samples"] == 0 and dropped._store.rows_seen == 1200
    finally:
        kept.stop()
        dropped.stop()


def test_a_busy_wait_the_real_time_budget_throttles_is_warned(tmp_path):
    """A loop spinning most of its period at SCHED_FIFO runs into the kernel's real-time
    budget (95 % by default: stopped 50 ms every second); the set-up says so, with
    the setting that lifts it, and stays quiet for the default spin or no budget."""
    from learig.plant_rt.clock import rt_budget, throttle_warning

    (tmp_path / "sched_rt_runtime_us").write_text("950000\n")
    (tmp_path / "sched_rt_period_us").write_text("1000000\n")
    assert rt_budget(str(tmp_path)) == 0.95
    msg = throttle_warning(1000.0, 1e-3, 0.95)
    assert msg is not None and "kernel.sched_rt_runtime_us=-1" in msg and "--spin-us" in msg
    assert throttle_warning(200.0, 1e-3, 0.95) is None  # the default spin
    assert throttle_warning(1000.0, 1e-3, None) is None  # unlimited
    (tmp_path / "sched_rt_runtime_us").write_text("-1\n")
    assert rt_budget(str(tmp_path)) is None
    assert rt_budget(str(tmp_path / "missing")) is None


def test_the_cpu_latency_request_is_held_while_open(tmp_path):
    """The PM QoS request is an int32 of microseconds written to the device and held
    while the file is open; closing drops it."""
    import struct

    from learig.plant_rt.clock import CpuLatencyRequest

    dev = tmp_path / "cpu_dma_latency"  # a plain file shows what the kernel is sent
    dev.write_bytes(b"")
    with CpuLatencyRequest(0, str(dev)) as req:
        assert req.held and dev.read_bytes() == struct.pack("=i", 0)
    assert not req.held
    with pytest.raises(OSError):
        CpuLatencyRequest(0, str(tmp_path / "missing" / "cpu_dma_latency"))


def test_realtime_setup_with_a_stack_gives_everything_back(tmp_path):
    """A rig's set-up (its stack) holds the CPU latency at 0 while it runs, and closing
    the stack gives back the policy, the affinity, the memory locks and the latency; a device that
    cannot be opened is a refusal that names it, not an error."""
    import contextlib
    import os
    import struct

    from learig.plant_rt.clock import CPU_LATENCY_DEVICE, realtime_setup

    def latency() -> int | None:
        try:
            return struct.unpack("=i", open(CPU_LATENCY_DEVICE, "rb").read(4))[0]
        except OSError:
            return None

    from learig.plant_rt.clock import _locked_kb

    def locked() -> bool:
        return _locked_kb() > 0

    before = (os.sched_getscheduler(0), os.sched_getaffinity(0), latency(), locked())
    cpu = max(before[1])
    with contextlib.ExitStack() as stack:
        refused = realtime_setup(50, cpu, warn=False, stack=stack)
        if not any(m.startswith("CPU idle latency") for m in refused):
            assert latency() == 0  # granted (root): every idle CPU polls
        if not any(m.startswith("CPU affinity") for m in refused):
            assert os.sched_getaffinity(0) == {cpu}
        if not any(m.startswith("mlockall") for m in refused):
            assert locked()
    assert (os.sched_getscheduler(0), os.sched_getaffinity(0), latency(), locked()) == before
    with contextlib.ExitStack() as stack:
        missing = str(tmp_path / "no_such_device")
        refused = realtime_setup(50, warn=False, stack=stack, latency_device=missing)
        assert any(missing in m and "cold caches" in m for m in refused)


def test_a_realtime_rig_takes_the_last_cpu_and_gives_it_back():
    """With no CPU named, the real-time loop runs on the last CPU it may use (the recorder
    on the others), says so in its start event, and stop() gives the affinity back."""
    import os

    from learig.plant_rt.clock import default_loop_cpu
    from learig.rig.api import Rig, RigConfig

    before = os.sched_getaffinity(0)
    cpu = default_loop_cpu()
    assert cpu == (max(before) if len(before) > 1 else None)
    rig = Rig(RigConfig(clock="realtime", rig_id="rt-cpu", telemetry=False))
    rig.start()
    try:
        rig.advance(0.05)
        start = next(e for e in rig.events if e.kind == "start")
        if cpu is not None and not any("affinity" in w for w in rig.warnings):
            assert os.sched_getaffinity(0) == {cpu} and f"cpu {cpu}," in start.detail
    finally:
        rig.stop()
    assert os.sched_getaffinity(0) == before


def test_the_realtime_clock_warms_up_in_the_spin_before_each_deadline():
    """The warm-up runs at most once per wait, inside it (before the cycle it warms up
    for runs), when at least ``warm_min_us`` are left, and is counted; with less room
    than that it never runs."""
    warmed: list[int] = []  # the cycle each warm-up came before
    c = RealtimeClock(1e-3, spin_us=600.0, warm_min_us=100.0)
    c.warm_up = lambda: warmed.append(c.cycle)
    c.start()
    for _ in range(60):
        _one_wait(c)
    cnt = c.timing.counters
    # A loaded machine may oversleep every wait for a while: run on until one did not.
    assert run_until(lambda: warmed, lambda: _one_wait(c), 60)
    assert cnt.warm_ups == len(warmed) > 0
    assert warmed == sorted(set(warmed)) and warmed[-1] < c.cycle  # once per wait at most
    never = RealtimeClock(1e-3, spin_us=50.0, warm_min_us=100.0)
    never.warm_up = lambda: pytest.fail("a warm-up with 50 us left of the 100 it needs")
    never.start()
    for _ in range(30):
        for _ in range(never.wait()):
            never.end_cycle()
    assert never.timing.counters.warm_ups == 0 and never.timing.counters.cycles >= 30


class _SeenTime:
    """The ``time`` module, keeping the last ``monotonic_ns`` reading taken through it:
    what the clock module saw when it decided (a reading taken after the decision, in
    the work it called, may come late by a preemption)."""

    def __init__(self):
        import time

        self._time = time
        self.last = 0

    def monotonic_ns(self):
        self.last = self._time.monotonic_ns()
        return self.last

    def __getattr__(self, name):
        return getattr(self._time, name)


def test_the_realtime_clock_gives_its_idle_time_to_background_work(monkeypatch):
    """Background work is called before the sleep with a time to return by that leaves
    the spin and its guard before the deadline, and is counted; when the spin takes
    the whole period (busy waiting) there is no idle time and it is never called."""
    from learig.plant_rt import clock as clock_module

    seen = _SeenTime()
    monkeypatch.setattr(clock_module, "time", seen)  # the real clock, its readings kept
    calls: list[tuple[int, int, int]] = []  # (decided at, until, that cycle's deadline)
    c = RealtimeClock(1e-3, spin_us=300.0, background_guard_us=100.0)
    c.background = lambda until: calls.append((seen.last, until, c._deadline))
    c.start()
    for _ in range(60):
        _one_wait(c)
    # A loaded machine may leave the loop no idle time for a while: run on until it does.
    assert run_until(lambda: calls, lambda: _one_wait(c), 60)
    assert c.timing.counters.idle_work == len(calls) > 0
    for at, until, deadline in calls:
        assert until == deadline - 400_000 and at < until
    busy = RealtimeClock(1e-3, spin_us=1000.0)
    busy.background = lambda until: pytest.fail("background work in a busy-wait period")
    busy.start()
    for _ in range(30):
        for _ in range(busy.wait()):
            busy.end_cycle()
    assert busy.timing.counters.idle_work == 0 and busy.timing.counters.cycles >= 30


def test_a_rehearsal_shares_no_state_with_the_real_loop(caplog):
    """A lockstep run with the rig's rehearsal (the real-time warm-up's shadow loop) run
    before every cycle records exactly the run without one: the shadow has its own
    model, drive, bus and ring, and its drive's events stay out of the log."""
    from learig.rig.api import Rig, RigConfig

    def run(rehearse: bool) -> np.ndarray:
        rig = Rig(RigConfig(seed=3, rig_id="rehearsal-real"))
        rig.start()
        try:
            rehearsal = rig._rehearsal()
            rig.set_mode("active")
            rehearsal.loop.set_mode("active")
            for _ in range(300):
                if rehearse:
                    rehearsal()
                rig.loop.run(1)
            if rehearse:
                assert rehearsal.cycles == 300 and rehearsal.error is None
                assert rehearsal.loop.clock.cycle == 300
                assert rehearsal.loop.dut.drive.step_count == 300  # its own drive answered
                assert rehearsal.loop.dut.drive.state.name == "ACTIVE"
                assert rehearsal.loop.bus is not rig.loop.bus
            return rig.records()
        finally:
            rig.stop()

    plain = run(False)
    with caplog.at_level("INFO", logger="learig"):
        rehearsed = run(True)
    assert len(plain) == 300 and np.array_equal(plain, rehearsed)
    # both drives went active; only the real one says so
    assert caplog.text.count("drive active") == 1


def test_a_failed_rehearsal_switches_itself_off_and_the_loop_runs_on(caplog):
    from learig.rig.api import Rig, RigConfig

    rig = Rig(RigConfig(clock="realtime", rig_id="rehearsal-fails", telemetry=False))
    rig.start()
    try:
        assert rig.rehearsal is not None and rig.loop.clock.warm_up is rig.rehearsal
        start = next(e for e in rig.events if e.kind == "start")
        assert ", warm-up," in start.detail
        rig.advance(0.05)
        # A warm-up needs time left after the sleep (a loaded machine may give none for a
        # while): run on until one ran.
        assert run_until(lambda: rig.rehearsal.cycles > 0, lambda: rig.advance(0.05), 60)
        assert rig.timing()["warm_ups"] == rig.rehearsal.cycles

        def broken(forces: object) -> None:
            raise FloatingPointError("shadow model diverged")

        rig.rehearsal.loop.model.step = broken  # type: ignore[method-assign]
        with caplog.at_level("WARNING", logger="learig.plant_rt.rehearsal"):
            rig.advance(0.1)
            assert run_until(lambda: rig.rehearsal.error is not None,
                             lambda: rig.advance(0.05), 60)  # the next warm-up met it
        assert isinstance(rig.rehearsal.error, FloatingPointError)
        assert rig.loop.clock.warm_up is None
        assert "rehearsal stopped" in caplog.text and "shadow model diverged" in caplog.text
        assert rig.timing()["cycles"] >= 150  # the loop ran on
    finally:
        rig.stop()
    off = Rig(RigConfig(clock="realtime", rig_id="rehearsal-off", telemetry=False,
                        warm_up=False))
    off.start()
    try:
        off.advance(0.05)
        assert off.rehearsal is None and off.timing()["warm_ups"] == 0
    finally:
        off.stop()


def test_a_stall_beyond_the_catch_up_limit_skips_and_the_rig_goes_safe():
    """A stall of 250 periods (more than the 100 the clock catches up): the missed
    deadlines beyond the limit are skipped and counted, simulated time jumps with them,
    and the streams the drive and the supervisor watch time out: the rig reports its
    safe state."""
    import time

    from learig.rig.api import Rig, RigConfig

    rig = Rig(RigConfig(clock="realtime", rig_id="rt-skip", telemetry=False))
    rig.start()
    try:
        rig.set_mode("active")
        rig.advance(0.2)
        ran = rig.timing()["cycles"]
        time.sleep(0.25)  # the clock's deadlines run on meanwhile
        rig.advance(0.2)
        t = rig.timing()
        assert t["skipped_cycles"] >= 149 and t["catch_up_cycles"] >= 100
        # the cycles run are counted, not the skipped ones; simulated time has both
        assert t["cycles"] - ran == 200
        assert rig.loop.clock.cycle == t["cycles"] + t["skipped_cycles"]
        assert rig.safe
        safe = [e for e in rig.events if e.kind == "safe_state"]
        assert len(safe) == 1 and "demand_timeout" in safe[0].detail
    finally:
        rig.stop()
