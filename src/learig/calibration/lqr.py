"""LQR ride control of the quarter car (paper section 4.1 and 5.2).

Cost (paper eq 9):

.. math:: J = \\int_0^\\infty \\alpha x_1^2 + \\beta x_2^2 + \\dot x_4^2 \\, dt

and since :math:`\\dot x_4 = C_a x + F / m_b` depends on the force, the cost
has a cross term: ``J = ∫ x'Qx + 2 x'N F + R F^2`` with ``Q = diag(α, β, 0, 0)
+ C_a'C_a``, ``N = C_a'/m_b``, ``R = 1/m_b^2``.

Sign convention of the gains: the force demand is ``F = -K x`` with ``F``
extending the strut (pushing the body up), ``x2 = z_b - z_w``. The coil
spring pushes the body with ``-k_s x2``, so a negative ``K[1]`` near
``-k_s`` cancels the spring (the paper's ``-29700`` against 30 N/mm).

Two designs:

* :func:`design_delay_free`: the paper's continuous LQR, which assumes the
  force acts at once.
* :func:`design_delay_aware`: a discrete LQR at the loop rate on the state
  augmented with the actuator lag (the actual force) and the delay line (the
  commands still in flight), with the same cost integrated exactly over each
  step. The controller then needs the commands it sent in the last 10 ms and
  the actual force, both of which the drive knows.

:func:`tune_alpha_beta` finds ``α, β`` so that the active RMS ``x1`` and
``x2`` on a white road-velocity input equal the passive ones (the paper's
tuning), from Lyapunov covariances.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import linalg, optimize

from learig.control.gains import RideGain
from learig.errors import DesignError
from learig.lea import delay_steps
from learig.plant_rt.params import ActuatorParams, QuarterCarParams
from learig.plant_rt.physics.quarter_car import discretize, matrices, with_actuator_lag

Array = NDArray[np.float64]

#: Relative weight on the force command in the delay-aware design. The delayed
#: plant's cost does not see the command within its own step, so the discrete
#: Riccati equation needs a small explicit weight: 0.1 % of the paper's
#: ``1/m_b^2`` (per second). Results are insensitive to it within a decade.
COMMAND_WEIGHT_FRACTION = 1e-3


@dataclass(frozen=True)
class RmsFigures:
    """Root-mean-square responses on a white road-velocity input, SI units."""

    rms_x1: float
    rms_x2: float
    rms_body_accel: float
    rms_force: float

    def as_dict(self) -> dict[str, float]:
        """Keys ``rms_x1`` (m), ``rms_x2`` (m), ``rms_body_accel`` (m/s^2), ``rms_force`` (N)."""
        return {
            "rms_x1": self.rms_x1,
            "rms_x2": self.rms_x2,
            "rms_body_accel": self.rms_body_accel,
            "rms_force": self.rms_force,
        }


def ride_cost(p: QuarterCarParams, alpha: float, beta: float) -> tuple[Array, Array, float]:
    """Weights ``Q (4x4), N (4,), R`` of the paper's cost for the quarter car ``p``."""
    m = matrices(p)
    C, D = m.C_accel, m.D_accel
    Q = np.diag([alpha, beta, 0.0, 0.0]) + np.outer(C, C)
    return Q, C * D, D * D


def design_delay_free(p: QuarterCarParams, alpha: float, beta: float) -> RideGain:
    """The paper's continuous LQR gain (force assumed to act at once).

    Parameters
    ----------
    p : QuarterCarParams
        The active corner (LEA spring, no passive damping).
    alpha, beta : float
        Weights on tyre and suspension deflection, 1/s^4.
    """
    m = matrices(p)
    Q, N, R = ride_cost(p, alpha, beta)
    B = m.B_force[:, None]
    try:
        P = linalg.solve_continuous_are(m.A, B, Q, np.array([[R]]), s=N[:, None])
    except (ValueError, np.linalg.LinAlgError) as err:
        raise DesignError(f"continuous Riccati equation failed: {err}") from err
    K = (B.T @ P + N[None, :]) / R
    return RideGain(K=K.ravel(), alpha=alpha, beta=beta)


