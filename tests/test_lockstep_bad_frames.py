"""Frames that fail their E2E check, on both sides of the bus, on real python-can buses.

The policy (``learig_rig.dbc``'s E2E attributes, :mod:`learig.drivers.e2e`, the drive's
and the supervisor's docstrings):

* Every receiver runs the Profile 5 check; only ``OK`` and ``OK_SOME_LOST`` frames are
  applied. A CRC or length error (a classic frame on one of the rig's FD ids is always
  a length error: every rig message is longer than 8 bytes) is ``ERROR``; a valid frame
  with the last counter is ``REPEATED``; one more than ``E2EMaxDeltaCounter`` on is
  ``WRONG_SEQUENCE``, and its counter is taken (as E2E_P05Check does), so an old frame
  replayed costs the next good one too. Lost frames are tolerated up to
  ``E2EMaxDeltaCounter`` - 1 in a row and ``E2ETimeoutMs``.
* The drive latches a fault on the first failed ``StrutState``, ``StrutTruth``
  (FaultStrutE2E) or ``RigControl`` (FaultRigE2E) frame; a failed ``BodyMotion`` is
  counted only. The plant counts every failed ``ForceDemand`` and goes safe only on
  more than ``SafetyLimits.max_e2e_errors`` (3) in a row; a failed ``DriveStatus`` is
  counted by its receiver only. A frame of an id a side does not receive is ignored
  (the drive counts it).

So a failed frame may change the error counters, the E2E state and, on a stream that
latches, the fault; nothing else: not the drive's clock in lockstep, not a cycle's
bounds, not the values applied.
"""

from __future__ import annotations

import logging
import math
import threading

import can
import numpy as np
import pytest

from learig.drivers.bus import open_bus
from learig.drivers.e2e import E2EStatus
from learig.drivers.emulated import DriveNode, EmulatedDrive, Fault, RigMode
from learig.drivers.rigside import (
    RigSide,
    corner_map,
    rig_control_values,
    strut_state_values,
    strut_truth_values,
)
from learig.plant_rt.loop import RECORD_FIELDS

#: The frame of the issue: a StrutState of 48 bytes of 0x11 (CRC wrong, tick 0x11111111).
BAD_STRUT_STATE = bytes([0x11] * 48)
CYCLES = 80


def _fd(fid: int, data: bytes) -> can.Message:
    return can.Message(arbitration_id=fid, data=data, is_extended_id=False, is_fd=True,
                       bitrate_switch=True)


def _classic(fid: int, data: bytes) -> can.Message:
    return can.Message(arbitration_id=fid, data=data, is_extended_id=False)


def _lockstep(channel: str, inject=None, cycles: int = CYCLES):
    """A scripted plant against ``DriveNode.run_lockstep`` (in a thread) on python-can
    virtual buses, with ride control and full roll cancellation on a varying lateral
    acceleration (so that a BodyMotion frame applied or not changes the forces).

    ``inject(k, where, frames_sent)`` returns the messages a third bus handle sends in
    cycle ``k`` at ``where``: ``"before"`` its first frame, ``"mid"`` after its
    StrutState, ``"after"`` its last frame. Returns the drive, its step times, the
    answered ticks and the frames it sent (id, bytes) in order.
    """
    plant_bus, drive_bus = open_bus(f"virtual:{channel}"), open_bus(f"virtual:{channel}")
    intruder = can.Bus(interface="virtual", channel=channel)
    drive = EmulatedDrive()
    node = DriveNode(drive_bus, drive)
    stopping = threading.Event()
    steps: list[int] = []
    times: list[float] = []
    real_step = node.step

    def step(now, msgs=None):
        times.append(now)
        real_step(now, msgs)

    node.step = step  # type: ignore[method-assign]
    th = threading.Thread(target=lambda: steps.append(node.run_lockstep(stop=stopping.is_set)))
    th.start()
    rig = RigSide(drive.db)
    z = corner_map(0.0)
    answered: list[int] = []
    sent: list[tuple[int, bytes]] = []  # the drive's frames, in order
    plant: list[tuple[int, bytes]] = []  # the plant's frames, in order
    i_tick = rig.rx_force.index("ForceDemand_StateTick")

    def intrude(k: int, where: str) -> None:
        for msg in (inject(k, where, plant) if inject else ()):
            intruder.send(msg)

    def take(msg: can.Message) -> None:
        sent.append((msg.arbitration_id, bytes(msg.data)))
        if msg.arbitration_id == rig.rx_force.frame_id:
            answered.append(int(rig.rx_force.codec.decode_values(msg.data)[i_tick]))

    try:
        for k in range(cycles):
            frames = [(name, values) for name, values in (
                ("StrutState", strut_state_values(k, z, z)),
                ("StrutTruth", strut_truth_values(k, z, z, z)),
                ("BodyMotion", {"VehicleSpeed": 22.0, "LatAccel": 3.0 * math.sin(k / 7)}),
                ("RigControl", rig_control_values(RigMode.RIDE, True, roll_cancellation=100)))
                if k % round(drive.db[name].cycle_time / 1e-3) == 0]
            intrude(k, "before")
            for i, (name, values) in enumerate(frames):
                fid, data = rig.frame(name, values)
                plant.append((fid, data))
                plant_bus.send(_fd(fid, data))
                if i == 0:
                    intrude(k, "mid")
            intrude(k, "after")
            while not answered or answered[-1] < k:  # as the plant waits: for this cycle
                msg = plant_bus.recv(5.0)
                assert msg is not None, f"no answer to cycle {k}"
                take(msg)
        while (msg := plant_bus.recv(0.2)) is not None:  # the last DriveStatus
            take(msg)
    finally:
        stopping.set()
        th.join(10)
        for b in (plant_bus, drive_bus, intruder):
            b.shutdown()
    assert steps == [len(times)]
    return drive, times, answered, sent


