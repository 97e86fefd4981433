"""Roll-control design (paper section 4.2, eqs 10 and 11) and the closed forms behind it.

Roll stiffness of an axle (eq 10), with Table 1's anti-roll-bar rate ``k_r`` taken
at the wheel for opposite wheel motion, so that the bar's roll stiffness is
``2 k_r (t/2)^2``::

    k_phi = 2 k_s (t/2)^2 + 2 k_r (t/2)^2,       K_s = K_passive + k_2,LQR

and the roll sensitivity ``phi = R_phi a_y`` with
``R_phi = M_b h_s / (k_phi - M_b g h_s)`` (rad s^2/m; the paper prints a stray
``g`` in the numerator, which would make ``R_phi`` dimensionless), ``h_s`` the
height of the sprung centre of gravity above the roll axis. For the active strut
``k_2,LQR`` is the ride controller's static stiffness on ``x2`` (its gain on
``x2`` once the delay line and the lag have settled), which nearly cancels the
30 N/mm spring: the active car's roll stiffness is almost all anti-roll bar.

:func:`roll_gradient` is the exact steady-state solution of the model of
:mod:`learig.plant_rt.physics.vehicle` at small lateral acceleration. Per axle
(half track ``s``), with ``k_a = k_s + k_2 + k_r``, ``k_1`` the controller's
static stiffness on ``x1``, ``D = k_t + k_a - k_1`` and the geometric (link)
load ``J = F_y,axle h_rc / t``::

    k_phi,axle = 2 s^2 k_a k_t / D            (suspension in series with the tyre)
    (sum k_phi,axle - M_b g h_s) phi = M_b h_s a_y
        + sum [2 s (k_a - k_1) J / D - (h_rc - h_0) F_y,axle] - sum (2 s k_t / D) F_axle

with ``F_y,front = M a_y b / l``, ``F_y,rear = M a_y a / l`` and ``F_axle`` the
roll-control force (``-F`` left, ``+F`` right). With a rigid tyre and the roll
centres on the roll axis it is eq 10.

Roll control (eq 11): open loop on the lateral acceleration estimated from the
tyre forces, ``F_axle = c G_axle a_y`` for cancellation ``c`` in 0..1, with
``G`` chosen so that ``c = 1`` gives zero steady roll. As in eq 11 the force is
proportional to ``c``, so the roll left at ``c < 1`` is ``(1 - c)`` times that of
the active car without roll control. The moment is split front/rear in the
passive car's roll-stiffness proportion, which keeps its lateral load-transfer
distribution and so its handling balance.
"""

from __future__ import annotations

from collections.abc import Mapping

from learig.calibration.lqr import RideGain
from learig.control.gains import RollGain
from learig.plant_rt.params import Corner, ParamSet

AXLES: tuple[Corner, Corner] = ("front", "rear")


def roll_axis_height(params: ParamSet) -> float:
    """Height of the roll axis under the sprung centre of gravity, m.

    ``h_rr + (h_rf - h_rr) f`` with ``f`` the front mass fraction, the same as
    :func:`learig.plant_rt.physics.vehicle.roll_axis_height` (kept here so that
    the run-time roll controller, which imports this module for its gains, does
    not pull in the compiled vehicle model).
    """
    v = params.vehicle
    return v.roll_centre_height_rear + (v.roll_centre_height_front
                                        - v.roll_centre_height_rear) * v.front_mass_fraction


def static_ride_stiffness(gain: RideGain | None) -> tuple[float, float]:
    """Static stiffness of a ride gain on ``x1`` and ``x2``, N/m.

    See :meth:`learig.control.gains.RideGain.static_stiffness`.

    Returns
    -------
    k1, k2 : float
        Such that the steady force is ``-(k1 x1 + k2 x2)``; ``(0, 0)`` for no gain.
    """
    if gain is None:
        return 0.0, 0.0
    return gain.static_stiffness()


def _axle(params: ParamSet, axle: Corner, active: bool, gain: RideGain | None
          ) -> tuple[float, float, float, float]:
    """Spring (with the static ride stiffness), bar rate, ``k_1``, half track."""
    v = params.vehicle
    k1, k2 = static_ride_stiffness(gain if active else None)
    if active:
        ks = params.strut.spring_rate + k2
    else:
        ks = v.spring_rate_front if axle == "front" else v.spring_rate_rear
    kr = v.anti_roll_bar_front if axle == "front" else v.anti_roll_bar_rear
    half = 0.5 * (v.track_front if axle == "front" else v.track_rear)
    return ks, kr, k1, half


def roll_stiffness(params: ParamSet, axle: Corner, *, active: bool = False,
                   ride_gain: RideGain | None = None) -> float:
    """Suspension roll stiffness of an axle (eq 10), N m/rad.

    Parameters
    ----------
    params : ParamSet
        Table 1 and the strut.
    axle : {"front", "rear"}
        Which axle.
    active : bool
        The LEA strut (30 N/mm spring plus the ride gain's static ``x2`` stiffness).
    ride_gain : RideGain, optional
        That axle's ride gain (active only).
    """
    ks, kr, _, half = _axle(params, axle, active, ride_gain)
    return 2.0 * (ks + kr) * half * half


