"""The magic-formula tyre: closed forms of its own coefficients, symmetry, lifting."""

from __future__ import annotations

import math

import numpy as np
import pytest

from learig.plant_rt.physics.tyre import PACEJKA_2006_205_60R15, TyreParams, tyre_forces


@pytest.fixture(scope="module")
def tyre() -> TyreParams:
    return TyreParams()


@pytest.mark.parametrize("fz", [2000.0, 4000.0, 6500.0])
def test_cornering_stiffness_matches_closed_form(tyre, fz):
    a = 1e-5
    _, fy = tyre_forces(tyre, fz, 0.0, a)
    assert -fy / a == pytest.approx(tyre.cornering_stiffness(fz), rel=1e-4)


def test_book_cornering_stiffness_at_nominal_load(tyre):
    c = PACEJKA_2006_205_60R15
    expected = abs(c["PKY1"]) * c["FNOMIN"] * math.sin(2 * math.atan(1 / c["PKY2"]))
    assert tyre.cornering_stiffness(c["FNOMIN"]) == pytest.approx(expected)
    assert 40e3 < expected < 50e3  # N/rad, a passenger-car tyre


@pytest.mark.parametrize("fz", [3000.0, 4000.0, 6000.0])
def test_peak_lateral_force_is_mu_times_load(tyre, fz):
    alpha = np.radians(np.linspace(0.0, 30.0, 3001))
    _, fy = tyre_forces(tyre, fz, 0.0, alpha)
    assert np.max(np.abs(fy)) == pytest.approx(tyre.peak_friction(fz) * fz, rel=2e-3)


def test_friction_scaling_scales_the_peak_not_the_stiffness(tyre):
    low = tyre.with_scaling(0.85, 1.0)
    assert low.peak_friction() == pytest.approx(0.85 * tyre.peak_friction())
    assert low.cornering_stiffness(4000.0) == pytest.approx(tyre.cornering_stiffness(4000.0))


def test_symmetric_in_slip_angle_and_opposes_it(tyre):
    a = np.radians([0.5, 2.0, 6.0, 12.0])
    _, fp = tyre_forces(tyre, 4000.0, 0.02, a)
    _, fm = tyre_forces(tyre, 4000.0, 0.02, -a)
    assert np.all(fp < 0)  # ISO: lateral force opposes the slip
    np.testing.assert_allclose(fp, -fm, rtol=1e-12)


def test_zero_slip_gives_zero_force(tyre):
    fx, fy = tyre_forces(tyre, 4000.0, 0.0, 0.0)
    assert fx == 0.0 and fy == 0.0


def test_combined_slip_reduces_each_force(tyre):
    fx_pure, _ = tyre_forces(tyre, 4000.0, 0.05, 0.0)
    _, fy_pure = tyre_forces(tyre, 4000.0, 0.0, math.radians(4))
    fx_c, fy_c = tyre_forces(tyre, 4000.0, 0.05, math.radians(4))
    assert 0 < fx_c < fx_pure
    assert fy_pure < fy_c < 0


def test_longitudinal_stiffness_and_sign(tyre):
    k = 1e-6
    fx, _ = tyre_forces(tyre, 4000.0, k, 0.0)
    c = PACEJKA_2006_205_60R15
    assert fx / k == pytest.approx(4000.0 * c["PKX1"], rel=1e-4)
    fxb, _ = tyre_forces(tyre, 4000.0, -0.1, 0.0)
    assert fxb < 0


@pytest.mark.parametrize("fz", [0.0, -100.0])
def test_lifted_tyre_gives_no_force(tyre, fz):
    fx, fy = tyre_forces(tyre, fz, 0.1, 0.1)
    assert fx == 0.0 and fy == 0.0


def test_force_falls_smoothly_to_zero_as_the_load_goes(tyre):
    fz = np.array([1000.0, 100.0, 10.0, 1.0])
    _, fy = tyre_forces(tyre, fz, 0.0, math.radians(3))
    assert np.all(np.diff(np.abs(fy)) < 0)
    assert abs(fy[-1]) < 5.0