def test_a_strut_state_that_fails_e2e_does_not_move_the_lockstep_drive_clock(caplog):
    """The issue's frame, between two cycles and inside one: the drive steps once per
    plant cycle at the plant's time (before the fix, it stepped at the bad frame's
    tick, t = 286331.153 s, and latched a strut timeout there), counts both frames and
    latches FaultStrutE2E at the cycle that took the first."""
    def inject(k, where, _plant):
        if (k, where) in ((30, "before"), (45, "mid")):
            return [_fd(0x110, BAD_STRUT_STATE)]
        return []

    with caplog.at_level(logging.WARNING, logger="learig.drivers.emulated"):
        drive, times, answered, _ = _lockstep("t-bad-strut", inject)
    assert times == pytest.approx([k * 1e-3 for k in range(CYCLES)])
    assert answered == list(range(CYCLES))
    assert drive.faults == Fault.STRUT_E2E
    faults = [r.getMessage() for r in caplog.records if "drive fault" in r.getMessage()]
    assert faults == ["drive fault STRUT_E2E at t=0.0300 s: StrutState E2E ERROR"]
    counts = drive.rx_state.receiver.counts
    assert counts[E2EStatus.ERROR] == 2 and drive.rx_failures == 2
    # the good frames after the bad ones kept their sequence: none refused
    assert counts[E2EStatus.REPEATED] == counts[E2EStatus.WRONG_SEQUENCE] == 0
    assert counts[E2EStatus.OK] == CYCLES - 1 and counts[E2EStatus.INITIAL] == 1


def test_frames_that_fail_e2e_on_a_counted_stream_change_nothing_but_the_counters():
    """BodyMotion frames with a wrong CRC (inside a cycle: before the fix the drive took
    it for the cycle's BodyMotion and stepped without the real one), of a wrong length,
    classic on the FD id, a replay of the latest frame (counter repeated), and frames
    of ids the drive does not receive: the drive sends the very ForceDemand frames of a
    clean run, and DriveStatus frames that differ in ``RxE2EErrors`` alone."""
    def inject(k, where, plant):
        if k == 42 and where == "mid":  # BodyMotion is the last frame cycle 42 waits for
            return [_fd(0x120, bytes([0x22] * 16))]  # CRC wrong
        if k == 50 and where == "before":
            return [_fd(0x120, bytes(12)), _classic(0x120, bytes(8)),
                    _classic(0x7FF, b"\x01"), _fd(0x3FF, bytes(64))]
        if k == 60 and where == "after":
            return [_fd(*next(f for f in reversed(plant) if f[0] == 0x120))]  # REPEATED
        return []

    rig = RigSide()
    clean, t0, a0, sent0 = _lockstep("t-clean")
    dirty, t1, a1, sent1 = _lockstep("t-dirty", inject)
    assert t1 == t0 and a1 == a0 == list(range(CYCLES))
    force = [d for fid, d in sent0 if fid == 0x100]
    assert len(force) == CYCLES and [d for fid, d in sent1 if fid == 0x100] == force
    status = rig.rx_status.codec
    i_err = status.index("RxE2EErrors")
    s0 = [list(status.decode_values(d)) for fid, d in sent0 if fid == 0x180]
    s1 = [list(status.decode_values(d)) for fid, d in sent1 if fid == 0x180]
    assert len(s0) == len(s1) == CYCLES // 10
    errors = [s[i_err] for s in s1]
    assert errors == [0, 0, 0, 0, 0, 3, 3, 4]  # sent at 0, 10, ... 70
    for a, b in zip(s0, s1, strict=True):
        a[i_err] = b[i_err] = a[0] = b[0] = a[1] = b[1] = 0  # (and the CRC)
        assert a == b
    assert clean.faults == dirty.faults == Fault.NONE
    assert dirty.state.name == "ACTIVE"
    counts = dirty.rx_body.receiver.counts
    assert counts[E2EStatus.ERROR] == 3 and counts[E2EStatus.REPEATED] == 1
    assert dirty.rx_failures == 4 and dirty.foreign_frames == 2 and clean.foreign_frames == 0
    for ep in (dirty.rx_state, dirty.rx_truth, dirty.rx_rig):
        assert not any(n for s, n in ep.receiver.counts.items() if s.failure), ep.name


