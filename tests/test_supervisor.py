"""The safety supervisor on non-finite values: a NaN or an infinity in the travel, the
forces or the plant's state trips the rig to its safe state, naming what and where; the
real loop (plant, emulated drive, virtual bus) trips on a NaN road instead of crashing."""

from __future__ import annotations

import math

import can
import numpy as np
import pytest

from learig.drivers.emulated import DriveNode, EmulatedDrive
from learig.plant_rt.clock import VirtualClock
from learig.plant_rt.loop import PlantLoop
from learig.plant_rt.params import load_params
from learig.plant_rt.physics import four_corner as fc
from learig.plant_rt.physics import road
from learig.plant_rt.physics.four_corner import FourCornerModel
from learig.plant_rt.supervisor import SafetySupervisor
from learig.rig.api import RECORD_FIELDS

FORCES = [100.0, -100.0, 0.0, 50.0]


def _armed(t: float = 0.0) -> SafetySupervisor:
    sup = SafetySupervisor()
    sup.demand_received(t)
    return sup


def test_nan_at_corner_0_does_not_hide_70_mm_at_corner_1():
    sup = _armed()
    assert not sup.check(0.0, [math.nan, 0.070, 0.0, 0.0], FORCES)
    assert sup.safe and len(sup.events) == 1
    ev = sup.events[0]
    assert ev.kind == "travel"
    assert "corner 0 (FL)" in ev.detail and "not finite" in ev.detail
    assert "corner 1 (FR)" in ev.detail and "70.0 mm" in ev.detail


@pytest.mark.parametrize("corner", range(4))
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_travel_alone_trips_naming_its_corner(bad, corner):
    sup = _armed()
    travel = [0.01, -0.01, 0.0, 0.02]
    travel[corner] = bad
    assert not sup.check(0.0, travel, FORCES)
    ev = sup.events[0]
    assert ev.kind == "travel" and f"corner {corner} ({fc.CORNERS[corner]})" in ev.detail
    assert "not finite" in ev.detail and repr(bad) in ev.detail


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_a_non_finite_force_trips_naming_its_corner(bad):
    sup = _armed()
    forces = list(FORCES)
    forces[2] = bad
    assert not sup.check(0.0, [0.0] * 4, forces)
    ev = sup.events[0]
    assert ev.kind == "force" and "corner 2 (RL)" in ev.detail and "not finite" in ev.detail


def test_finite_in_range_values_do_not_trip():
    sup = _armed()
    for k in range(100):
        t = 1e-3 * k
        sup.demand_received(t)
        assert sup.check(t, [0.064, -0.064, 0.0, 1e-9], [5000.0, -5000.0, 0.0, 1.0])
    assert not sup.safe and sup.events == []


def test_a_finite_plant_state_does_not_trip():
    sup = _armed()
    state = np.linspace(-40.0, 40.0, fc.N_SNAP)  # finite, however large (speed, accels)
    assert all(sup.check_state(1e-3 * k, state) for k in range(100))
    assert not sup.safe and sup.events == []


@pytest.mark.parametrize("index,bad,words", [
    (fc.SNAP_X3 + 2, math.nan, ("corner 2 (RL)", "wheel velocity")),
    (fc.SNAP_X4 + 0, math.inf, ("corner 0 (FL)", "body velocity")),
    (fc.SNAP_X2_DOT + 3, -math.inf, ("corner 3 (RR)", "strut velocity")),
    (fc.SNAP_ROLL_RATE, math.nan, ("body", "roll rate")),
])
def test_a_non_finite_plant_state_trips_naming_what_and_where(index, bad, words):
    sup = _armed()
    state = np.zeros(fc.N_SNAP)
    state[index] = bad
    assert not sup.check_state(0.0, state)
    assert sup.safe
    ev = sup.events[0]
    assert ev.kind == "state" and "not finite" in ev.detail and repr(bad) in ev.detail
    for w in words:
        assert w in ev.detail
    assert not sup.rearm(0.0) or not sup.check_state(0.0, state)  # still broken: trips again


def _nan_road_loop(params, passive: bool):
    """A four-corner plant on a road with a NaN gap in the right track at 11 m (0.5 s at
    22 m/s), closed over a virtual bus with the emulated drive."""
    r = road.synthesize("B", 200, 1)
    k = int(11.0 / r.dx)
    r.right[k:k + 5] = math.nan  # a gap in an imported profile
    model = FourCornerModel(params, r, 22.0)
    pbus = can.Bus(interface="virtual", channel=f"nan-{passive}", fd=True)
    dbus = can.Bus(interface="virtual", channel=f"nan-{passive}", fd=True)
    node = DriveNode(dbus, EmulatedDrive(params))
    loop = PlantLoop(model, pbus, VirtualClock(1e-3), dut=node)
    loop.records = []
    frames: list = []
    loop.on_frame = frames.append
    if passive:
        loop.set_mode("passive")
    return loop, frames, (pbus, dbus)


@pytest.mark.parametrize("passive", [False, True], ids=["active", "passive"])
def test_the_loop_trips_on_a_nan_road_instead_of_crashing(passive):
    """The NaN reaches the state at about 0.49 s: the loop goes to its safe state that
    cycle (in passive mode too, where the travel is not judged), sends finite frames
    with the sensors marked invalid, and applies no force from then on."""
    loop, frames, buses = _nan_road_loop(load_params(), passive)
    try:
        loop.run(700)  # the NaN gap and 0.2 s beyond it
        assert loop.supervisor.safe
        ev = loop.supervisor.events[0]
        assert ev.kind == "state" and "not finite" in ev.detail
        assert "corner 1 (FR)" in ev.detail  # the right front wheel meets the gap first
        assert 0.45 < ev.time < 0.55
        rows = np.array(loop.records)
        assert rows.shape[0] == 700  # ran on: no crash in the frame encoder
        after = rows[rows[:, 0] >= ev.time - 1e-9]
        for c in fc.CORNERS:
            assert np.all(after[:, RECORD_FIELDS.index(f"force_{c}")] == 0.0)
        ep = loop.rig.tx["StrutState"]
        valid = ep.codec.signal_names.index("StrutSensorValid")
        sent = [ep.codec.decode_values(d)[valid] for t, way, fid, d in frames
                if way == "tx" and fid == ep.frame_id and t >= ev.time - 1e-9]
        assert sent and all(v == 0 for v in sent)  # a NaN state: the sensors invalid
    finally:
        for b in buses:
            b.shutdown()