def delayed_plant(
    p: QuarterCarParams, actuator: ActuatorParams, dt: float, level_hz: float = 0.0
) -> tuple[Array, Array, Array, int]:
    """Discrete quarter car with actuator lag and delay line, for design.

    State ``z = [x1, x2, x3, x4, F, u[k-1], ..., u[k-n]]``, and with
    ``level_hz > 0`` one more: ``q``, the controller's first-order low-pass
    of ``x2`` (``q[k+1] = a q[k] + (1 - a) x2[k]``, ``a = exp(-2 pi f dt)``).

    Returns
    -------
    Az, Bz : ndarray
        ``z[k+1] = Az z[k] + Bz u[k] + Gz v_r[k]``.
    Gz : ndarray
        Road-velocity input vector (ZOH).
    n : int
        Delay in samples.
    """
    n = delay_steps(actuator, dt)
    A5, B5, _ = with_actuator_lag(matrices(p), actuator.time_constant)
    Ad, Bd = discretize(A5, B5, dt)
    nz = 5 + n
    Az = np.zeros((nz, nz))
    Bz = np.zeros(nz)
    Gz = np.zeros(nz)
    Az[:5, :5] = Ad
    Gz[:5] = Bd[:, 1]
    if n == 0:
        Bz[:5] = Bd[:, 0]
    else:
        Az[:5, 5 + n - 1] = Bd[:, 0]  # the oldest command acts over this step
        Bz[5] = 1.0
        for j in range(1, n):
            Az[5 + j, 5 + j - 1] = 1.0
    if level_hz > 0:
        a = math.exp(-2.0 * math.pi * level_hz * dt)
        Az = np.pad(Az, ((0, 1), (0, 1)))
        Az[nz, 1] = 1.0 - a
        Az[nz, nz] = a
        Bz, Gz = np.append(Bz, 0.0), np.append(Gz, 0.0)
    return Az, Bz, Gz, n


def _step_cost(p: QuarterCarParams, actuator: ActuatorParams, alpha: float, beta: float,
               dt: float) -> Array:
    """Cost of one step over ``[s, u_held]`` (6x6), integrated exactly (Van Loan)."""
    A5, B5, C5 = with_actuator_lag(matrices(p), actuator.time_constant)
    Ah = np.zeros((6, 6))
    Ah[:5, :5] = A5
    Ah[:5, 5] = B5[:, 0]
    Qh = np.zeros((6, 6))
    Qh[:5, :5] = np.diag([alpha, beta, 0.0, 0.0, 0.0]) + np.outer(C5, C5)
    M = np.zeros((12, 12))
    M[:6, :6] = -Ah.T
    M[:6, 6:] = Qh
    M[6:, 6:] = Ah
    E = linalg.expm(M * dt)
    Qd = E[6:, 6:].T @ E[:6, 6:]
    return 0.5 * (Qd + Qd.T)


