"""The full-vehicle model against closed forms: static loads, roll gradient, bicycle model."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from learig.calibration.roll import roll_gradient, roll_sensitivity
from learig.calibration.tyre_fit import load_fit
from learig.plant_rt.params import load_params
from learig.plant_rt.physics import vehicle as vh
from learig.plant_rt.physics.manoeuvres import ConstantRadius, StepSteer
from learig.plant_rt.physics.tyre import TyreParams
from learig.plant_rt.vehicle_sim import simulate


@pytest.fixture(scope="module")
def ps():
    return load_params()


@pytest.fixture(scope="module")
def tyres():
    return load_fit().tyres()


def _car(ps, tyres, **kw):
    return vh.FullVehicle(ps, tyres[0], tyre_rear=tyres[1], **kw)


def test_static_loads_from_the_mass_distribution(ps):
    v = ps.vehicle
    fz = vh.static_wheel_loads(ps)
    g = v.gravity
    assert fz[0] == fz[1] and fz[2] == fz[3]
    assert fz[0] == pytest.approx((v.body_mass * v.front_mass_fraction / 2 + v.wheel_mass) * g)
    assert fz[2] == pytest.approx((v.body_mass * (1 - v.front_mass_fraction) / 2
                                   + v.wheel_mass) * g)
    assert fz.sum() == pytest.approx((v.body_mass + 4 * v.wheel_mass) * g)
    assert fz.sum() == pytest.approx(v.total_mass * g, rel=0.002)
    # 52:48 of the whole car, to within the wheels' share.
    assert (fz[0] + fz[1]) / fz.sum() == pytest.approx(v.front_mass_fraction, abs=0.005)


def test_a_dropped_car_settles_on_its_static_loads(ps, tyres):
    car = _car(ps, tyres)
    car.reset(0.0)
    car.x[vh.IZ] += 0.02  # lift the body 2 cm and let go
    car.x[vh.IPHI] += 0.01
    ws, f = np.zeros(4), np.zeros(4)
    for _ in range(8000):
        car.step(0.0, ws, f)
    np.testing.assert_allclose(car.aux[vh.OUT_FZ:vh.OUT_FZ + 4], vh.static_wheel_loads(ps),
                               atol=2.0)
    assert abs(car.x[vh.IZ]) < 1e-4 and abs(car.x[vh.IPHI]) < 1e-4


def _steady_roll_gradient(car, radius=400.0, speed=15.0):
    run = simulate(car, ConstantRadius(radius, speed, duration=8.0,
                                       wheelbase=car.wheelbase))
    ay = np.mean(run.lateral_accel[-1000:])
    assert 0.3 < ay < 1.0  # small lateral acceleration
    return np.mean(run.roll[-1000:]) / ay


def test_steady_roll_gradient_equals_the_roll_stiffness_formula(ps, tyres):
    assert _steady_roll_gradient(_car(ps, tyres)) == pytest.approx(roll_gradient(ps), rel=0.01)


def test_with_rigid_tyres_the_roll_gradient_is_the_papers_eq_10(ps, tyres):
    stiff = dataclasses.replace(ps, vehicle=dataclasses.replace(
        ps.vehicle, tyre_stiffness=30 * ps.vehicle.tyre_stiffness))
    sim = _steady_roll_gradient(_car(stiff, tyres))
    assert sim == pytest.approx(roll_gradient(stiff), rel=0.01)
    assert sim == pytest.approx(roll_sensitivity(ps), rel=0.03)
    # The limit of the closed form is eq 10 (roll centres nearly on the roll axis).
    assert roll_gradient(ps, tyre_rate=1e15) == pytest.approx(roll_sensitivity(ps), rel=0.01)


def test_steady_turn_agrees_with_the_linear_single_track_model(ps, tyres):
    v = ps.vehicle
    car = _car(ps, tyres)
    speed, delta = 20.0, math.radians(0.2)
    run = simulate(car, StepSteer(speed, delta, duration=5.0))
    r = np.mean(run.state[-500:, vh.IR])
    ay = np.mean(run.lateral_accel[-500:])
    assert ay < 0.6
    fz = vh.static_wheel_loads(ps)
    cf = 2 * tyres[0].cornering_stiffness(fz[0])
    cr = 2 * tyres[1].cornering_stiffness(fz[2])
    f = v.front_mass_fraction
    a, b, wb = v.wheelbase * (1 - f), v.wheelbase * f, v.wheelbase
    m = v.total_mass
    k_us = m * b / (wb * cf) - m * a / (wb * cr)  # rad/(m/s^2)
    r_bicycle = speed * delta / (wb + k_us * speed**2)
    beta_bicycle = (b / wb - m * a * speed**2 / (wb**2 * cr)) * r_bicycle * wb / speed
    assert r == pytest.approx(r_bicycle, rel=0.02)
    assert ay == pytest.approx(speed * r_bicycle, rel=0.02)
    beta = np.mean(run.state[-500:, vh.IV]) / speed
    assert beta == pytest.approx(beta_bicycle, rel=0.05, abs=2e-4)


def test_a_lifted_wheel_carries_no_tyre_force(ps, tyres):
    car = _car(ps, tyres)
    car.reset(20.0)
    ws = np.full(4, 20.0)
    force = np.zeros(4)
    lifted = []
    for k in range(600):
        # Retract the front-left strut hard for 0.2 s: the wheel leaves the road.
        force[0] = -9000.0 if 100 <= k < 300 else 0.0
        car.step(math.radians(1.0), ws, force)
        if car.aux[vh.OUT_FZ] == 0.0:
            lifted.append((car.aux[vh.OUT_FX], car.aux[vh.OUT_FY], car.aux[vh.OUT_X1]))
    assert len(lifted) > 20
    assert all(fx == 0.0 and fy == 0.0 for fx, fy, _ in lifted)
    assert max(x1 for *_, x1 in lifted) > 0.0  # tyre unloaded past its static deflection
    assert car.aux[vh.OUT_FZ] > 0.0  # and back on the road


def test_each_wheel_sees_its_own_track_and_the_rear_the_wheelbase_later(ps, tyres):
    dx = 0.2
    n = 2000
    left = np.zeros(n)
    right = np.zeros(n)
    left[500:] = 0.01  # a 1 cm step on the left track at 100 m
    car = _car(ps, tyres, road_left=left, road_right=right, road_dx=dx)
    car.reset(20.0)
    ws = np.full(4, 20.0)
    f = np.zeros(4)
    zr = []
    s = []
    for _ in range(5500):
        car.step(0.0, ws, f)
        zr.append(car.aux[vh.OUT_ZR:vh.OUT_ZR + 4].copy())
        s.append(car.x[vh.IS])
    zr, s = np.array(zr), np.array(s)
    fl_hit = s[np.argmax(zr[:, 0] > 0.005)]
    rl_hit = s[np.argmax(zr[:, 2] > 0.005)]
    assert fl_hit == pytest.approx(100.0, abs=0.3)
    assert rl_hit - fl_hit == pytest.approx(ps.vehicle.wheelbase, abs=0.05)
    assert np.all(zr[:, 1] == 0.0) and np.all(zr[:, 3] == 0.0)


def test_book_tyres_on_both_axles_are_nearly_neutral(ps):
    # Why the fit scales the front cornering stiffness (see calibration.tyre_fit).
    t = TyreParams()
    run = simulate(vh.FullVehicle(ps, t), StepSteer(20.0, math.radians(1.0), duration=5.0))
    ay = np.mean(run.lateral_accel[-500:])
    assert ay > 0.9 * 400 * math.radians(1.0) / ps.vehicle.wheelbase


class _Brake:
    """Straight braking at a fixed slip on all four wheels."""

    duration = 4.0

    def __init__(self, speed, slip):
        self.initial_speed = speed
        self.slip = slip

    def controls(self, t, car, wheel_speed):
        wheel_speed[:] = car.aux[vh.OUT_VX_WHEEL:vh.OUT_VX_WHEEL + 4] * (1.0 + self.slip)
        return 0.0


@pytest.mark.parametrize("anti", [0.0, 0.5, 1.0])
def test_braking_load_transfer_and_anti_dive(ps, tyres, anti):
    v = ps.vehicle
    car = _car(ps, tyres, anti_dive=anti, anti_squat=anti)
    run = simulate(car, _Brake(35.0, -0.02)).window(3.0)
    sfx = run.aux[:, vh.OUT_FX:vh.OUT_FX + 4].sum(axis=1)
    assert np.all(sfx < -3000.0)
    dfz_front = (run.aux[:, vh.OUT_FZ] + run.aux[:, vh.OUT_FZ + 1]
                 - 2 * vh.static_wheel_loads(ps)[0])
    # Steady longitudinal load transfer (eq 6), the same whatever the link geometry.
    expected = -(v.body_mass / v.total_mass) * sfx * v.cg_height / v.wheelbase
    assert np.mean(dfz_front) == pytest.approx(np.mean(expected), rel=0.02)
    pitch = np.mean(run.state[:, vh.ITHETA])
    tyre_pitch = np.mean(dfz_front) / (v.tyre_stiffness * v.wheelbase)  # tyres alone
    if anti == 1.0:
        assert pitch == pytest.approx(tyre_pitch, rel=0.05)  # the links carry it all
    else:
        assert pitch > 1.5 * tyre_pitch  # nose down on the springs as well