def _sprung(params: ParamSet) -> tuple[float, float, float]:
    v = params.vehicle
    hs = v.cg_height - roll_axis_height(params)
    return v.body_mass, hs, v.gravity


def roll_sensitivity(params: ParamSet, *, active: bool = False,
                     ride_gains: Mapping[Corner, RideGain] | None = None) -> float:
    """The paper's roll sensitivity ``R_phi = M_b h_s / (k_phi - M_b g h_s)`` (eq 10), rad s^2/m.

    Suspension only (rigid tyres, roll centres on the roll axis).
    """
    mb, hs, g = _sprung(params)
    gains = ride_gains or {}
    k_phi = sum(roll_stiffness(params, ax, active=active, ride_gain=gains.get(ax))
                for ax in AXLES)
    return mb * hs / (k_phi - mb * g * hs)


def _steady_terms(params: ParamSet, active: bool,
                  ride_gains: Mapping[Corner, RideGain] | None,
                  tyre_rate: float | None) -> dict[str, dict[str, float]]:
    """Per-axle terms of the steady roll balance, per unit lateral acceleration."""
    v = params.vehicle
    gains = ride_gains or {}
    kt = v.tyre_stiffness if tyre_rate is None else tyre_rate
    h0 = roll_axis_height(params)
    f = v.front_mass_fraction
    a, b = v.wheelbase * (1.0 - f), v.wheelbase * f
    out: dict[str, dict[str, float]] = {}
    for ax in AXLES:
        ks, kr, k1, half = _axle(params, ax, active, gains.get(ax))
        ka = ks + kr
        d = kt + ka - k1
        hrc = v.roll_centre_height_front if ax == "front" else v.roll_centre_height_rear
        fy = v.total_mass * (b if ax == "front" else a) / v.wheelbase
        j = fy * hrc / (2.0 * half)
        out[ax] = {
            "k_phi": 2.0 * half * half * ka * kt / d,
            "geometric": 2.0 * half * (ka - k1) * j / d - (hrc - h0) * fy,
            "force_arm": 2.0 * half * kt / d,
        }
    return out


def roll_gradient(params: ParamSet, *, active: bool = False,
                  ride_gains: Mapping[Corner, RideGain] | None = None,
                  tyre_rate: float | None = None, cancellation: float = 0.0,
                  roll_gain: RollGain | None = None) -> float:
    """Steady roll per unit lateral acceleration of the model, rad/(m/s^2).

    Exact for the linear model at small lateral acceleration (see module docstring).

    Parameters
    ----------
    params : ParamSet
        Table 1 and the strut.
    active : bool
        LEA struts with the ride gains' static stiffness.
    ride_gains : mapping, optional
        ``{"front": RideGain, "rear": RideGain}`` (active only).
    tyre_rate : float, optional
        Tyre vertical stiffness, N/m (default Table 1).
    cancellation : float
        Roll-control cancellation ``c``, 0 to 1 (needs ``roll_gain``).
    roll_gain : RollGain, optional
        The roll-control gains.
    """
    mb, hs, g = _sprung(params)
    t = _steady_terms(params, active, ride_gains, tyre_rate)
    moment = mb * hs + sum(t[ax]["geometric"] for ax in AXLES)
    if roll_gain is not None and cancellation:
        moment -= cancellation * (t["front"]["force_arm"] * roll_gain.front
                                  + t["rear"]["force_arm"] * roll_gain.rear)
    return moment / (sum(t[ax]["k_phi"] for ax in AXLES) - mb * g * hs)


def passive_front_share(params: ParamSet) -> float:
    """Front share of the passive car's suspension roll stiffness, -."""
    kf = roll_stiffness(params, "front")
    return kf / (kf + roll_stiffness(params, "rear"))


def design_roll_gain(params: ParamSet, ride_gains: Mapping[Corner, RideGain] | None = None,
                     *, front_share: float | None = None,
                     tyre_rate: float | None = None) -> RollGain:
    """Gains of eq 11 that cancel the steady roll of the active car at ``c = 1``.

    Parameters
    ----------
    params : ParamSet
        Table 1 and the strut.
    ride_gains : mapping, optional
        ``{"front": RideGain, "rear": RideGain}``: the ride controllers that run
        with the roll control (their static stiffness changes the balance).
    front_share : float, optional
        Share of the roll moment put on the front axle; default the passive car's
        roll-stiffness share (:func:`passive_front_share`).
    tyre_rate : float, optional
        Tyre vertical stiffness, N/m (default Table 1).
    """
    mb, hs, _ = _sprung(params)
    share = passive_front_share(params) if front_share is None else float(front_share)
    if not 0.0 <= share <= 1.0:
        raise ValueError(f"front_share must lie in [0, 1], got {share}")
    t = _steady_terms(params, True, ride_gains, tyre_rate)
    moment = mb * hs + sum(t[ax]["geometric"] for ax in AXLES)
    return RollGain(
        front=share * moment / t["front"]["force_arm"],
        rear=(1.0 - share) * moment / t["rear"]["force_arm"],
        front_share=share,
    )