def design_delay_aware(
    p: QuarterCarParams, actuator: ActuatorParams, alpha: float, beta: float, dt: float = 1e-3,
    *, level_hz: float = 0.0, level_weight: float = 0.0,
) -> RideGain:
    """Discrete LQR for the delayed, lagged actuator, same cost as the paper.

    With ``level_hz > 0`` the cost gains a frequency-shaped term
    ``level_weight * q^2`` on the low-passed suspension deflection ``q`` (see
    :func:`delayed_plant`): the optimal gain then keeps part of the coil
    spring's static stiffness (levelling) while the ride part stays optimal
    above ``level_hz``. Without it the LQR cancels nearly all of the spring,
    statically too, and quasi-static loads (load transfer, jacking, dive)
    move the body freely.

    Parameters
    ----------
    p : QuarterCarParams
        The active corner.
    actuator : ActuatorParams
        Delay and bandwidth of the LEA.
    alpha, beta : float
        Cost weights, 1/s^4.
    dt : float
        Controller sample time, s.
    """
    Az, Bz, _, n = delayed_plant(p, actuator, dt)
    nz = Az.shape[0]
    Qs = _step_cost(p, actuator, alpha, beta, dt)
    # Map the [s (5), u_held] cost onto z and u.
    E = np.zeros((6, nz + 1))
    E[:5, :5] = np.eye(5)
    if n == 0:
        E[5, nz] = 1.0
    else:
        E[5, 5 + n - 1] = 1.0
    Qfull = E.T @ Qs @ E
    Q, S, R = Qfull[:nz, :nz], Qfull[:nz, nz], float(Qfull[nz, nz])
    R += COMMAND_WEIGHT_FRACTION * dt / p.sprung_mass**2
    if level_hz > 0:
        Az, Bz, _, n = delayed_plant(p, actuator, dt, level_hz)
        Q = np.pad(Q, ((0, 1), (0, 1)))
        Q[nz, nz] = level_weight * dt
        S = np.append(S, 0.0)
    B = Bz[:, None]
    try:
        P = linalg.solve_discrete_are(Az, B, Q, np.array([[R]]), s=S[:, None])
    except (ValueError, np.linalg.LinAlgError) as err:
        raise DesignError(f"discrete Riccati equation failed: {err}") from err
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ Az + S[None, :])
    return RideGain(K=K.ravel(), alpha=alpha, beta=beta, dt=dt, n_delay=n,
                    level_hz=level_hz if level_hz > 0 else 0.0,
                    level_weight=level_weight if level_hz > 0 else 0.0)


def covariance_continuous(A: Array, G: Array, W: float) -> Array:
    """Stationary covariance of ``dx/dt = A x + G w``, ``w`` white of intensity ``W``.

    Solves the Lyapunov equation ``A P + P A' + G W G' = 0``.

    Raises
    ------
    DesignError
        When ``A`` is not stable (no stationary covariance).
    """
    if np.max(np.linalg.eigvals(A).real) >= 0:
        raise DesignError("system is not asymptotically stable: no stationary covariance")
    G = np.atleast_2d(G).reshape(A.shape[0], -1)
    P = linalg.solve_continuous_lyapunov(A, -W * (G @ G.T))
    return 0.5 * (P + P.T)


def noise_covariance_discrete(A: Array, G: Array, W: float, dt: float) -> Array:
    """Covariance added over one step by continuous white noise ``G w`` (Van Loan)."""
    n = A.shape[0]
    G = np.atleast_2d(G).reshape(n, -1)
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = W * (G @ G.T)
    M[n:, n:] = A.T
    E = linalg.expm(M * dt)
    Qn = E[n:, n:].T @ E[:n, n:]
    return 0.5 * (Qn + Qn.T)


def passive_rms(p: QuarterCarParams, W: float) -> RmsFigures:
    """RMS of the passive quarter car on white road velocity of intensity ``W`` (m^2/s^3)."""
    m = matrices(p)
    P = covariance_continuous(m.A, m.B_road, W)
    c = m.C_accel
    return RmsFigures(
        rms_x1=math.sqrt(P[0, 0]),
        rms_x2=math.sqrt(P[1, 1]),
        rms_body_accel=math.sqrt(c @ P @ c),
        rms_force=0.0,
    )


def delay_free_rms(p: QuarterCarParams, gain: RideGain, W: float) -> RmsFigures:
    """RMS with the delay-free gain on an ideal actuator (continuous Lyapunov)."""
    m = matrices(p)
    K = gain.state_gain
    Acl = m.A - np.outer(m.B_force, K)
    P = covariance_continuous(Acl, m.B_road, W)
    c = m.C_accel - m.D_accel * K
    return RmsFigures(
        rms_x1=math.sqrt(P[0, 0]),
        rms_x2=math.sqrt(P[1, 1]),
        rms_body_accel=math.sqrt(c @ P @ c),
        rms_force=math.sqrt(K @ P @ K),
    )


def _unpack(K: Array | RideGain | None) -> tuple[Array | None, float]:
    """Gain vector and levelling corner of a gain given as an array or a RideGain."""
    if isinstance(K, RideGain):
        return K.K, K.level_hz
    return K, 0.0


