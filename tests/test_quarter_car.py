"""Quarter-car model and LEA model against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate

from learig.calibration.lqr import covariance_continuous, passive_rms
from learig.lea import DelayLine, LeaActuator, electrical_power
from learig.plant_rt.offline import simulate_corner
from learig.plant_rt.physics import road
from learig.plant_rt.physics.corner import CornerPlant
from learig.plant_rt.physics.quarter_car import matrices, natural_frequencies, static_equilibrium


def _two_mass_frequencies(mb, mw, ks, kt):
    # det([[ks + kt - mw w2, -ks], [-ks, ks - mb w2]]) = 0
    a = mb * mw
    b = -(mb * (ks + kt) + mw * ks)
    c = ks * kt
    disc = math.sqrt(b * b - 4 * a * c)
    w2 = sorted(((-b - disc) / (2 * a), (-b + disc) / (2 * a)))
    return [math.sqrt(w) / (2 * math.pi) for w in w2]


def test_natural_frequencies_match_closed_form(params):
    for corner in ("front", "rear"):
        p = params.quarter_car(corner)
        body, wheel = natural_frequencies(p)
        exact = _two_mass_frequencies(p.sprung_mass, p.unsprung_mass, p.spring_rate, p.tyre_rate)
        assert body == pytest.approx(exact[0], rel=1e-9)
        assert wheel == pytest.approx(exact[1], rel=1e-9)
        # The textbook approximations: ~1 Hz body bounce, ~10 Hz wheel hop.
        k_ride = p.spring_rate * p.tyre_rate / (p.spring_rate + p.tyre_rate)
        assert body == pytest.approx(math.sqrt(k_ride / p.sprung_mass) / (2 * math.pi), rel=0.03)
        assert wheel == pytest.approx(
            math.sqrt((p.spring_rate + p.tyre_rate) / p.unsprung_mass) / (2 * math.pi), rel=0.03
        )
        assert 0.9 < body < 1.3 and 9.0 < wheel < 12.0


def test_static_deflection_matches_closed_form(params):
    p = params.quarter_car("front")
    x = static_equilibrium(p)
    g = p.gravity
    assert x[1] == pytest.approx(-p.sprung_mass * g / p.spring_rate, rel=1e-12)
    assert x[0] == pytest.approx(-(p.sprung_mass + p.unsprung_mass) * g / p.tyre_rate, rel=1e-12)


def test_plant_with_gravity_settles_at_static_deflection(params):
    p = params.quarter_car("front")
    plant = CornerPlant(p, params.actuator, 1e-3, gravity=True)
    for _ in range(20000):
        plant.step(0.0, 0.0)
    assert plant.x[0] == pytest.approx(static_equilibrium(p)[0], rel=1e-6)
    assert plant.x[1] == pytest.approx(static_equilibrium(p)[1], rel=1e-6)
    assert plant.body_accel == pytest.approx(0.0, abs=1e-6)


def test_step_is_exact_against_ode_solver(params):
    p = params.quarter_car("front")
    plant = CornerPlant(p, params.actuator, 1e-3)
    m = matrices(p)
    x0 = np.array([0.002, -0.01, 0.1, -0.05])
    plant.reset(np.append(x0, 0.0))
    v_r = 0.03
    for _ in range(50):
        plant.step(0.0, v_r)
    sol = integrate.solve_ivp(lambda t, x: m.A @ x + m.B_road * v_r, (0, 0.05), x0,
                              rtol=1e-11, atol=1e-13)
    assert np.allclose(plant.x[:4], sol.y[:, -1], rtol=1e-7, atol=1e-10)


def test_covariance_matches_single_dof_closed_form():
    # Mass on spring and damper driven by white road velocity w: y = z - z_r.
    m, k, c, W = 400.0, 20000.0, 1500.0, 3e-4
    A = np.array([[0.0, 1.0], [-k / m, -c / m]])
    G = np.array([-1.0, c / m])
    P = covariance_continuous(A, G, W)
    a, b = k / m, c / m
    assert P[0, 0] == pytest.approx(W * m / (2 * c))
    assert P[0, 1] == pytest.approx(-W / 2)
    assert P[1, 1] == pytest.approx(W * (a + b * b) / (2 * b))


def test_quarter_car_lyapunov_matches_spectral_integral(params):
    p = params.quarter_car("front")
    m = matrices(p)
    W = road.white_velocity_intensity("B", 22.0)
    rms = passive_rms(p, W)
    w = np.linspace(0.0, 2 * np.pi * 400.0, 400001)
    H = np.array([np.linalg.solve(1j * wi * np.eye(4) - m.A, m.B_road) for wi in w[::100]])
    wh = w[::100]
    # Two-sided density W over all frequencies: var = (1/pi) integral_0^inf |H|^2 W dw.
    var_x1 = np.trapezoid(np.abs(H[:, 0]) ** 2, wh) * W / np.pi
    acc = H @ m.C_accel
    var_a = np.trapezoid(np.abs(acc) ** 2, wh) * W / np.pi
    assert math.sqrt(var_x1) == pytest.approx(rms.rms_x1, rel=0.01)
    assert math.sqrt(var_a) == pytest.approx(rms.rms_body_accel, rel=0.02)


def test_time_simulation_on_iso_road_matches_lyapunov(params):
    p = params.quarter_car("front")
    prof = road.synthesize("B", 4000.0, seed=11, highpass_cutoff=0.0)
    speed, dt = 22.0, 1e-3
    rv = road.wheel_velocity_input(prof.left, prof.dx, speed, dt, int(prof.length / speed / dt))
    run = simulate_corner(CornerPlant(p, params.actuator, dt), rv).window(5.0)
    ref = passive_rms(p, road.white_velocity_intensity("B", speed))
    # The 0.2 m grid rolls the road velocity off above ~50 Hz: a few % low.
    assert np.sqrt(np.mean(run.state[:, 1] ** 2)) == pytest.approx(ref.rms_x2, rel=0.10)
    assert np.sqrt(np.mean(run.state[:, 0] ** 2)) == pytest.approx(ref.rms_x1, rel=0.10)
    assert np.sqrt(np.mean(run.body_accel**2)) == pytest.approx(ref.rms_body_accel, rel=0.10)


def test_actuator_step_response_is_delay_plus_first_order_lag(params):
    act = params.actuator
    dt = 1e-4
    lea = LeaActuator(act, dt)
    t = np.arange(1, 400) * dt
    f = np.array([lea.step(1000.0) for _ in t])
    tau = act.time_constant
    expected = np.where(t > act.delay, 1000.0 * (1 - np.exp(-(t - act.delay) / tau)), 0.0)
    assert np.max(np.abs(f - expected)) < 1000.0 * dt / tau  # within one step of the lag
    assert np.all(f[t <= act.delay - dt] == 0.0)


def test_force_never_exceeds_peak(params):
    lea = LeaActuator(params.actuator, 1e-3)
    out = [lea.step(c) for c in np.linspace(-2e4, 2e4, 500)]
    assert max(abs(v) for v in out) <= params.actuator.peak_force
    plant = CornerPlant(params.quarter_car("front", active=True), params.actuator)
    for _ in range(200):
        plant.step(1e5, 0.0)
    assert plant.force <= params.actuator.peak_force


def test_plant_lag_matches_standalone_actuator(params):
    plant = CornerPlant(params.quarter_car("front", active=True), params.actuator, 1e-3)
    lea = LeaActuator(params.actuator, 1e-3)
    for k in range(100):
        cmd = 500.0 * math.sin(0.1 * k)
        plant.step(cmd, 0.0)
        assert plant.force == pytest.approx(lea.step(cmd), abs=1e-9)


def test_delay_line_order():
    d = DelayLine(3)
    outs = [d.push(v) for v in (1.0, 2.0, 3.0, 4.0, 5.0)]
    assert outs == [0.0, 0.0, 0.0, 1.0, 2.0]
    assert d.newest_first() == [5.0, 4.0, 3.0]
    assert DelayLine(0).push(7.0) == 7.0


def test_electrical_power_motoring_and_regeneration(params):
    act = params.actuator
    # Pushing along the motion: motoring, mechanical power plus copper loss.
    assert electrical_power(1000.0, 0.1, act) == pytest.approx(
        100.0 + act.winding_resistance * (1000.0 / act.force_constant) ** 2
    )
    # Resisting fast motion (damping): regenerating, negative.
    assert electrical_power(-1000.0, 0.5, act) < 0
