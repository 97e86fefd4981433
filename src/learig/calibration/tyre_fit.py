"""Fit of two tyre scalings to the paper's passive step-steer roll angles.

The paper tuned its tyres to its logged drive, which we do not have; the only
lateral data it publishes is the passive steady roll after a 2 degree road-wheel
step steer: 3.03 deg at 20 m/s and 4.58 deg at 40 m/s (section 5.3). Two
parameters are fitted to those two numbers, everything else staying the
Pacejka (2006) 205/60R15 set of :mod:`learig.plant_rt.physics.tyre`:

* ``lambda_mu``, the friction scaling of all four tyres, bounded so that the peak
  friction at the nominal load stays within 0.8 to 1.2;
* ``lambda_ky_front``, the cornering-stiffness scaling of the front axle. The
  model has no steering compliance, roll steer or aligning moment, which in a real
  car take 20 to 40 % off the front axle's effective cornering stiffness and make
  it understeer; this one factor stands in for them (the rear tyres keep the
  book's cornering stiffness). With the same scaling on both axles the model car
  is nearly neutral, reaches 4.3 m/s^2 at 20 m/s and spins at 40 m/s.

The fit minimises the worse of the two relative errors (minimax on the log
errors) by a grid search refined twice: at 40 m/s the car runs near the limit of
its front tyres, where the steady roll is not a smooth function of the scalings,
so a gradient method stalls. Everything active (roll control, forces) is a prediction, never
fitted. The result is stored in ``learig/data/tyre_fit_jaguar_xj.yaml``; rerun
with ``python -m learig.calibration.tyre_fit --write``.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from learig.errors import ParameterError
from learig.plant_rt.params import ParamSet, load_params
from learig.plant_rt.physics.manoeuvres import StepSteer
from learig.plant_rt.physics.tyre import TyreParams
from learig.plant_rt.physics.vehicle import FullVehicle
from learig.plant_rt.vehicle_sim import simulate

#: The data file holding the fit, in ``learig/data``.
FIT_FILE_NAME = "tyre_fit_jaguar_xj.yaml"

#: The paper's passive step-steer roll: (speed m/s, road-wheel steer deg, roll deg).
PAPER_PASSIVE_ROLL: tuple[tuple[float, float, float], ...] = ((20.0, 2.0, 3.03),
                                                              (40.0, 2.0, 4.58))

#: Peak friction (at the nominal load) allowed by the fit.
FRICTION_BOUNDS = (0.8, 1.2)

#: Length of a step-steer run, s, and the final window averaged as steady state, s.
STEP_DURATION = 8.0
STEADY_WINDOW = 1.0


@dataclass(frozen=True)
class TyreFit:
    """Result of the fit.

    Attributes
    ----------
    lambda_mu : float
        Friction scaling, all tyres, -.
    lambda_ky_front : float
        Cornering-stiffness scaling, front tyres, -.
    lambda_ky_rear : float
        Cornering-stiffness scaling, rear tyres (1: not fitted), -.
    peak_friction : float
        Peak lateral friction at the nominal load, -.
    roll_deg : list of float
        Fitted model's steady roll at each target, deg.
    target_roll_deg : list of float
        The paper's, deg.
    speeds : list of float
        m/s.
    steer_deg : list of float
        Road-wheel angle, deg.
    """

    lambda_mu: float
    lambda_ky_front: float
    lambda_ky_rear: float
    peak_friction: float
    roll_deg: list[float]
    target_roll_deg: list[float]
    speeds: list[float]
    steer_deg: list[float]

    def tyres(self, base: TyreParams | None = None) -> tuple[TyreParams, TyreParams]:
        """Front and rear tyres with the fitted scalings."""
        b = base or TyreParams()
        return (b.with_scaling(self.lambda_mu, self.lambda_ky_front),
                b.with_scaling(self.lambda_mu, self.lambda_ky_rear))


def step_steer_roll(params: ParamSet, front: TyreParams, rear: TyreParams, speed: float,
                    steer_deg: float) -> float:
    """Steady passive roll after a step steer, deg (mean over the last second)."""
    car = FullVehicle(params, front, tyre_rear=rear)
    run = simulate(car, StepSteer(float(speed), math.radians(steer_deg),
                                  duration=STEP_DURATION))
    n = round(STEADY_WINDOW / car.dt)
    return float(np.degrees(np.mean(run.roll[-n:])))


def fit_tyre(params: ParamSet | None = None, base: TyreParams | None = None,
             targets: tuple[tuple[float, float, float], ...] = PAPER_PASSIVE_ROLL) -> TyreFit:
    """Fit ``lambda_mu`` and ``lambda_ky_front`` to the passive roll targets.

    Parameters
    ----------
    params : ParamSet, optional
        Default Table 1.
    base : TyreParams, optional
        Default the Pacejka (2006) set.
    targets : tuple
        ``(speed m/s, steer deg, roll deg)`` triples.
    """
    ps = params or load_params()
    b = base or TyreParams()
    mu0 = b.with_scaling(1.0, 1.0).peak_friction()
    lo, hi = FRICTION_BOUNDS[0] / mu0, FRICTION_BOUNDS[1] / mu0

    def rolls(x: np.ndarray) -> list[float]:
        front = b.with_scaling(x[0], x[1])
        rear = b.with_scaling(x[0], 1.0)
        return [step_steer_roll(ps, front, rear, v, d) for v, d, _ in targets]

    def worst(x: tuple[float, float]) -> float:
        r = rolls(np.array(x))
        return max(abs(math.log(max(v, 1e-6) / t[2])) for v, t in zip(r, targets, strict=True))

    mu_grid = np.linspace(lo, min(hi, 1.0 / mu0), 5)
    k_grid = np.linspace(0.6, 1.0, 9)
    best = min(((float(m), float(k)) for m in mu_grid for k in k_grid), key=worst)
    for step_mu, step_k in ((0.5 * (mu_grid[1] - mu_grid[0]), 0.025), (0.01, 0.006)):
        cands = [(float(np.clip(best[0] + i * step_mu, lo, hi)), best[1] + j * step_k)
                 for i in (-1, 0, 1) for j in (-2, -1, 0, 1, 2)]
        best = min(cands, key=worst)
    lam_mu, lam_kf = best
    achieved = rolls(np.array(best))
    return TyreFit(
        lambda_mu=lam_mu,
        lambda_ky_front=lam_kf,
        lambda_ky_rear=1.0,
        peak_friction=b.with_scaling(lam_mu, 1.0).peak_friction(),
        roll_deg=[float(r) for r in achieved],
        target_roll_deg=[t[2] for t in targets],
        speeds=[t[0] for t in targets],
        steer_deg=[t[1] for t in targets],
    )


def fit_to_mapping(fit: TyreFit) -> dict[str, Any]:
    """The fit as a plain mapping (for the data file)."""
    return asdict(fit)


def parse_fit(data: Any, source: str = "<memory>") -> TyreFit:
    """Validate a fit mapping.

    Raises
    ------
    ParameterError
        For a missing or non-numeric field, or friction outside the bounds.
    """
    if not isinstance(data, dict):
        raise ParameterError(source, "", "expected a mapping")
    try:
        fit = TyreFit(**{k: data[k] for k in TyreFit.__dataclass_fields__})
    except KeyError as err:
        raise ParameterError(source, str(err.args[0]), "missing") from err
    except TypeError as err:
        raise ParameterError(source, "", str(err)) from err
    if not FRICTION_BOUNDS[0] - 1e-9 <= fit.peak_friction <= FRICTION_BOUNDS[1] + 1e-9:
        raise ParameterError(source, "peak_friction", f"{fit.peak_friction} outside "
                             f"{FRICTION_BOUNDS}")
    return fit


def load_fit(path: str | Path | None = None) -> TyreFit:
    """Load the stored fit; ``None``: the one shipped in ``learig/data``."""
    if path is None:
        text = resources.files("learig.data").joinpath(FIT_FILE_NAME).read_text("utf-8")
        source = f"learig/data/{FIT_FILE_NAME}"
    else:
        source = str(path)
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as err:
            raise ParameterError(source, "", f"cannot read: {err.strerror}") from err
    return parse_fit(yaml.safe_load(text), source)


def write_fit(fit: TyreFit, path: str | Path) -> None:
    """Write the fit as YAML with a header that says how it was made."""
    header = (
        "# Tyre scalings fitted to the paper's passive step-steer roll (section 5.3).\n"
        "# Made by: python -m learig.calibration.tyre_fit --write\n"
        "# Base tyre: Pacejka, Tyre and Vehicle Dynamics, 2nd ed. (2006), Table A3.1,\n"
        "# 205/60R15. lambda_ky_front stands in for the front steering compliance.\n"
    )
    Path(path).write_text(header + yaml.safe_dump(fit_to_mapping(fit), sort_keys=False),
                          encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    """Rerun the fit and print it; ``--write`` stores it in the package data."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="store the result")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    fit = fit_tyre()
    print(yaml.safe_dump(fit_to_mapping(fit), sort_keys=False))
    print(f"# fit took {time.perf_counter() - t0:.1f} s")
    if args.write:
        path = Path(str(resources.files("learig.data").joinpath(FIT_FILE_NAME)))
        write_fit(fit, path)
        print(f"# wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