def delayed_loop_rms(
    p: QuarterCarParams, actuator: ActuatorParams, K: Array | RideGain, W: float,
    dt: float = 1e-3,
) -> RmsFigures:
    """RMS of a gain run at ``dt`` through the delayed, lagged actuator.

    ``K`` is either a 4-gain on ``x1..x4`` (the delay-free design, run as
    it is) or a delay-aware gain on the augmented state. The road noise
    enters the plant as continuous white noise over each step.

    Raises
    ------
    DesignError
        When the loop is unstable.
    """
    K, level_hz = _unpack(K)
    Az, Bz, _, _n = delayed_plant(p, actuator, dt, level_hz)
    nz = Az.shape[0]
    Kz = np.zeros(nz)
    Kz[: min(K.size, nz)] = K[:nz]
    Acl = Az - np.outer(Bz, Kz)
    if np.max(np.abs(np.linalg.eigvals(Acl))) >= 1.0:
        raise DesignError("closed loop through the delayed actuator is unstable")
    A5, B5, C5 = with_actuator_lag(matrices(p), actuator.time_constant)
    Qn = np.zeros((nz, nz))
    Qn[:5, :5] = noise_covariance_discrete(A5, B5[:, 1], W, dt)
    P = linalg.solve_discrete_lyapunov(Acl, Qn)
    P = 0.5 * (P + P.T)
    cz = np.zeros(nz)
    cz[:5] = C5
    return RmsFigures(
        rms_x1=math.sqrt(P[0, 0]),
        rms_x2=math.sqrt(P[1, 1]),
        rms_body_accel=math.sqrt(cz @ P @ cz),
        rms_force=math.sqrt(P[4, 4]),
    )


@dataclass(frozen=True)
class SampledSpectrum:
    """Power of a sampled input record lumped into narrow frequency bands.

    ``sum(power)`` is the record's mean square; ``phase`` is each band's
    centre in radians per sample. Bands are 0.5 % wide in frequency, narrow
    against every resonance of the loop, so ``sum(|H|^2 power)`` is the
    output mean square to well under 1 %.
    """

    phase: Array
    power: Array

    @classmethod
    def of(cls, record: Array, relative_width: float = 0.005) -> SampledSpectrum:
        """The spectrum of ``record`` (any unit; power in that unit squared)."""
        n = record.size
        spec = np.abs(np.fft.rfft(record)) ** 2 / n**2
        spec[1:] *= 2.0
        if n % 2 == 0:
            spec[-1] /= 2.0
        f = np.fft.rfftfreq(n)  # cycles per sample
        f_low = f[1]
        edges = f_low * (1.0 + relative_width) ** np.arange(
            int(math.log(0.5 / f_low) / math.log1p(relative_width)) + 2
        )
        idx = np.searchsorted(edges, f[1:], side="right")
        power = np.bincount(idx, weights=spec[1:], minlength=edges.size + 1)
        weighted_f = np.bincount(idx, weights=spec[1:] * f[1:], minlength=edges.size + 1)
        keep = power > 0
        centre = weighted_f[keep] / power[keep]
        return cls(phase=2 * np.pi * centre, power=power[keep])


