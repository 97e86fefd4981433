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


def tune_delay_aware(
    active: QuarterCarParams, spectrum: SampledSpectrum, targets: RmsFigures,
    actuator: ActuatorParams, dt: float,
) -> RideGain:
    """The delay-aware gain with ``α, β`` tuned on the road through ``actuator``."""

    def rms_of(a: float, b: float) -> RmsFigures:
        g = lqr.design_delay_aware(active, actuator, a, b, dt)
        return lqr.road_loop_rms(active, actuator, g.K, spectrum, dt)

    a, b = lqr.tune_alpha_beta(rms_of, targets.rms_x1, targets.rms_x2)
    return lqr.design_delay_aware(active, actuator, a, b, dt)


def design_ride(
    params: ParamSet, corner: Corner = "front", scenario: RideScenario | None = None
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
    """
    sc = scenario or RideScenario()
    passive = params.quarter_car(corner)
    active = params.quarter_car(corner, active=True)
    act = params.actuator
    spectrum = SampledSpectrum.of(sc.road_velocity())
    passive_road = lqr.road_loop_rms(passive, act, None, spectrum, sc.dt)
    df = tune_delay_free(active, spectrum, passive_road, act, sc.dt)
    da = tune_delay_aware(active, spectrum, passive_road, act, sc.dt)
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
        delay_aware_road=lqr.road_loop_rms(active, act, da.K, spectrum, sc.dt),
        passive_white=lqr.passive_rms(passive, W),
        delay_free_white=lqr.delay_free_rms(active, df, W),
    )
