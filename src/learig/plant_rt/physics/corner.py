"""One strut corner stepped at a fixed rate: the quarter car with the LEA in it.

:class:`CornerPlant` is what the plant loop and the offline simulations step.
The quarter car and the actuator lag are integrated exactly (zero-order hold
on the delayed command, the road velocity and gravity over each step), so the
step is exact for the linear model at any ``dt``; the transport delay is a
whole number of steps. The step is plain Python on floats: for a 5-state
system that is faster than a NumPy call. The matrix products are generated
once per corner as straight-line code with the matrices' entries as exact
literals (``repr`` of a float round-trips), in the same order of operations
as the indexed form, so the results are the same to the bit.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from learig.lea import DelayLine, delay_steps
from learig.plant_rt.params import ActuatorParams, QuarterCarParams
from learig.plant_rt.physics.quarter_car import discretize, matrices, with_actuator_lag


class CornerPlant:
    """Quarter car plus LEA (clamp, delay, first-order lag), stepped every ``dt``.

    State ``[x1, x2, x3, x4, F]``: the paper's four states (m, m, m/s, m/s) and
    the actual strut force (N), as deviations from static equilibrium unless
    ``gravity`` is true.

    Parameters
    ----------
    params : QuarterCarParams
        The corner.
    actuator : ActuatorParams
        Delay, bandwidth and peak force.
    dt : float
        Step, s (1 ms in the rig).
    gravity : bool
        Apply gravity as an input (absolute deflections) instead of working in
        deviations from static equilibrium.
    """

    def __init__(
        self,
        params: QuarterCarParams,
        actuator: ActuatorParams,
        dt: float = 1e-3,
        *,
        gravity: bool = False,
    ) -> None:
        self.params = params
        self.actuator = actuator
        self.dt = dt
        A5, B5, C5 = with_actuator_lag(matrices(params), actuator.time_constant)
        Ad, Bd = discretize(A5, B5, dt)
        self.Ad, self.Bd, self.C_accel = Ad, Bd, C5
        g = params.gravity if gravity else 0.0
        self._a = tuple(tuple(float(v) for v in row) for row in Ad)
        self._bu = tuple(float(v) for v in Bd[:, 0])
        self._br = tuple(float(v) for v in Bd[:, 1])
        self._c = tuple(float(v) for v in Bd[:, 2] * g)
        self._ca = tuple(float(v) for v in C5)
        self._cw = tuple(float(v) for v in A5[2])
        self._g = g
        self._kernel, self._accels = self._compile()
        self.peak_force = actuator.peak_force
        self.delay = DelayLine(delay_steps(actuator, dt))
        self.x = [0.0] * 5

    def _compile(self) -> tuple[Any, Any]:
        """The step's products and the two accelerations as generated functions."""
        a, bu, br, c = self._a, self._bu, self._br, self._c
        xs = ("x0", "x1", "x2", "x3", "x4")
        rows = []
        for i in range(5):
            terms = " + ".join(f"{a[i][j]!r} * {xs[j]}" for j in range(5))
            rows.append(f"{terms} + {bu[i]!r} * u + {br[i]!r} * rv + {c[i]!r}")
        ba = " + ".join(f"{self._ca[j]!r} * x[{j}]" for j in range(5))
        wa = " + ".join(f"{self._cw[j]!r} * x[{j}]" for j in range(5))
        src = (f"def kernel(x0, x1, x2, x3, x4, u, rv):\n    return [{', '.join(rows)}]\n"
               f"def accels(x):\n    return {ba} - {self._g!r}, {wa} - {self._g!r}\n")
        scope: dict[str, Any] = {}
        exec(compile(src, "<learig corner>", "exec"), scope)
        return scope["kernel"], scope["accels"]

    def reset(self, state: NDArray[np.float64] | None = None) -> None:
        """Zero the state (or set it) and empty the delay line."""
        self.x = [0.0] * 5 if state is None else [float(v) for v in state]
        self.delay.reset(self.x[4])

    def step(self, force_command: float, road_velocity: float) -> None:
        """Advance one ``dt``.

        Parameters
        ----------
        force_command : float
            Force demand, N; clamped to the peak force, then delayed.
        road_velocity : float
            Road vertical velocity under the tyre over this step, m/s.
        """
        f = self.peak_force
        u = f if force_command > f else (-f if force_command < -f else force_command)
        u = self.delay.push(u)
        # x[k+1] = Ad x + Bu u + Br v_road + c, row by row (see _compile)
        self.x = self._kernel(*self.x, u, road_velocity)

    @property
    def body_accel(self) -> float:
        """Body vertical acceleration now, m/s^2 (gravity excluded)."""
        return self._accels(self.x)[0]  # type: ignore[no-any-return]

    @property
    def wheel_accel(self) -> float:
        """Wheel vertical acceleration now, m/s^2 (gravity excluded; no tyre damping term)."""
        return self._accels(self.x)[1]  # type: ignore[no-any-return]

    def accels(self) -> tuple[float, float]:
        """``(body_accel, wheel_accel)`` now in one call, m/s^2."""
        return self._accels(self.x)  # type: ignore[no-any-return]

    @classmethod
    def force_input(cls, params: QuarterCarParams, dt: float = 1e-3) -> CornerPlant:
        """A corner whose strut force is given directly each step (held over the step).

        For the closed loop, where the drive (emulated or real) is the
        actuator and reports the actual force: no clamp, delay or lag here.
        """
        ideal = ActuatorParams(delay=0.0, bandwidth=1e6, peak_force=math.inf,
                               rms_force_rating=math.inf, force_constant=1.0,
                               winding_resistance=0.0)
        return cls(params, ideal, dt)

    @property
    def force(self) -> float:
        """Actual strut force now, N."""
        return self.x[4]