def road_loop_rms(
    p: QuarterCarParams,
    actuator: ActuatorParams,
    K: Array | RideGain | None,
    road: SampledSpectrum,
    dt: float = 1e-3,
) -> RmsFigures:
    """RMS of the sampled loop on a given road-velocity spectrum.

    The linear closed loop ``z[k+1] = (Az - Bz Kz) z[k] + Gz v[k]`` is solved
    in the frequency domain against the road's own spectrum (see
    :class:`SampledSpectrum`): milliseconds where a time simulation needs a
    second, and the same figures while the force stays below its limit.
    ``K=None`` is the passive strut (its ``rms_force`` is then 0: the damper
    force is not the actuator's).

    Raises
    ------
    DesignError
        When the loop is unstable.
    """
    K, level_hz = _unpack(K)
    Az, Bz, Gz, _n = delayed_plant(p, actuator, dt, level_hz)
    nz = Az.shape[0]
    Kz = np.zeros(nz)
    if K is not None:
        Kz[: min(K.size, nz)] = K[:nz]
    Acl = Az - np.outer(Bz, Kz)
    if np.max(np.abs(np.linalg.eigvals(Acl))) >= 1.0:
        raise DesignError("closed loop through the delayed actuator is unstable")
    _, _, C5 = with_actuator_lag(matrices(p), actuator.time_constant)
    C = np.zeros((4, nz))
    C[0, 0] = 1.0
    C[1, 1] = 1.0
    C[2, :5] = C5
    C[3, 4] = 1.0
    z = np.exp(1j * road.phase)
    # H(z) = C (z I - Acl)^-1 Gz for every band at once.
    X = np.linalg.solve(z[:, None, None] * np.eye(nz) - Acl,
                        np.broadcast_to(Gz.astype(complex), (z.size, nz))[..., None])
    H = C @ X[..., 0].T
    r = np.sqrt((np.abs(H) ** 2) @ road.power)
    return RmsFigures(rms_x1=float(r[0]), rms_x2=float(r[1]), rms_body_accel=float(r[2]),
                      rms_force=float(r[3]))


#: Search box of the weights, 1/s^4: wide enough for any sensible car.
WEIGHT_BOUNDS = (1e-2, 1e9)


def tune_alpha_beta(
    rms_of: Callable[[float, float], RmsFigures],
    target_x1: float,
    target_x2: float,
) -> tuple[float, float]:
    """Find ``α, β`` so that the active RMS ``x1, x2`` meet the passive ones.

    The paper tunes ``α, β`` "to maintain the passive system RMS response of
    the tyre deflection and suspension travel". Solved as least squares in
    ``log α, log β`` from the best point of a coarse grid. Where a deflection
    stays below its target even with its weight at the lower bound (the
    constraint is slack), that weight stays at the bound: the deflection is
    then better than passive, and raising its weight would only cost ride.

    Parameters
    ----------
    rms_of : callable
        ``(alpha, beta) -> RmsFigures`` of the active loop.
    target_x1, target_x2 : float
        Passive RMS tyre and suspension deflection, m.

    Raises
    ------
    DesignError
        When no weights meet both targets within 0.5 %.
    """
    lo, hi = math.log(WEIGHT_BOUNDS[0]), math.log(WEIGHT_BOUNDS[1])

    def residual(logab: Array) -> Array:
        a, b = np.exp(logab)
        try:
            r = rms_of(float(a), float(b))
        except DesignError:
            return np.array([10.0, 10.0])
        return np.array([math.log(r.rms_x1 / target_x1), math.log(r.rms_x2 / target_x2)])

    def slack_ok(logab: Array, res: Array) -> bool:
        # A residual may be negative only where its weight sits at the lower bound.
        return all(
            abs(ri) < 0.005 or (ri < 0 and li <= lo + 1e-6)
            for ri, li in zip(res, logab, strict=True)
        )

    def clipped(logab: Array) -> Array:
        res = residual(logab)
        return np.where((res < 0) & (logab <= lo + 1e-6), 0.0, res)

    # A coarse grid (one point per decade of alpha, two decades of beta) only picks
    # the start; the least squares does the rest.
    grid = [np.array([la, lb]) for la in np.linspace(math.log(1e2), math.log(1e7), 6)
            for lb in np.linspace(lo, math.log(1e6), 5)]
    start = min(grid, key=lambda g: float(np.sum(clipped(g) ** 2)))
    sol = optimize.least_squares(clipped, start, bounds=(lo, hi), x_scale=1.0, diff_step=1e-4,
                                 xtol=1e-10, ftol=1e-12, gtol=1e-12)
    res = residual(sol.x)
    if not slack_ok(sol.x, res):
        worst = float(np.max(np.abs(res)))
        raise DesignError(
            "could not meet the passive RMS x1, x2 targets "
            f"(worst miss {100 * (math.exp(worst) - 1):.1f} %)"
        )
    a, b = np.exp(sol.x)
    return float(a), float(b)
