"""learig.numerics: fdlibm-accurate, the same bits on every CPU, matrices as scipy's."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import linalg, signal

from learig import numerics as nm
from learig.plant_rt.params import load_params
from learig.plant_rt.physics import road
from learig.plant_rt.physics.quarter_car import discretize, matrices


def _ulps(ours: np.ndarray, ref: np.ndarray) -> np.ndarray:
    return np.abs(ours - ref) / np.spacing(np.abs(ref))


RNG = np.random.default_rng(2026)
ANGLES = np.concatenate([RNG.uniform(-10, 10, 4000), RNG.uniform(-1e5, 1e5, 1000),
                         10.0 ** RNG.uniform(-12, 0, 500)])


@pytest.mark.parametrize(("name", "xs"), [
    ("sin", ANGLES), ("cos", ANGLES),
    ("atan", np.concatenate([ANGLES, 10.0 ** RNG.uniform(-10, 20, 500)])),
    ("exp", np.concatenate([RNG.uniform(-745, 709, 3000), RNG.uniform(-2, 2, 2000)])),
    ("log", np.concatenate([10.0 ** RNG.uniform(-300, 300, 3000), RNG.uniform(0.5, 2, 2000),
                            1 + 10.0 ** RNG.uniform(-15, -1, 500)])),
])
def test_within_one_ulp_of_glibc(name, xs):
    """fdlibm is within 1 ulp of the true value, glibc within 1 ulp too: the two can
    differ by at most 2 ulp (1 measured), and mostly agree."""
    ours = np.array([getattr(nm, name)(x) for x in xs])
    ref = np.array([getattr(math, name)(x) for x in xs])
    u = _ulps(ours, ref)
    assert u.max() <= 2.0
    assert (ours == ref).mean() > 0.8


def test_atan2_within_one_ulp_and_its_special_cases():
    y, x = RNG.uniform(-10, 10, 3000), RNG.uniform(-10, 10, 3000)
    ours = np.array([nm.atan2(a, b) for a, b in zip(y, x, strict=True)])
    ref = np.array([math.atan2(a, b) for a, b in zip(y, x, strict=True)])
    assert _ulps(ours, ref).max() <= 2.0
    inf = math.inf
    for a, b in [(0.0, -1.0), (-0.0, -1.0), (0.0, 0.0), (-0.0, 0.0), (0.0, -0.0), (1.0, 0.0),
                 (-1.0, -0.0), (inf, inf), (inf, -inf), (-inf, 1.0), (1.0, inf), (1.0, -inf),
                 (-1.0, -inf), (1e300, 1e-300), (1e-300, -1e300), (-2.0, 1.0)]:
        want = math.atan2(a, b)
        got = nm.atan2(a, b)
        assert got == pytest.approx(want, abs=4e-16)
        assert math.copysign(1.0, got) == math.copysign(1.0, want), (a, b)


def test_special_values():
    nan, inf = math.nan, math.inf
    for f in (nm.sin, nm.cos, nm.atan, nm.exp, nm.log):
        assert math.isnan(f(nan))
    assert math.isnan(nm.sin(inf)) and math.isnan(nm.cos(-inf))
    assert nm.exp(inf) == inf and nm.exp(-inf) == 0.0 and nm.exp(800.0) == inf
    assert nm.exp(0.0) == 1.0 and nm.log(1.0) == 0.0
    assert nm.log(0.0) == -inf and math.isnan(nm.log(-1.0)) and nm.log(inf) == inf
    assert nm.atan(inf) == math.pi / 2 and nm.atan(-inf) == -math.pi / 2
    assert nm.sin(-0.0) == 0.0 and math.copysign(1, nm.sin(-0.0)) == -1.0
    assert nm.atan(1.0) == math.pi / 4 and nm.atan2(1.0, 1.0) == math.pi / 4


#: Bits of a few values, written on the machine that wrote tests/golden: the same on
#: every CPU (CI checks them again with numpy's, numba's and glibc's SIMD paths off).
PINNED = {
    "sin": [(1.0, "0x1.aed548f090ceep-1"), (-3.0, "-0x1.210386db6d55bp-3"),
            (100.5, "-0x1.fb3f833470ff1p-6"), (100000.25, "-0x1.b36c03d8ef22dp-3")],
    "cos": [(0.5, "0x1.c1528065b7d50p-1"), (2.0, "-0x1.aa22657537205p-2"),
            (10.0, "-0x1.ad9ac890c6b1fp-1")],
    "atan": [(0.5, "0x1.dac670561bb4fp-2"), (2.0, "0x1.1b6e192ebbe44p+0"),
             (10.0, "0x1.789bd2c160054p+0")],
    "exp": [(0.5, "0x1.a61298e1e069cp+0"), (-3.0, "0x1.97db0ccceb0afp-5"),
            (100.5, "0x1.fcc37a76f9e76p+144")],
    "log": [(3.0, "0x1.193ea7aad030ap+0"), (0.001, "-0x1.ba18a998fffa0p+2"),
            (100000.25, "0x1.7069e7e85799fp+3")],
}


@pytest.mark.parametrize("name", sorted(PINNED))
def test_pinned_bits(name):
    for x, bits in PINNED[name]:
        assert getattr(nm, name)(x).hex() == bits, (name, x)


def test_array_forms_equal_the_scalar_ones():
    x = RNG.uniform(-20, 20, (7, 11))
    for arr, one in ((nm.sin_array, nm.sin), (nm.cos_array, nm.cos), (nm.exp_array, nm.exp)):
        out = arr(x)
        assert out.shape == x.shape
        assert all(out.flat[i] == one(x.flat[i]) for i in range(x.size))
    p = RNG.uniform(0.01, 100, 500)
    assert np.allclose(nm.pow_array(p, -2.0), p ** -2.0, rtol=1e-14, atol=0)
    with pytest.raises(ValueError, match="positive"):
        nm.pow_array([1.0, 0.0], 2.0)


def test_expm_closed_forms():
    t, w = 0.7, 3.0
    rot = nm.expm(np.array([[0.0, -w], [w, 0.0]]) * t)
    c, s = math.cos(w * t), math.sin(w * t)
    assert np.allclose(rot, [[c, -s], [s, c]], rtol=0, atol=1e-15)
    assert np.array_equal(nm.expm(np.array([[0.0, 2.0], [0.0, 0.0]])), [[1.0, 2.0], [0.0, 1.0]])
    d = nm.expm(np.diag([-1.0, 0.5, 20.0]))  # 20 > theta13: scaled and squared
    assert np.allclose(np.diag(d), np.exp([-1.0, 0.5, 20.0]), rtol=1e-13, atol=0)
    with pytest.raises(ValueError, match="square"):
        nm.expm(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="finite"):
        nm.expm(np.array([[math.nan]]))


def test_discretisation_matches_scipy():
    """The quarter car's exact discretisation, with the actuator input, as scipy's expm."""
    m = matrices(load_params().quarter_car("front", active=True))
    B = np.column_stack([m.B_force, m.B_road])
    for dt in (1e-3, 1e-2, 0.1):
        Ad, Bd = discretize(m.A, B, dt)
        M = np.zeros((6, 6))
        M[:4, :4], M[:4, 4:] = m.A, B
        E = linalg.expm(M * dt)
        # within 1e-12 of each block's largest entry (scipy's own error is of that order)
        for ours, ref in ((Ad, E[:4, :4]), (Bd, E[:4, 4:])):
            assert np.max(np.abs(ours - ref)) <= 1e-12 * np.max(np.abs(ref))


def test_solve():
    a = np.array([[4.0, -2.0, 1.0], [-2.0, 4.0, -2.0], [1.0, -2.0, 4.0]])
    x = np.array([1.0, -2.0, 3.0])
    assert np.allclose(nm.solve(a, a @ x), x, rtol=1e-15, atol=1e-15)
    assert np.allclose(nm.solve(a, np.eye(3)) @ a, np.eye(3), atol=1e-15)
    assert np.allclose(nm.solve([[0.0, 1.0], [1.0, 0.0]], [2.0, 3.0]), [3.0, 2.0])  # pivots
    with pytest.raises(ValueError, match="singular"):
        nm.solve([[1.0, 2.0], [2.0, 4.0]], [1.0, 1.0])


@pytest.mark.parametrize(("wn", "padlen"), [(0.002, 3000), (0.05, 100), (0.3, 0)])
def test_road_highpass_equals_scipy_sosfiltfilt(wn, padlen):
    x = np.cumsum(RNG.standard_normal(20000)) * 1e-3
    ref = signal.sosfiltfilt(signal.butter(2, wn, btype="highpass", output="sos"), x,
                             padlen=padlen)
    ours = road._filtfilt(road._butter2_highpass(wn), x, padlen)
    assert np.max(np.abs(ours - ref)) <= 1e-11 * np.max(np.abs(ref))
