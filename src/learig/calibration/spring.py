"""Coil-spring rate selection (paper section 5.1 and Table 3).

The optimal rate is the spring an ideal, fully active strut behaves like:
with no spring and no damper in the corner, the LQR force is regressed by
least squares on the suspension deflection, ``F ≈ -k_opt x2 + c``. A spring
of that rate would let the actuator skip that part of its work. Table 3 then
compares the passive corner with the LEA corner on the optimal and on the
selected (30 N/mm) spring: RMS deflections, RMS electrical power and the
mean power flow (negative: energy recovered).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from learig import metrics
from learig.calibration.lqr import RideGain, SampledSpectrum, road_loop_rms
from learig.calibration.ride import (
    RideScenario,
    ideal_actuator,
    tune_delay_aware,
    tune_delay_free,
)
from learig.control.ride import RideController
from learig.plant_rt.offline import CornerRun, simulate_corner
from learig.plant_rt.params import Corner, ParamSet
from learig.plant_rt.physics.corner import CornerPlant


@dataclass(frozen=True)
class Table3Row:
    """One column of the paper's Table 3, SI units.

    ``rms_power`` is the RMS of the electrical power (W) and ``power_flow``
    its mean (W, negative when energy is recovered); for the passive corner
    both describe the damper.
    """

    name: str
    spring_rate: float
    rms_x1: float
    rms_x2: float
    rms_power: float
    power_flow: float
    gain: RideGain | None = None

    def as_dict(self) -> dict[str, float | str]:
        """JSON-ready figures (no gain)."""
        return {"name": self.name, "spring_rate": self.spring_rate, "rms_x1": self.rms_x1,
                "rms_x2": self.rms_x2, "rms_power": self.rms_power,
                "power_flow": self.power_flow}


@dataclass(frozen=True)
class SpringSelection:
    """Result of the spring-rate study.

    Attributes
    ----------
    optimal_rate : float
        Least-squares spring rate of the ideal fully active strut, N/m.
    regression_r2 : float
        Fraction of the active force's variance that the spring term explains.
    rows : list of Table3Row
        Passive, optimal spring, selected spring.
    """

    optimal_rate: float
    regression_r2: float
    rows: list[Table3Row]


def optimal_spring_rate(force: np.ndarray, deflection: np.ndarray) -> tuple[float, float]:
    """Least-squares ``k`` in ``force ≈ -k deflection + c``, N/m, and its R².

    Parameters
    ----------
    force : ndarray
        Strut force, N (+ extends the strut).
    deflection : ndarray
        Suspension deflection ``x2``, m (+ = extension).
    """
    X = np.column_stack([-deflection, np.ones_like(deflection)])
    coef, *_ = np.linalg.lstsq(X, force, rcond=None)
    fit = X @ coef
    r2 = 1.0 - float(np.var(force - fit) / np.var(force))
    return float(coef[0]), r2


def _row(name: str, run: CornerRun, rate: float, gain: RideGain | None) -> Table3Row:
    return Table3Row(
        name=name,
        spring_rate=rate,
        rms_x1=metrics.rms(run.state[:, 0]),
        rms_x2=metrics.rms(run.state[:, 1]),
        rms_power=metrics.rms(run.power),
        power_flow=float(np.mean(run.power)),
        gain=gain,
    )


def select_spring(
    params: ParamSet,
    corner: Corner = "front",
    scenario: RideScenario | None = None,
    settle_s: float = 2.0,
) -> SpringSelection:
    """Run the section 5.1 study on a road: optimal rate and Table 3.

    Parameters
    ----------
    params : ParamSet
        Vehicle, strut and actuator.
    corner : {"front", "rear"}
        Which corner.
    scenario : RideScenario
        Road and speed.
    settle_s : float
        Start-up time left out of the statistics, s.
    """
    sc = scenario or RideScenario()
    rv = sc.road_velocity()
    spectrum = SampledSpectrum.of(rv)
    act = params.actuator
    passive = params.quarter_car(corner)
    passive_run = simulate_corner(CornerPlant(passive, act, sc.dt), rv).window(settle_s)
    targets = road_loop_rms(passive, act, None, spectrum, sc.dt)

    # The ideal fully active strut: no spring, no damper, unlimited actuator.
    bare = dataclasses.replace(params.quarter_car(corner, active=True), spring_rate=0.0)
    ideal = ideal_actuator(act)
    g0 = tune_delay_free(bare, spectrum, targets, act, sc.dt)
    run0 = simulate_corner(CornerPlant(bare, ideal, sc.dt), rv,
                           RideController(g0, ideal.peak_force).update).window(settle_s)
    k_opt, r2 = optimal_spring_rate(run0.force, run0.state[:, 1])

    rows = [_row("passive", passive_run, passive.spring_rate, None)]
    for name, rate in (("optimal spring", k_opt), ("selected spring", params.strut.spring_rate)):
        qc = dataclasses.replace(params.quarter_car(corner, active=True), spring_rate=rate)
        g = tune_delay_aware(qc, spectrum, targets, act, sc.dt)
        run = simulate_corner(CornerPlant(qc, act, sc.dt), rv,
                              RideController(g, act.peak_force).update).window(settle_s)
        rows.append(_row(name, run, rate, g))
    return SpringSelection(optimal_rate=k_opt, regression_r2=r2, rows=rows)
