"""Ride-control design for one corner, the paper's way, for both actuator models.

:func:`design_ride` does what section 4.1 and 5.2 of the paper describe, on a
given road: the passive corner is the reference; ``α, β`` are tuned so that
the active RMS tyre and suspension deflection equal the passive ones; and it
does so twice:

``delay_free``
    The paper's continuous LQR, tuned with the force acting at once (an
    ideal actuator). Run through the real actuator (10 ms delay, 100 Hz lag)
    it loses its benefit.
``delay_aware``
    A discrete LQR on the state augmented with the actuator lag and delay
    line (:func:`learig.calibration.lqr.design_delay_aware`), tuned through
    that same actuator. This is the gain the emulated drive runs.

Tuning runs on the road's own velocity spectrum through the sampled loop
(:func:`learig.calibration.lqr.road_loop_rms`), which is what a time
simulation on that road gives while the force stays inside its limit; the
Lyapunov figures for the ideal white road (ISO 8608, ``w = 2``) are reported
beside them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from learig.calibration import lqr
from learig.calibration.lqr import RideGain, RmsFigures, SampledSpectrum
from learig.errors import DesignError
from learig.plant_rt.params import ActuatorParams, Corner, ParamSet, QuarterCarParams
from learig.plant_rt.physics import road as road_mod

Array = NDArray[np.float64]

#: Bandwidth standing in for "unlimited" when the actuator is ideal, Hz.
IDEAL_BANDWIDTH = 1e5


def ideal_actuator(actuator: ActuatorParams) -> ActuatorParams:
    """The actuator with no delay and (practically) unlimited bandwidth and force."""
    return dataclasses.replace(actuator, delay=0.0, bandwidth=IDEAL_BANDWIDTH,
                               peak_force=1e9)


@dataclass(frozen=True)
class RideScenario:
    """The road and speed a design is tuned on.

    Attributes
    ----------
    road_class : str
        ISO 8608 class.
    speed : float
        Forward speed, m/s.
    length : float
        Road length, m.
    seed : int
        Road seed.
    dt : float
        Controller and simulation step, s.
    """

    road_class: str = "B"
    speed: float = 22.0
    length: float = 2000.0
    seed: int = 1
    dt: float = 1e-3

    def profile(self) -> road_mod.RoadProfile:
        """The road profile (left track is the quarter car's)."""
        return road_mod.synthesize(self.road_class, self.length, self.seed)

    def road_velocity(self, profile: road_mod.RoadProfile | None = None) -> Array:
        """Road vertical velocity under the left wheel, one value per step, m/s."""
        prof = profile or self.profile()
        n = int(prof.length / self.speed / self.dt)
        return road_mod.wheel_velocity_input(prof.left, prof.dx, self.speed, self.dt, n)

    @property
    def white_intensity(self) -> float:
        """White road-velocity intensity of the class at this speed, m^2/s^3."""
        return road_mod.white_velocity_intensity(self.road_class, self.speed)


@dataclass(frozen=True)
class RideDesign:
    """Both ride designs of one corner, with their predicted RMS figures.

    Attributes
    ----------
    passive, active : QuarterCarParams
        The passive corner and the LEA corner (30 N/mm spring, no damper).
    delay_free, delay_aware : RideGain
        The two gains (see the module docstring).
    passive_road, delay_free_road, delay_free_delayed_road, delay_aware_road : RmsFigures
        Predicted on the scenario's road: passive; delay-free gain with the
        ideal actuator; delay-free gain through the real actuator; delay-aware
        gain through the real actuator.
    passive_white, delay_free_white : RmsFigures
        Lyapunov figures on the white ISO road (delay-free with ideal actuator).
    """

    corner: Corner
    scenario: RideScenario
    passive: QuarterCarParams
    active: QuarterCarParams
    delay_free: RideGain
    delay_aware: RideGain
    passive_road: RmsFigures
    delay_free_road: RmsFigures
    delay_free_delayed_road: RmsFigures | None
    delay_aware_road: RmsFigures
    passive_white: RmsFigures
    delay_free_white: RmsFigures


def tune_delay_free(
    active: QuarterCarParams, spectrum: SampledSpectrum, targets: RmsFigures,
    actuator: ActuatorParams, dt: float,
) -> RideGain:
    """The paper's continuous gain with ``α, β`` tuned on the road, ideal actuator."""
    ideal = ideal_actuator(actuator)

    def rms_of(a: float, b: float) -> RmsFigures:
        return lqr.road_loop_rms(active, ideal, lqr.design_delay_free(active, a, b).K,
                                 spectrum, dt)

    a, b = lqr.tune_alpha_beta(rms_of, targets.rms_x1, targets.rms_x2)
    return lqr.design_delay_free(active, a, b)


#: Corner of the levelling low-pass, Hz: below body bounce (about 1 Hz) and the
#: road content the 0.01 cycles/m high-pass leaves at 22 m/s (0.22 Hz).
LEVEL_HZ = 0.1


def level_weight_for(
    active: QuarterCarParams, actuator: ActuatorParams, alpha: float, beta: float, dt: float,
    min_static_rate: float, level_hz: float = LEVEL_HZ,
) -> float:
    """Smallest levelling weight whose gain keeps ``min_static_rate`` of static stiffness.

    The net static suspension stiffness of the active corner is the coil
    spring's plus the gain's static ``k2`` (negative: the LQR cancels the
    spring). Bisection on ``log(weight)``; 0 when the unlevelled gain already
    keeps enough.

    Parameters
    ----------
    min_static_rate : float
        Required net static stiffness, N/m (e.g. the production spring's rate).
    """

    def net(weight: float) -> float:
        g = lqr.design_delay_aware(active, actuator, alpha, beta, dt, level_hz=level_hz,
                                   level_weight=weight)
        return active.spring_rate + g.static_stiffness()[1]

    if net(0.0) >= min_static_rate:
        return 0.0
    lo, hi = 0.0, 10.0  # log10 of the weight
    while net(10**hi) < min_static_rate:
        hi += 1.0
        if hi > 12:
            raise DesignError("levelling cannot restore the static stiffness asked for")
    while hi - lo > 0.005:  # 1 % in the weight
        mid = 0.5 * (lo + hi)
        if net(10**mid) >= min_static_rate:
            hi = mid
        else:
            lo = mid
    return 10**hi


def tune_delay_aware(
    active: QuarterCarParams, spectrum: SampledSpectrum, targets: RmsFigures,
    actuator: ActuatorParams, dt: float, *, min_static_rate: float | None = None,
    level_hz: float = LEVEL_HZ,
) -> RideGain:
    """The delay-aware gain with ``α, β`` tuned on the road through ``actuator``.

    With ``min_static_rate`` (N/m) the gain is levelled: the frequency-shaped
    term (see :func:`learig.calibration.lqr.design_delay_aware`) gets the
    smallest weight that keeps that net static stiffness, and ``α, β`` are
    tuned again with it (one more round: the weight moves little with them).
    """
    weight = 0.0

    def rms_of(a: float, b: float) -> RmsFigures:
        g = lqr.design_delay_aware(active, actuator, a, b, dt, level_hz=level_hz,
                                   level_weight=weight)
        return lqr.road_loop_rms(active, actuator, g, spectrum, dt)

    a, b = lqr.tune_alpha_beta(rms_of, targets.rms_x1, targets.rms_x2)
    if min_static_rate is None:
        return lqr.design_delay_aware(active, actuator, a, b, dt)
    weight = level_weight_for(active, actuator, a, b, dt, min_static_rate, level_hz)
    a, b = lqr.tune_alpha_beta(rms_of, targets.rms_x1, targets.rms_x2)
    weight = level_weight_for(active, actuator, a, b, dt, min_static_rate, level_hz)
    return lqr.design_delay_aware(active, actuator, a, b, dt, level_hz=level_hz,
                                  level_weight=weight)


def design_ride(
    params: ParamSet, corner: Corner = "front", scenario: RideScenario | None = None,
    *, level: bool = True,
) -> RideDesign:
    """Design and tune both ride gains of one corner on a road.

    Parameters
    ----------
    params : ParamSet
        Vehicle, strut and actuator.
    corner : {"front", "rear"}
        Which corner's quarter car.
    scenario : RideScenario
        Road and speed (default: class B, 22 m/s, 2 km, seed 1, 1 ms).
    level : bool
        Level the delay-aware gain so that the corner keeps at least the
        production spring's static stiffness (see :func:`tune_delay_aware`).
        Without it the LQR cancels nearly all of the coil spring statically
        too, and in a turn or under braking the struts run into their 65 mm
        limits in the closed loop.
    """
    sc = scenario or RideScenario()
    passive = params.quarter_car(corner)
    active = params.quarter_car(corner, active=True)
    act = params.actuator
    spectrum = SampledSpectrum.of(sc.road_velocity())
    passive_road = lqr.road_loop_rms(passive, act, None, spectrum, sc.dt)
    df = tune_delay_free(active, spectrum, passive_road, act, sc.dt)
    # Levelled: the corner keeps at least the production spring's static stiffness.
    da = tune_delay_aware(active, spectrum, passive_road, act, sc.dt,
                          min_static_rate=passive.spring_rate if level else None)
    try:
        df_delayed: RmsFigures | None = lqr.road_loop_rms(active, act, df.K, spectrum, sc.dt)
    except DesignError:
        df_delayed = None  # unstable through the delay: reported as such
    W = sc.white_intensity
    return RideDesign(
        corner=corner,
        scenario=sc,
        passive=passive,
        active=active,
        delay_free=df,
        delay_aware=da,
        passive_road=passive_road,
        delay_free_road=lqr.road_loop_rms(active, ideal_actuator(act), df.K, spectrum, sc.dt),
        delay_free_delayed_road=df_delayed,
        delay_aware_road=lqr.road_loop_rms(active, act, da, spectrum, sc.dt),
        passive_white=lqr.passive_rms(passive, W),
        delay_free_white=lqr.delay_free_rms(active, df, W),
    )