def test_an_old_frame_replayed_costs_the_next_good_one_and_stalls_no_cycle():
    """An old BodyMotion replayed before cycle 50 (valid CRC, counter far behind:
    WRONG_SEQUENCE, its counter taken) makes the good one of cycle 50 fail too; that
    frame still completes its cycle, so the drive answers at once (waiting for a good
    BodyMotion that cannot come stalled the plant's lockstep wait). The drive holds the
    last good lateral acceleration for those cycles: the forces differ from then on."""
    def inject(k, where, plant):
        if k == 50 and where == "before":
            return [_fd(*[f for f in plant if f[0] == 0x120][1])]  # cycle 2's, counter 1
        return []

    _, _, _, sent0 = _lockstep("t-old-clean")
    drive, times, answered, sent1 = _lockstep("t-old-replay", inject)
    assert times == pytest.approx([k * 1e-3 for k in range(CYCLES)])
    assert answered == list(range(CYCLES))
    counts = drive.rx_body.receiver.counts
    assert counts[E2EStatus.WRONG_SEQUENCE] == 2 and drive.rx_failures == 2
    assert drive.faults == Fault.NONE
    f0 = [d for fid, d in sent0 if fid == 0x100]
    f1 = [d for fid, d in sent1 if fid == 0x100]
    assert f1[:50] == f0[:50] and f1[50] != f0[50]


def _plant_run(channel: str, inject=None):
    """The plant (``Rig``, lockstep with the in-process emulated drive) on virtual bus
    ``channel``, 0.4 s, with ``inject(k)``'s frames sent by a third bus handle before
    cycle ``k``. Returns the records, the plant's DriveStatus receiver and the drive."""
    from learig.rig.api import Rig, RigConfig

    rig = Rig(RigConfig(bus=f"virtual:{channel}", road_length=300, seed=3))
    rig.start()
    intruder = can.Bus(interface="virtual", channel=channel)
    try:
        rig.set_mode("active")
        for k in range(400):
            for msg in (inject(k) if inject else ()):
                intruder.send(msg)
            rig.advance(1e-3)
        return rig.records().copy(), rig.loop.rig.rx_status.receiver, rig.drive, rig.health()
    finally:
        intruder.shutdown()
        rig.stop()


def test_the_plant_counts_a_failed_force_demand_and_applies_nothing_of_it():
    """A ForceDemand with a wrong CRC, one of a wrong length, a classic one and a
    DriveStatus with a wrong CRC, each in its own cycle (never more than 3 refused in a
    row): the plant's cycles are those of a clean run but for the ``e2e_failures``
    column. Then a replay of an old ForceDemand (WRONG_SEQUENCE, its counter taken): the
    next good frame is refused too, and the plant holds the last good force a cycle."""
    old = _force_frame_of_cycle(5)

    def inject(k):
        return {100: [_fd(0x100, bytes([0x33] * 24))], 150: [_fd(0x100, bytes(20))],
                200: [_classic(0x100, bytes(8))], 250: [_fd(0x180, bytes([0x44] * 64))],
                300: [_fd(0x100, old)]}.get(k, [])

    rec0, status0, _, h0 = _plant_run("t-plant-clean")
    rec1, status1, drive, h1 = _plant_run("t-plant-dirty", inject)
    col = RECORD_FIELDS.index("e2e_failures")
    assert not rec1[:, RECORD_FIELDS.index("safe")].any() and h1["safety_events"] == []
    fails = rec1[:, col]
    assert fails[-1] == h1["e2e_failures"] == 5 and h0["e2e_failures"] == 0
    # counted in the cycle that took the frame (the replay and the good frame after it:
    # both in cycle 300)
    assert np.flatnonzero(np.diff(fails)).tolist() == [99, 149, 199, 299]
    keep = [i for i in range(len(RECORD_FIELDS)) if i != col]
    assert np.array_equal(rec0[:300][:, keep], rec1[:300][:, keep])
    assert not np.array_equal(rec0[300][keep], rec1[300][keep])  # the held force
    assert status1.counts[E2EStatus.ERROR] == 1 and status0.counts[E2EStatus.ERROR] == 0
    assert drive.foreign_frames == 5 and drive.rx_failures == 0


def _force_frame_of_cycle(k: int) -> bytes:
    """The ForceDemand the drive answers cycle ``k`` of :func:`_plant_run` with (its
    counter is ``k``), from a run of its own."""
    from learig.rig.api import Rig, RigConfig

    rig = Rig(RigConfig(bus="virtual:t-plant-old", road_length=300, seed=3))
    rig.start(record_frames=True)
    try:
        rig.set_mode("active")
        rig.advance((k + 1) * 1e-3)
        assert rig.frames is not None
        frames = [d for _, direction, fid, d in rig.frames if direction == "rx" and fid == 0x100]
    finally:
        rig.stop()
    assert frames[k][2] == k  # the E2E counter
    return frames[k]
