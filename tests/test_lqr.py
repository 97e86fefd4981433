"""LQR ride control: gain structure, tuning, and the delayed loop in time simulation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import linalg

from learig import metrics
from learig.calibration import lqr
from learig.calibration.ride import RideScenario, design_ride
from learig.calibration.spring import optimal_spring_rate
from learig.control.ride import RideController
from learig.plant_rt.offline import simulate_corner
from learig.plant_rt.physics import road
from learig.plant_rt.physics.corner import CornerPlant
from learig.plant_rt.physics.quarter_car import matrices
from learig.rig.paper import simulate_design


@pytest.fixture(scope="module")
def design(params):
    return design_ride(params, "front", RideScenario())


@pytest.fixture(scope="module")
def runs(design, params):
    return simulate_design(design, params.actuator)


def test_delay_free_gain_has_the_papers_structure(design, params):
    k1, k2, k3, k4 = design.delay_free.K
    ks = params.strut.spring_rate
    assert -1.0 * ks < k2 < -0.85 * ks  # cancels most of the 30 N/mm spring (paper -29 700)
    assert 3e3 < abs(k1) < 5e4  # paper -10 700 N/m
    assert 2e2 < abs(k3) < 5e3 and 2e2 < abs(k4) < 5e3  # paper 925, -530 N s/m


def test_delay_free_gain_minimizes_the_cost(params):
    p = params.quarter_car("front", active=True)
    alpha, beta = 2.5e4, 10.0
    g = lqr.design_delay_free(p, alpha, beta)
    m = matrices(p)
    Q, N, R = lqr.ride_cost(p, alpha, beta)

    def cost(K):  # expected J over initial states x0 ~ N(0, I): trace of P
        Acl = m.A - np.outer(m.B_force, K)
        if np.max(np.linalg.eigvals(Acl).real) >= 0:
            return np.inf  # k2 beyond the spring rate: the body mode diverges
        Qk = Q - np.outer(N, K) - np.outer(K, N) + R * np.outer(K, K)
        return np.trace(linalg.solve_continuous_lyapunov(Acl.T, -Qk))

    best = cost(g.K)
    rng = np.random.default_rng(0)
    assert np.isfinite(best)
    for _ in range(20):
        assert cost(g.K * (1 + 0.01 * rng.standard_normal(4))) > best


def test_tuned_weights_hold_passive_deflections(design):
    for gain_fig in (design.delay_free_road, design.delay_aware_road):
        assert gain_fig.rms_x1 == pytest.approx(design.passive_road.rms_x1, rel=0.005)
        assert gain_fig.rms_x2 <= design.passive_road.rms_x2 * 1.005


def test_delay_free_gain_loses_its_benefit_through_the_delay(runs):
    ideal = metrics.rms(runs["delay_free_ideal"].body_accel)
    delayed = metrics.rms(runs["delay_free_delayed"].body_accel)
    passive = metrics.rms(runs["passive"].body_accel)
    assert ideal / passive < 0.75
    assert delayed / passive > 0.95


def test_delay_aware_gain_in_time_simulation(runs):
    passive, active = runs["passive"], runs["active"]
    ratio = metrics.rms(active.body_accel) / metrics.rms(passive.body_accel)
    # 28.5 % on this road: the delay costs ~1 point against the ideal actuator;
    # the paper's 38 % is not reached at equal RMS x1 (see the issue note).
    assert ratio < 0.75
    for i in (0, 1):
        assert metrics.rms(active.state[:, i]) <= 1.03 * metrics.rms(passive.state[:, i])
    assert metrics.peak(active.force) < 5000.0


def test_frequency_domain_prediction_matches_time_simulation(design, runs):
    pred, run = design.delay_aware_road, runs["active"]
    assert metrics.rms(run.body_accel) == pytest.approx(pred.rms_body_accel, rel=0.02)
    assert metrics.rms(run.state[:, 0]) == pytest.approx(pred.rms_x1, rel=0.02)
    assert metrics.rms(run.force) == pytest.approx(pred.rms_force, rel=0.02)


def test_delayed_loop_lyapunov_matches_time_simulation(params):
    p = params.quarter_car("front", active=True)
    g = lqr.design_delay_aware(p, params.actuator, 2.7e4, 3.3)
    W = road.white_velocity_intensity("B", 22.0)
    pred = lqr.delayed_loop_rms(p, params.actuator, g.K, W)
    prof = road.synthesize("B", 4000.0, seed=4, highpass_cutoff=0.0)
    rv = road.wheel_velocity_input(prof.left, prof.dx, 22.0, 1e-3, int(prof.length / 22e-3))
    run = simulate_corner(CornerPlant(p, params.actuator), rv,
                          RideController(g, 5000.0).update).window(5.0)
    assert metrics.rms(run.body_accel) == pytest.approx(pred.rms_body_accel, rel=0.10)
    assert metrics.rms(run.state[:, 0]) == pytest.approx(pred.rms_x1, rel=0.10)


def test_controller_history_matches_plant_delay_line(params):
    p = params.quarter_car("front", active=True)
    g = lqr.design_delay_aware(p, params.actuator, 2.7e4, 3.3)
    ctrl = RideController(g, params.actuator.peak_force)
    plant = CornerPlant(p, params.actuator)
    rng = np.random.default_rng(1)
    for _ in range(30):
        u = ctrl.update(plant.x, plant.force)
        plant.step(u, float(rng.normal(0, 0.1)))
    assert ctrl.history.newest_first() == plant.delay.newest_first()


def test_optimal_spring_regression_recovers_known_rate():
    rng = np.random.default_rng(2)
    x2 = rng.normal(0, 0.01, 5000)
    force = -1800.0 * x2 + rng.normal(0, 1.0, 5000)
    k, r2 = optimal_spring_rate(force, x2)
    assert k == pytest.approx(1800.0, rel=0.01) and r2 > 0.9


def test_unstable_loop_is_a_design_error(params):
    p = params.quarter_car("front", active=True)
    with pytest.raises(lqr.DesignError, match="unstable"):
        lqr.delayed_loop_rms(p, params.actuator, np.array([0, -2e5, 0, 0]), 1e-4)
