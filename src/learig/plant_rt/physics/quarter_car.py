"""The paper's quarter car, in its four states, with the LEA in the strut.

States (paper Table 2), SI units, deviations from static equilibrium unless
gravity is applied as an input:

====  ==========================================  =====
x1    tyre deflection  ``z_w - z_r`` (+ = unloading)  m
x2    suspension deflection ``z_b - z_w`` (+ = rebound)  m
x3    wheel vertical velocity ``dz_w/dt``            m/s
x4    body vertical velocity ``dz_b/dt``             m/s
====  ==========================================  =====

Inputs: the strut force ``F`` (N, + pushes body up and wheel down, i.e. extends
the strut), the road vertical velocity ``v_r = dz_r/dt`` (m/s) and gravity
``g`` (m/s^2, 0 for deviation coordinates).

.. math::

    \\dot x_1 &= x_3 - v_r \\\\
    \\dot x_2 &= x_4 - x_3 \\\\
    m_w \\dot x_3 &= -k_t x_1 - b_t (x_3 - v_r) + k_s x_2 + b_s (x_4 - x_3) - F - m_w g \\\\
    m_b \\dot x_4 &= -k_s x_2 - b_s (x_4 - x_3) + F - m_b g

The body acceleration :math:`\\dot x_4` depends on ``F`` directly, which is why
the LQR cost on it has a cross term.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from learig import numerics as nm
from learig.plant_rt.params import QuarterCarParams

Array = NDArray[np.float64]

#: Names of the four states, in order.
STATE_NAMES = ("tyre_deflection", "suspension_deflection", "wheel_velocity", "body_velocity")


@dataclass(frozen=True)
class QuarterCarMatrices:
    """Continuous state space ``dx/dt = A x + B_f F + B_r v_r + B_g g``.

    ``body_accel = C_a x + D_a F (+ D_ag g)``; gravity terms separate so the
    deviation model is just ``g = 0``.
    """

    A: Array
    B_force: Array
    B_road: Array
    B_gravity: Array
    C_accel: Array
    D_accel: float


def matrices(p: QuarterCarParams) -> QuarterCarMatrices:
    """Continuous-time matrices of the quarter car with parameters ``p``."""
    mb, mw = p.sprung_mass, p.unsprung_mass
    ks, bs, kt, bt = p.spring_rate, p.damping, p.tyre_rate, p.tyre_damping
    A = np.array(
        [
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, -1.0, 1.0],
            [-kt / mw, ks / mw, -(bs + bt) / mw, bs / mw],
            [0.0, -ks / mb, bs / mb, -bs / mb],
        ]
    )
    B_force = np.array([0.0, 0.0, -1.0 / mw, 1.0 / mb])
    B_road = np.array([-1.0, 0.0, bt / mw, 0.0])
    B_gravity = np.array([0.0, 0.0, -1.0, -1.0])
    return QuarterCarMatrices(
        A=A,
        B_force=B_force,
        B_road=B_road,
        B_gravity=B_gravity,
        C_accel=A[3].copy(),
        D_accel=1.0 / mb,
    )


def natural_frequencies(p: QuarterCarParams) -> tuple[float, float]:
    """Undamped body-bounce and wheel-hop frequencies, Hz, from the model's eigenvalues."""
    m = matrices(p.with_(damping=0.0, tyre_damping=0.0))
    w = np.sort(np.abs(np.linalg.eigvals(m.A).imag))
    w = w[w > 1e-9]
    return float(w[0] / (2 * math.pi)), float(w[-1] / (2 * math.pi))


def static_equilibrium(p: QuarterCarParams) -> Array:
    """State at rest under gravity: ``x1`` and ``x2`` are the static deflections, m.

    Solves ``0 = A x + B_g g`` (negative values: the tyre and the spring are
    compressed).
    """
    m = matrices(p)
    # Velocities are zero at rest; the 2x2 displacement block gives the rest.
    K = -m.A[2:, :2]
    rhs = m.B_gravity[2:] * p.gravity
    disp = nm.solve(K, rhs)
    return np.array([disp[0], disp[1], 0.0, 0.0])


def discretize(
    A: Array, B: Array, dt: float
) -> tuple[Array, Array]:
    """Exact zero-order-hold discretization: ``x[k+1] = Ad x[k] + Bd u[k]``.

    Parameters
    ----------
    A : ndarray, (n, n)
    B : ndarray, (n, m)
    dt : float
        Sample time, s.
    """
    n, mcols = A.shape[0], B.shape[1]
    M = np.zeros((n + mcols, n + mcols))
    M[:n, :n] = A
    M[:n, n:] = B
    E = nm.expm(M * dt)
    return E[:n, :n], E[:n, n:]


def with_actuator_lag(m: QuarterCarMatrices, time_constant: float) -> tuple[Array, Array, Array]:
    """The quarter car with a first-order actuator lag as a fifth state.

    State ``[x1, x2, x3, x4, F]``; inputs ``[u, v_r, g]`` where ``u`` is the
    force command reaching the lag (after any transport delay) and ``F`` the
    actual strut force, N.

    Returns
    -------
    A5 : ndarray, (5, 5)
    B5 : ndarray, (5, 3)
    C5 : ndarray, (5,)
        Body acceleration ``= C5 @ state`` (plus ``-g``).
    """
    A5 = np.zeros((5, 5))
    A5[:4, :4] = m.A
    A5[:4, 4] = m.B_force
    A5[4, 4] = -1.0 / time_constant
    B5 = np.zeros((5, 3))
    B5[4, 0] = 1.0 / time_constant
    B5[:4, 1] = m.B_road
    B5[:4, 2] = m.B_gravity
    C5 = np.zeros(5)
    C5[:4] = m.C_accel
    C5[4] = m.D_accel
    return A5, B5, C5
