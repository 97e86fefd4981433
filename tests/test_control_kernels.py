"""The compiled control and actuator laws against their definitions.

The ride law is ``u = -K [x1..x4, F, u(k-1)..u(k-n), q]`` clamped, with the
command history and the levelling low-pass ``q`` moving on; the chassis
controller sums it with roll control; the winding limit derates linearly and
takes the fault inputs. Bit-equality with the pre-compiled implementation is
covered by the golden checksums (``test_perf_golden``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from learig.calibration.lqr_design import ride_gains
from learig.control.gains import RollGain
from learig.control.ride import RideController
from learig.control.roll import ChassisController, RollController
from learig.drivers.corners import step_corners
from learig.drivers.thermal import ThermalParams, WindingThermal
from learig.lea import LeaActuator


@pytest.fixture(scope="module")
def gain(params):
    g = ride_gains(params)["front"]
    assert g.level_hz > 0 and g.n_delay == 10  # the shipped, levelled, delay-aware gain
    return g


def test_ride_law_is_the_gain_on_the_augmented_state(params, gain):
    peak = 900.0  # low, so the clamp acts too
    ctl = RideController(gain, peak)
    k = np.asarray(gain.K, float)
    a = math.exp(-2 * math.pi * gain.level_hz * gain.dt)
    hist = [0.0] * gain.n_delay  # most recent first
    q = 0.0
    rng = np.random.default_rng(4)
    clamped = 0
    for _ in range(300):
        x = rng.normal(0, [0.003, 0.02, 0.3, 0.2])
        f = float(rng.normal(0, 300))
        z = np.concatenate([x, [f], hist, [q]])
        want = float(np.clip(-k @ z, -peak, peak))
        clamped += abs(want) == peak
        got = ctl.update(x.tolist(), f)
        assert got == pytest.approx(want, rel=1e-12, abs=1e-9)
        hist = [got, *hist[:-1]]
        q = a * q + (1 - a) * x[1]
        assert ctl.history.newest_first() == pytest.approx(hist)
    assert clamped > 10


def test_chassis_rows_are_the_controllers_state(params, gain):
    ride = [RideController(gain, params.actuator.peak_force) for _ in range(4)]
    solo = [RideController(gain, params.actuator.peak_force) for _ in range(4)]
    roll = RollController(RollGain(front=250.0, rear=180.0, front_share=0.57), 0.5)
    chassis = ChassisController(ride, roll, params.actuator)
    models = [LeaActuator(params.actuator, 1e-3) for _ in range(4)]
    rng = np.random.default_rng(5)
    for _ in range(50):
        states = rng.normal(0, 0.01, (4, 4))
        actual = rng.normal(0, 100, 4)
        ay = float(rng.normal(0, 3))
        out = chassis.update(states, actual, ay)
        # by hand: roll demands, ride on the force less its modelled roll part, clamp
        roll_f = [-0.5 * 250 * ay, 0.5 * 250 * ay, -0.5 * 180 * ay, 0.5 * 180 * ay]
        want = [roll_f[i] + solo[i].update(states[i], actual[i] - models[i].force)
                for i in range(4)]
        for i in range(4):
            models[i].step(roll_f[i])
        assert out == pytest.approx(want, rel=1e-12, abs=1e-9)
    # the controllers see the history the chassis wrote
    assert ride[0].history.newest_first() == solo[0].history.newest_first()
    chassis.reset()
    assert ride[2].history.newest_first() == [0.0] * gain.n_delay


def test_winding_limit_derates_and_takes_the_fault_inputs(params):
    act, th = params.actuator, ThermalParams()
    w = WindingThermal(act, th, 1e-3)
    assert w.force_limit() == act.peak_force
    w.temperature = (th.derate_start + th.derate_end) / 2
    assert w.force_limit() == pytest.approx((act.peak_force + act.rms_force_rating) / 2)
    w.temperature = th.derate_end + 1
    assert w.force_limit() == act.rms_force_rating
    w.temperature = th.ambient
    w.scale = 0.5  # phase loss: half the capacity
    assert w.force_limit() == 0.5 * act.peak_force
    w.hold = 140.0  # over-temperature: raised at once and held through cooling
    assert w.temperature == 140.0
    assert w.step(0.0) == 140.0 and w.hold == 140.0
    w.hold = None
    assert w.step(0.0) < 140.0 and w.hold is None


def test_step_corners_clamps_to_each_corners_limit(params):
    act = params.actuator
    leas = [LeaActuator(act, 1e-3) for _ in range(4)]
    lea_rows = np.stack([m.row for m in leas])
    th_rows = np.stack([WindingThermal(act, ThermalParams(), 1e-3).row for _ in range(4)])
    limit = np.array([100.0, 200.0, 300.0, 5000.0])
    demand = np.full(4, 1000.0)
    command, force, power = np.zeros(4), np.zeros(4), np.zeros(4)
    step_corners(demand, lea_rows, th_rows, np.full(4, 0.1), act.winding_resistance,
                 act.force_constant, command, force, limit, power)
    assert command.tolist() == [100.0, 200.0, 300.0, 1000.0]
    assert force.tolist() == [0.0] * 4  # still in the transport delay
    assert limit.tolist() == [act.peak_force] * 4  # a cold winding: the peak force
