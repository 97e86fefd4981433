"""The drive's four actuator corners for one step, compiled: limit, LEA, winding, power.

Per corner the demand is clamped to the force limit, the LEA
(:func:`learig.lea.lea_step`) turns the command into the actual force, the
winding (:func:`learig.drivers.thermal.winding_step_limit`) heats and sets the
next limit, and the DC-link power is ``F dx2/dt + R (F / k_f)^2``. One call
for the four corners keeps the drive's hot loop out of the interpreter; the
state lives in the rows the drive's :class:`~learig.lea.LeaActuator` and
:class:`~learig.drivers.thermal.WindingThermal` objects view.

A module of its own so that tools which rewrite Python bytecode (the atheris
fuzz harness instruments :mod:`learig.drivers`) can import the compiled code
first, uninstrumented.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from learig.drivers.thermal import winding_step_limit
from learig.lea import lea_step


@njit(cache=True)
def step_corners(demand: NDArray[np.float64], lea: NDArray[np.float64],
             thermal: NDArray[np.float64], velocity: NDArray[np.float64], resistance: float,
             force_constant: float, command: NDArray[np.float64], force: NDArray[np.float64],
             limit: NDArray[np.float64], power: NDArray[np.float64]) -> None:
    """The drive's four corners for one step: the demand (N) clamped to each corner's
    force limit into ``command``, the LEA (``lea`` rows) stepped into ``force``, the
    winding (``thermal`` rows) heated and its new limit into ``limit``, and the DC-link
    power (:func:`learig.lea.electrical_power`, W) into ``power``."""
    for i in range(4):
        lim = limit[i]
        u = demand[i]
        u = lim if u > lim else (-lim if u < -lim else u)
        command[i] = u
        f = lea_step(lea[i], u)
        force[i] = f
        limit[i] = winding_step_limit(thermal[i], f)
        current = f / force_constant
        power[i] = f * velocity[i] + resistance * (current * current)
