"""Roll control (eqs 10, 11): design closed forms, the run-time controller, the car."""

from __future__ import annotations

import math

import numpy as np
import pytest

from learig.calibration import paper_full_vehicle as pfv
from learig.calibration.roll import (
    RollGain,
    design_roll_gain,
    passive_front_share,
    roll_gradient,
    roll_stiffness,
    static_ride_stiffness,
)
from learig.calibration.tyre_fit import load_fit
from learig.control.ride import RideController
from learig.control.roll import ChassisController, RollController
from learig.lea import LeaActuator
from learig.plant_rt.params import load_params
from learig.plant_rt.physics.manoeuvres import ConstantRadius
from learig.plant_rt.vehicle_sim import simulate


@pytest.fixture(scope="module")
def ps():
    return load_params()


@pytest.fixture(scope="module")
def gains(ps):
    return pfv.ride_gains(ps)


@pytest.fixture(scope="module")
def fit():
    return load_fit()


def test_roll_stiffness_is_eq_10(ps):
    v = ps.vehicle
    half = v.track_front / 2
    expected = 2 * v.spring_rate_front * half**2 + 2 * v.anti_roll_bar_front * half**2
    assert roll_stiffness(ps, "front") == pytest.approx(expected)
    assert 0.5 < passive_front_share(ps) < 0.65


def test_plain_lqr_cancels_the_spring_and_the_levelled_gain_keeps_it(ps, gains):
    from learig.calibration.lqr import design_delay_aware

    g = gains["front"]
    plain = design_delay_aware(ps.quarter_car("front", active=True), ps.actuator, g.alpha,
                               g.beta)
    _k1, k2 = static_ride_stiffness(plain)
    assert k2 < 0 and abs(ps.strut.spring_rate + k2) < 0.2 * ps.strut.spring_rate
    # The shipped gain is levelled: at least the production spring's static stiffness.
    _k1, k2 = static_ride_stiffness(g)
    assert ps.strut.spring_rate + k2 >= 0.99 * ps.vehicle.spring_rate_front
    # So the active car without roll control rolls about like the passive one, where the
    # plain LQR's would roll much more.
    plain_gains = {"front": plain, "rear": plain}
    assert roll_gradient(ps, active=True, ride_gains=plain_gains) > 2 * roll_gradient(ps)
    assert roll_gradient(ps, active=True, ride_gains=gains) < 1.3 * roll_gradient(ps)


def test_static_ride_stiffness_is_what_the_delayed_loop_settles_to(ps, gains):
    g = gains["rear"]
    ctrl = RideController(g, 1e6)
    act = LeaActuator(ps.actuator, 1e-3)
    x = [0.002, 0.01, 0.0, 0.0]
    for _ in range(20000):  # the levelling low-pass (0.1 Hz) settles too
        act.step(ctrl.update(x, act.force))
    k1, k2 = static_ride_stiffness(g)
    assert act.force == pytest.approx(-(k1 * x[0] + k2 * x[1]), rel=1e-4)


def test_designed_gain_cancels_the_closed_form_roll(ps, gains):
    rg = design_roll_gain(ps, gains)
    assert rg.front > 0 and rg.rear > 0
    assert rg.front_share == pytest.approx(passive_front_share(ps))
    full = roll_gradient(ps, active=True, ride_gains=gains, cancellation=1.0, roll_gain=rg)
    half = roll_gradient(ps, active=True, ride_gains=gains, cancellation=0.5, roll_gain=rg)
    none = roll_gradient(ps, active=True, ride_gains=gains)
    assert abs(full) < 1e-12
    assert half == pytest.approx(0.5 * none)


def test_roll_controller_is_equal_and_opposite_and_proportional():
    rg = RollGain(front=250.0, rear=180.0, front_share=0.57)
    f = RollController(rg, 1.0).update(3.0)
    assert f == pytest.approx((-750.0, 750.0, -540.0, 540.0))
    assert sum(f) == 0.0
    h = RollController(rg, 0.5).update(3.0)
    assert h == pytest.approx(tuple(0.5 * v for v in f))
    assert RollController(rg, 1.0).update(-3.0) == pytest.approx(tuple(-v for v in f))
    with pytest.raises(ValueError, match="cancellation"):
        RollController(rg, 1.5)


def test_chassis_controller_ride_loop_does_not_fight_the_roll_force(ps, gains):
    rg = design_roll_gain(ps, gains)
    ctrl = pfv.chassis_controller(ps, gains, rg, 1.0)
    acts = [LeaActuator(ps.actuator, 1e-3) for _ in range(4)]
    zero = [(0.0, 0.0, 0.0, 0.0)] * 4
    for _ in range(300):
        u = ctrl.update(zero, [a.force for a in acts], 3.0)
        for a, ui in zip(acts, u, strict=True):
            a.step(ui)
    assert u == pytest.approx(list(ctrl.roll.update(3.0)), abs=1e-6)


def test_chassis_controller_clamps_to_the_peak_force(ps):
    rg = RollGain(front=5000.0, rear=5000.0, front_share=0.5)
    ctrl = ChassisController(None, RollController(rg, 1.0), ps.actuator)
    u = ctrl.update([(0.0, 0.0, 0.0, 0.0)] * 4, [0.0] * 4, 9.0)
    assert max(abs(v) for v in u) == ps.actuator.peak_force


def _turn(ps, fit, gains, rg, c, radius=120.0, speed=17.0):
    car = pfv.make_vehicle(ps, fit, active=True)
    ctrl = pfv.chassis_controller(ps, gains, rg, c)
    run = simulate(car, ConstantRadius(radius, speed, duration=8.0,
                                       wheelbase=ps.vehicle.wheelbase),
                   controller=ctrl, actuator=ps.actuator)
    return np.mean(run.roll[-1000:]), np.mean(run.lateral_accel[-1000:])


def test_active_car_without_roll_control_rolls_as_the_closed_form(ps, fit, gains):
    roll, ay = _turn(ps, fit, gains, None, 0.0, radius=400.0, speed=12.0)
    assert ay < 0.5
    assert roll / ay == pytest.approx(roll_gradient(ps, active=True, ride_gains=gains),
                                      rel=0.03)


def test_full_cancellation_keeps_steady_roll_below_a_tenth_of_a_degree(ps, fit, gains):
    rg = design_roll_gain(ps, gains)
    roll, ay = _turn(ps, fit, gains, rg, 1.0)
    assert ay > 2.0
    assert abs(math.degrees(roll)) < 0.1
    passive = simulate(pfv.make_vehicle(ps, fit, active=False),
                       ConstantRadius(120.0, 17.0, duration=8.0,
                                      wheelbase=ps.vehicle.wheelbase))
    assert math.degrees(np.mean(passive.roll[-1000:])) > 1.0


def test_roll_axis_height_agrees_with_the_vehicle_model(ps):
    from learig.calibration.roll import roll_axis_height as design_h0
    from learig.plant_rt.physics.vehicle import roll_axis_height as model_h0

    assert design_h0(ps) == model_h0(ps)


def test_run_time_roll_controller_does_not_load_the_vehicle_model():
    import subprocess
    import sys

    # The controller is compiled (numba) like the plant, but it must stay plant-free.
    code = ("import sys, learig.control.roll; "
            "print(sorted(m for m in sys.modules if m.startswith('learig.plant_rt.physics')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"
