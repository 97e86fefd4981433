"""The full vehicle of paper section 3.2: body, four quarter cars, four tyres.

Axes (ISO 8855): x forward, y left, z up; roll ``phi`` + = right side down,
pitch ``theta`` + = nose down, yaw ``psi`` + = to the left. Corners, in order:
0 front left, 1 front right, 2 rear left, 3 rear right, at ``(x_i, y_i)`` from
the sprung centre of gravity: ``x = a`` (front) or ``-b`` (rear), ``y = +t/2``
(left) or ``-t/2`` (right), with ``a = l (1 - f)``, ``b = l f`` and ``f`` the
front mass fraction.

Degrees of freedom (the paper's state vector (5) plus the wheels), SI units:
longitudinal, lateral and yaw ``u, v, r`` of the whole vehicle (mass ``M``,
``I_zz``); heave ``z`` (``w``), roll ``phi`` (``p``) and pitch ``theta`` (``q``)
of the body (mass ``M_b``, ``I_xx``, ``I_yy``); the vertical position of each
wheel ``z_w`` (mass ``m_w``); and the distance travelled ``s``. Vertical
coordinates are deviations from static equilibrium; roll and pitch are small.

Equations, with ``F_x, F_y`` the tyre forces in vehicle axes (paper eqs 1 to 4;
the roll equation is taken about the roll axis, whose height under the centre of
gravity is ``h_0 = h_rr + (h_rf - h_rr) b / l`` and which is inclined from the
front to the rear roll centre; ``h_s = h_g - h_0``)::

    M (v' + u r) - M_b h_s p'              = sum F_y                            (2)
    M u'                                   = sum F_x + M r v + M_b h_s r p      (3)
    I_zz r' - I_xz p'                      = sum (x_i F_yi - y_i F_xi)          (1)
    (I_xx + M_b h_s^2) p' - M_b h_s (v' + u r) - I_xz r'
        = M_b g h_s phi + sum y_i F_si - (h_rf - h_0) F_yf - (h_rr - h_0) F_yr  (4)
    M_b w'  = sum (F_si + F_Li)
    I_yy q' = -sum x_i (F_si + F_Li) - h_g (M_b / M) sum F_x
    m_w z_wi'' = F_zi - F_zi0 - F_si - F_Li

Each corner is the quarter car of :mod:`quarter_car`, with its conventions:
``x1 = z_w - z_r`` (tyre deflection, + = unloading), ``x2 = z_b - z_w`` (+ =
extension) at the strut's top ``z_b = z + y_i phi - x_i theta``, ``x3``, ``x4``
their velocities. The strut pushes the body up with
``F_s = -k_s x2 - b_s x2' + F_arb + F_act + F_stop``: spring, damper, anti-roll
bar (``F_arb = -/+ k_r (x2_L - x2_R) / 2``, Table 1's rate at the wheel), the
actuator force (+ extends the strut) and a stiff stop beyond the strut's travel.
The tyre carries ``F_z = max(0, F_z0 - k_t x1 - b_t x1')``: zero once the wheel
leaves the ground, and then the magic formula gives no force either.

Load modifiers that bypass the springs (the links carry them into the body):

* lateral load transfer and jacking (eq 7): the swing arm of each wheel points at
  its axle's roll centre, so its lateral force ``F_yi`` brings the vertical force
  ``F_Li = -F_yi h_rc / y_i``; equal forces left and right give the geometric load
  transfer ``F_y h_rc / t``, unequal ones lift (jack) the body;
* anti-dive and anti-squat (eq 6): a fraction ``eta`` of the longitudinal load
  transfer ``(M_b / M) sum F_x h_g / (2 l)`` per wheel, front ``-``, rear ``+``.

Simplifications, stated: the wheels move vertically only and carry no lateral
inertia of their own in the roll equation; the aligning moments, camber, steering
compliance and aerodynamic drag are left out; the front wheels steer by the same
angle (no Ackermann). The step integrates the ODE with classical Runge-Kutta (4th
order) over the 1 ms step with the actuator forces, steering and wheel speeds held,
and the road height under each wheel ramping linearly (its elevation change over
the step, as for the quarter car).

The compiled kernel (:func:`vehicle_step`) is plain arrays; :class:`FullVehicle`
is the object the loop and the simulations use.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from learig import numerics as nm
from learig.plant_rt.params import ParamSet
from learig.plant_rt.physics.tyre import TyreParams, magic_formula

Array = NDArray[np.float64]

# --- State vector ----------------------------------------------------------------
#: Names of the state vector entries, in order.
STATE_NAMES = (
    "X", "Y", "psi", "u", "v", "r", "z", "w", "phi", "p", "theta", "q",
    "zw_fl", "zw_fr", "zw_rl", "zw_rr", "vw_fl", "vw_fr", "vw_rl", "vw_rr", "s",
)
IX, IY, IPSI, IU, IV, IR, IZ, IW, IPHI, IP, ITHETA, IQ = range(12)
IZW = 12  # four wheel heights
IVW = 16  # four wheel vertical velocities
IS = 20
N_STATE = 21

# --- Outputs of a step (the `aux` array) -----------------------------------------
#: Offsets in the output array: each a block of four corners unless noted.
OUT_FX, OUT_FY, OUT_FZ = 0, 4, 8  # tyre forces, vehicle axes, N
OUT_X1, OUT_X2, OUT_X3, OUT_X4 = 12, 16, 20, 24  # quarter-car states per corner
OUT_BODY_ACC = 28  # vertical acceleration of the body at each strut top, m/s^2
OUT_AY, OUT_AX = 32, 33  # sum F_y / M and sum F_x / M, m/s^2 (single values)
OUT_HEAVE_ACC, OUT_ROLL_ACC, OUT_PITCH_ACC = 34, 35, 36  # single values
OUT_KAPPA, OUT_ALPHA = 37, 41  # slips per corner
OUT_ZR = 45  # road height under each wheel, m
OUT_VX_WHEEL = 49  # forward speed of each wheel centre in wheel axes, m/s
OUT_STRUT = 53  # strut force on the body, deviation from static, N
N_OUT = 57

# --- Parameter array -------------------------------------------------------------
(P_M, P_MB, P_MW, P_IXX, P_IYY, P_IZZ, P_IXZ, P_A, P_B, P_HG, P_H0, P_HS, P_HRF, P_HRR,
 P_TF, P_TR, P_KSF, P_KSR, P_BSF, P_BSR, P_KT, P_BT, P_KRF, P_KRR, P_G, P_ETAF, P_ETAR,
 P_TRAVEL_BUMP, P_TRAVEL_REB, P_KSTOP, P_VMIN) = range(31)
P_MINV = 31  # 9 entries: inverse of the v', r', p' mass matrix, row-major
P_FZ0 = 40  # 4 static tyre loads, N
N_PARAM = 44

#: Anti-dive (front) and anti-squat (rear) fractions used when none are given. The
#: paper gives no figures; half the longitudinal load transfer is typical of a saloon.
DEFAULT_ANTI_DIVE = 0.5
DEFAULT_ANTI_SQUAT = 0.5

#: Rate of the stop past the strut's travel, N/m.
DEFAULT_STOP_RATE = 2.0e5


def parameter_array(
    params: ParamSet,
    *,
    active: bool = False,
    anti_dive: float = DEFAULT_ANTI_DIVE,
    anti_squat: float = DEFAULT_ANTI_SQUAT,
    stop_rate: float = DEFAULT_STOP_RATE,
) -> Array:
    """The kernel's parameter array for a vehicle.

    Parameters
    ----------
    params : ParamSet
        Table 1 and the strut.
    active : bool
        False: the production springs and dampers. True: the LEA strut's coil spring
        and no passive damper (the actuator supplies all damping, paper 4.1).
    anti_dive, anti_squat : float
        Fractions (0 to 1) of the longitudinal load transfer the front and rear links
        carry (eq 6), -.
    stop_rate : float
        Rate of the stop past the strut's bump and rebound travel, N/m.
    """
    v = params.vehicle
    p = np.zeros(N_PARAM)
    f = v.front_mass_fraction
    p[P_M], p[P_MB], p[P_MW] = v.total_mass, v.body_mass, v.wheel_mass
    p[P_IXX], p[P_IYY], p[P_IZZ], p[P_IXZ] = (v.roll_inertia, v.pitch_inertia, v.yaw_inertia,
                                             v.product_of_inertia_xz)
    a, b = v.wheelbase * (1.0 - f), v.wheelbase * f
    p[P_A], p[P_B] = a, b
    h0 = roll_axis_height(params)
    p[P_HG], p[P_H0], p[P_HS] = v.cg_height, h0, v.cg_height - h0
    p[P_HRF], p[P_HRR] = v.roll_centre_height_front, v.roll_centre_height_rear
    p[P_TF], p[P_TR] = v.track_front, v.track_rear
    if active:
        p[P_KSF] = p[P_KSR] = params.strut.spring_rate
        p[P_BSF] = p[P_BSR] = 0.0
    else:
        p[P_KSF], p[P_KSR] = v.spring_rate_front, v.spring_rate_rear
        p[P_BSF], p[P_BSR] = v.damping_front, v.damping_rear
    p[P_KT], p[P_BT] = v.tyre_stiffness, v.tyre_damping
    p[P_KRF], p[P_KRR] = v.anti_roll_bar_front, v.anti_roll_bar_rear
    p[P_G] = v.gravity
    p[P_ETAF], p[P_ETAR] = anti_dive, anti_squat
    p[P_TRAVEL_BUMP], p[P_TRAVEL_REB] = params.strut.travel_bump, params.strut.travel_rebound
    p[P_KSTOP] = stop_rate
    p[P_VMIN] = 1.0  # m/s: slips are taken over at least this speed (no standstill model)
    mb, hs = v.body_mass, p[P_HS]
    mass = np.array([
        [v.total_mass, 0.0, -mb * hs],
        [0.0, v.yaw_inertia, -v.product_of_inertia_xz],
        [-mb * hs, -v.product_of_inertia_xz, v.roll_inertia + mb * hs * hs],
    ])
    p[P_MINV:P_MINV + 9] = nm.solve(mass, np.eye(3)).ravel()
    p[P_FZ0:P_FZ0 + 4] = static_wheel_loads(params)
    return p


def roll_axis_height(params: ParamSet) -> float:
    """Height of the roll axis under the sprung centre of gravity, m.

    The axis joins the front and rear roll centres, so under the centre of gravity
    (``b = l f`` ahead of the rear axle) it is ``h_rr + (h_rf - h_rr) b / l``.
    """
    v = params.vehicle
    f = v.front_mass_fraction
    return v.roll_centre_height_rear + (v.roll_centre_height_front
                                        - v.roll_centre_height_rear) * f


def static_wheel_loads(params: ParamSet) -> Array:
    """Static tyre load of each corner (FL, FR, RL, RR), N.

    The body mass is shared by the mass distribution (front fraction ``f``) and
    each wheel adds its own weight: ``F_z0 = (M_b f / 2 + m_w) g`` at the front.
    """
    v = params.vehicle
    g = v.gravity
    front = (v.corner_sprung_mass("front") + v.wheel_mass) * g
    rear = (v.corner_sprung_mass("rear") + v.wheel_mass) * g
    return np.array([front, front, rear, rear])


@njit(cache=True)
def _road_height(track: Array, dx: float, s: float) -> float:
    """Linear interpolation of a track at distance ``s`` (flat beyond the ends), m."""
    n = track.size
    if n == 0:
        return 0.0
    pos = s / dx
    if pos <= 0.0:
        return track[0]
    i = int(pos)
    if i >= n - 1:
        return track[n - 1]
    frac = pos - i
    return track[i] + frac * (track[i + 1] - track[i])


@njit(cache=True)
def _derivatives(x: Array, p: Array, tc: Array, steer: float, ws: Array, fact: Array,
                 zr: Array, vr: Array, dxdt: Array, aux: Array) -> None:
    """Time derivative of the state; fills ``aux`` with the forces and signals."""
    m, mb, mw = p[P_M], p[P_MB], p[P_MW]
    a, b = p[P_A], p[P_B]
    hs, h0, hg = p[P_HS], p[P_H0], p[P_HG]
    g = p[P_G]
    u, v, r = x[IU], x[IV], x[IR]
    w, phi, pr, theta, q = x[IW], x[IPHI], x[IP], x[ITHETA], x[IQ]
    cd, sd = nm.cos(steer), nm.sin(steer)
    kt, bt = p[P_KT], p[P_BT]
    fs = np.empty(4)
    fyv = np.empty(4)
    fxv = np.empty(4)
    x2a = np.empty(4)
    for i in range(4):
        front = i < 2
        xi = a if front else -b
        half = 0.5 * (p[P_TF] if front else p[P_TR])
        yi = half if (i % 2 == 0) else -half
        zb = x[IZ] + yi * phi - xi * theta
        vb = w + yi * pr - xi * q
        zw, vw = x[IZW + i], x[IVW + i]
        x1, x1d = zw - zr[i], vw - vr[i]
        x2, x2d = zb - zw, vb - vw
        x2a[i] = x2
        aux[OUT_X1 + i], aux[OUT_X2 + i] = x1, x2
        aux[OUT_X3 + i], aux[OUT_X4 + i] = vw, vb
        aux[OUT_ZR + i] = zr[i]
        fz = p[P_FZ0 + i] - kt * x1 - bt * x1d
        if fz < 0.0:
            fz = 0.0
        aux[OUT_FZ + i] = fz
        ks = p[P_KSF] if front else p[P_KSR]
        bs = p[P_BSF] if front else p[P_BSR]
        f = -ks * x2 - bs * x2d + fact[i]
        if x2 > p[P_TRAVEL_REB]:
            f -= p[P_KSTOP] * (x2 - p[P_TRAVEL_REB])
        elif x2 < -p[P_TRAVEL_BUMP]:
            f -= p[P_KSTOP] * (x2 + p[P_TRAVEL_BUMP])
        fs[i] = f
        # Tyre slips from the contact point's velocity in wheel axes.
        vx = u - r * yi
        vy = v + r * xi
        if front:
            vxw = vx * cd + vy * sd
            vyw = -vx * sd + vy * cd
        else:
            vxw, vyw = vx, vy
        den = abs(vxw)
        if den < p[P_VMIN]:
            den = p[P_VMIN]
        alpha = nm.atan(vyw / den)
        kappa = (ws[i] - vxw) / den
        aux[OUT_KAPPA + i], aux[OUT_ALPHA + i] = kappa, alpha
        aux[OUT_VX_WHEEL + i] = vxw
        fxw, fyw = magic_formula(tc[0] if front else tc[1], fz, kappa, alpha)
        if front:
            fxv[i] = fxw * cd - fyw * sd
            fyv[i] = fxw * sd + fyw * cd
        else:
            fxv[i], fyv[i] = fxw, fyw
    # Anti-roll bars: equal and opposite, on the difference of the two deflections.
    farb = 0.5 * p[P_KRF] * (x2a[0] - x2a[1])
    fs[0] -= farb
    fs[1] += farb
    farb = 0.5 * p[P_KRR] * (x2a[2] - x2a[3])
    fs[2] -= farb
    fs[3] += farb
    sfx = fxv[0] + fxv[1] + fxv[2] + fxv[3]
    sfyf = fyv[0] + fyv[1]
    sfyr = fyv[2] + fyv[3]
    sfy = sfyf + sfyr
    # Links: jacking and lateral load transfer (eq 7), anti-dive/squat (eq 6).
    lon = (mb / m) * sfx * hg / (2.0 * (a + b))
    heave_f = 0.0
    roll_m = 0.0
    pitch_m = 0.0
    mz = 0.0
    for i in range(4):
        front = i < 2
        xi = a if front else -b
        half = 0.5 * (p[P_TF] if front else p[P_TR])
        yi = half if (i % 2 == 0) else -half
        hrc = p[P_HRF] if front else p[P_HRR]
        flink = -fyv[i] * hrc / yi + (-p[P_ETAF] * lon if front else p[P_ETAR] * lon)
        ftot = fs[i] + flink
        aux[OUT_STRUT + i] = fs[i]
        heave_f += ftot
        roll_m += yi * fs[i]
        pitch_m -= xi * ftot
        mz += xi * fyv[i] - yi * fxv[i]
        dxdt[IVW + i] = (aux[OUT_FZ + i] - p[P_FZ0 + i] - ftot) / mw
        aux[OUT_FX + i], aux[OUT_FY + i] = fxv[i], fyv[i]
    pitch_m -= hg * (mb / m) * sfx
    rhs_v = sfy - m * u * r
    rhs_r = mz
    rhs_p = (mb * g * hs * phi + roll_m - (p[P_HRF] - h0) * sfyf - (p[P_HRR] - h0) * sfyr
             + mb * hs * u * r)
    mi = p[P_MINV:P_MINV + 9]
    vd = mi[0] * rhs_v + mi[1] * rhs_r + mi[2] * rhs_p
    rd = mi[3] * rhs_v + mi[4] * rhs_r + mi[5] * rhs_p
    pd = mi[6] * rhs_v + mi[7] * rhs_r + mi[8] * rhs_p
    wd = heave_f / mb
    qd = pitch_m / p[P_IYY]
    cpsi, spsi = nm.cos(x[IPSI]), nm.sin(x[IPSI])
    dxdt[IX] = u * cpsi - v * spsi
    dxdt[IY] = u * spsi + v * cpsi
    dxdt[IPSI] = r
    dxdt[IU] = sfx / m + r * v + (mb / m) * hs * r * pr
    dxdt[IV] = vd
    dxdt[IR] = rd
    dxdt[IZ] = w
    dxdt[IW] = wd
    dxdt[IPHI] = pr
    dxdt[IP] = pd
    dxdt[ITHETA] = q
    dxdt[IQ] = qd
    for i in range(4):
        dxdt[IZW + i] = x[IVW + i]
    dxdt[IS] = u
    aux[OUT_AY] = sfy / m
    aux[OUT_AX] = sfx / m
    aux[OUT_HEAVE_ACC] = wd
    aux[OUT_ROLL_ACC] = pd
    aux[OUT_PITCH_ACC] = qd
    for i in range(4):
        front = i < 2
        xi = a if front else -b
        half = 0.5 * (p[P_TF] if front else p[P_TR])
        yi = half if (i % 2 == 0) else -half
        aux[OUT_BODY_ACC + i] = wd + yi * pd - xi * qd


@njit(cache=True)
def vehicle_step(x: Array, p: Array, tc: Array, dt: float, steer: float, ws: Array,
                 fact: Array, road_left: Array, road_right: Array, road_dx: float,
                 aux: Array) -> None:
    """Advance the state ``x`` in place by ``dt`` (RK4); ``aux`` describes the new state.

    Parameters
    ----------
    x : ndarray (:data:`N_STATE`,)
        State, see :data:`STATE_NAMES`; SI units.
    p : ndarray (:data:`N_PARAM`,)
        From :func:`parameter_array`.
    tc : ndarray (2, N_COEF)
        Tyre coefficients (:meth:`TyreParams.array`), front row then rear row.
    dt : float
        Step, s.
    steer : float
        Road-wheel steering angle of the front wheels, rad (+ = left).
    ws : ndarray (4,)
        Circumferential speed ``omega R_e`` of each wheel, m/s.
    fact : ndarray (4,)
        Actuator force in each strut over the step, N (+ extends the strut).
    road_left, road_right : ndarray
        Track elevations, m, every ``road_dx`` m from ``s = 0`` (empty: flat road).
    road_dx : float
        Spacing of the road samples, m.
    aux : ndarray (:data:`N_OUT`,)
        Filled with the forces and signals at the end of the step.
    """
    wb = p[P_A] + p[P_B]
    s0 = x[IS]
    s1 = s0 + x[IU] * dt
    zr0 = np.empty(4)
    vr = np.empty(4)
    for i in range(4):
        si0 = s0 if i < 2 else s0 - wb
        si1 = s1 if i < 2 else s1 - wb
        track = road_left if i % 2 == 0 else road_right
        z0 = _road_height(track, road_dx, si0)
        zr0[i] = z0
        vr[i] = (_road_height(track, road_dx, si1) - z0) / dt
    n = x.size
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    xt = np.empty(n)
    zr = np.empty(4)
    _derivatives(x, p, tc, steer, ws, fact, zr0, vr, k1, aux)
    for i in range(4):
        zr[i] = zr0[i] + vr[i] * 0.5 * dt
    for j in range(n):
        xt[j] = x[j] + 0.5 * dt * k1[j]
    _derivatives(xt, p, tc, steer, ws, fact, zr, vr, k2, aux)
    for j in range(n):
        xt[j] = x[j] + 0.5 * dt * k2[j]
    _derivatives(xt, p, tc, steer, ws, fact, zr, vr, k3, aux)
    for i in range(4):
        zr[i] = zr0[i] + vr[i] * dt
    for j in range(n):
        xt[j] = x[j] + dt * k3[j]
    _derivatives(xt, p, tc, steer, ws, fact, zr, vr, k4, aux)
    for j in range(n):
        x[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
    # Signals of the new state, with the road at the end of the step.
    _derivatives(x, p, tc, steer, ws, fact, zr, vr, k1, aux)


class FullVehicle:
    """The full vehicle, stepped every ``dt``: what the plant loop and simulations run.

    Parameters
    ----------
    params : ParamSet
        Table 1 and the strut.
    tyre : TyreParams
        The magic-formula tyre (on all four corners unless ``tyre_rear`` is given).
    dt : float
        Step, s.
    active : bool
        LEA struts (30 N/mm spring, no damper) instead of the production ones.
    anti_dive, anti_squat : float
        Link fractions of the longitudinal load transfer (eq 6), -.
    road_left, road_right : ndarray, optional
        Elevation of each wheel track, m, every ``road_dx`` m (see
        :class:`~learig.plant_rt.physics.road.RoadProfile`); omitted: a flat road.
    road_dx : float
        Spacing of the road samples, m.
    tyre_rear : TyreParams, optional
        The rear tyres where they differ (or where the front axle's effective
        cornering stiffness is scaled for steering compliance, see
        :mod:`learig.calibration.tyre_fit`).

    Attributes
    ----------
    x : ndarray
        The state (:data:`STATE_NAMES`).
    aux : ndarray
        Forces and signals of the current state (the ``OUT_*`` offsets).
    """

    def __init__(
        self,
        params: ParamSet,
        tyre: TyreParams,
        dt: float = 1e-3,
        *,
        active: bool = False,
        anti_dive: float = DEFAULT_ANTI_DIVE,
        anti_squat: float = DEFAULT_ANTI_SQUAT,
        road_left: Array | None = None,
        road_right: Array | None = None,
        road_dx: float = 0.2,
        tyre_rear: TyreParams | None = None,
    ) -> None:
        self.params = params
        self.tyre = tyre
        self.tyre_rear = tyre if tyre_rear is None else tyre_rear
        self.dt = float(dt)
        self.active = active
        self.p = parameter_array(params, active=active, anti_dive=anti_dive,
                                 anti_squat=anti_squat)
        self.tc = np.vstack([tyre.array(), self.tyre_rear.array()])
        empty = np.zeros(0)
        self.road_left = empty if road_left is None else np.ascontiguousarray(road_left, float)
        self.road_right = (self.road_left if road_right is None
                           else np.ascontiguousarray(road_right, float))
        self.road_dx = float(road_dx)
        self.x = np.zeros(N_STATE)
        self.aux = np.zeros(N_OUT)
        self._ws = np.zeros(4)
        self._f = np.zeros(4)

    @property
    def wheelbase(self) -> float:
        """Wheelbase, m."""
        return float(self.p[P_A] + self.p[P_B])

    def reset(self, speed: float, s: float = 0.0) -> None:
        """Rest on the road at distance ``s`` (m), driving straight at ``speed`` (m/s).

        The wheels sit on the road heights under them and the body on the plane
        through them, all at static deflection.
        """
        x = np.zeros(N_STATE)
        x[IU] = speed
        x[IS] = s
        wb = self.wheelbase
        zr = np.array([
            self._height(self.road_left, s), self._height(self.road_right, s),
            self._height(self.road_left, s - wb), self._height(self.road_right, s - wb),
        ])
        x[IZW:IZW + 4] = zr
        tf, tr = self.p[P_TF], self.p[P_TR]
        x[IPHI] = 0.5 * ((zr[0] - zr[1]) / tf + (zr[2] - zr[3]) / tr)
        x[ITHETA] = -(0.5 * (zr[0] + zr[1]) - 0.5 * (zr[2] + zr[3])) / wb
        a, b = self.p[P_A], self.p[P_B]
        x[IZ] = (b * 0.5 * (zr[0] + zr[1]) + a * 0.5 * (zr[2] + zr[3])) / wb
        self.x = x
        self._ws[:] = speed
        self._f[:] = 0.0
        _derivatives(x, self.p, self.tc, 0.0, self._ws, self._f, zr, np.zeros(4),
                     np.zeros(N_STATE), self.aux)

    def _height(self, track: Array, s: float) -> float:
        return float(_road_height(track, self.road_dx, s))

    def step(self, steer: float, wheel_speed: Array, strut_force: Array) -> None:
        """Advance one ``dt``.

        Parameters
        ----------
        steer : float
            Road-wheel steering angle, rad (+ = left).
        wheel_speed : ndarray (4,)
            Circumferential speed of each wheel (FL, FR, RL, RR), m/s.
        strut_force : ndarray (4,)
            Actual actuator force in each strut over the step, N (+ extends).
        """
        # Same dtype every call, so the compiled kernel has one specialisation.
        ws = np.asarray(wheel_speed, dtype=np.float64)
        f = np.asarray(strut_force, dtype=np.float64)
        vehicle_step(self.x, self.p, self.tc, self.dt, float(steer), ws, f,
                     self.road_left, self.road_right, self.road_dx, self.aux)

    def corner_state(self, i: int) -> list[float]:
        """``x1..x4`` of corner ``i`` (m, m, m/s, m/s), for its ride controller."""
        a = self.aux
        return [a[OUT_X1 + i], a[OUT_X2 + i], a[OUT_X3 + i], a[OUT_X4 + i]]

    @property
    def lateral_accel_estimate(self) -> float:
        """Lateral acceleration from the tyre forces, ``sum F_y / M`` (eq 10), m/s^2."""
        return float(self.aux[OUT_AY])

    @property
    def roll(self) -> float:
        """Body roll angle, rad (+ = right side down)."""
        return float(self.x[IPHI])
