"""The linear electromagnetic actuator (LEA): delay, lag, saturation, power.

A leaf module (NumPy only) because two sides use it without knowing each
other: the plant's offline simulation and the emulated drive.

The paper models the motor with a 10 ms delay and a 100 Hz bandwidth (section
3.1); thrust is linear in current up to about 5000 N (Figure 2). Here:

* the force command is clamped to the peak force, then
* passes a pure transport delay (a ring buffer of whole samples), then
* a first-order lag ``tau dF/dt = u - F`` with ``tau = 1 / (2 pi f_bw)``,
  integrated exactly over each step (:class:`LeaActuator`; the plant's
  offline model integrates the same lag together with the quarter car, see
  :func:`learig.plant_rt.physics.quarter_car.with_actuator_lag`).

Since the command is clamped before the lag, the actual force never exceeds
the peak force either.

Electrical power (motoring positive, regeneration negative):

.. math:: P_e = F \\dot x_2 + R (F / k_f)^2

with ``F dx2/dt`` the mechanical power the strut delivers (``F`` extends the
strut, ``dx2/dt`` is its extension rate) and ``R (F/k_f)^2`` the copper loss.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from learig.plant_rt.params import ActuatorParams


def delay_steps(actuator: ActuatorParams, dt: float) -> int:
    """The transport delay in whole samples of ``dt`` (rounded to nearest)."""
    return round(actuator.delay / dt)


class DelayLine:
    """A fixed transport delay of ``n`` samples (``n = 0``: pass-through).

    Parameters
    ----------
    n : int
        Delay in samples.
    initial : float
        Value the line holds at start, N.
    """

    __slots__ = ("_buf", "_i", "n")

    def __init__(self, n: int, initial: float = 0.0) -> None:
        if n < 0:
            raise ValueError(f"delay must be >= 0 samples, got {n}")
        self.n = n
        self._buf = [initial] * n
        self._i = 0

    def push(self, value: float) -> float:
        """Put ``value`` in; return the value put in ``n`` samples ago."""
        if self.n == 0:
            return value
        i = self._i
        out = self._buf[i]
        self._buf[i] = value
        self._i = i + 1 if i + 1 < self.n else 0
        return out

    def newest_first(self) -> list[float]:
        """Contents, the most recent command first (length ``n``)."""
        # The slot at the write index holds the oldest value.
        i, b = self._i, self._buf
        return (b[i:] + b[:i])[::-1]

    def reset(self, value: float = 0.0) -> None:
        """Fill the line with ``value``."""
        self._buf = [value] * self.n
        self._i = 0


def electrical_power(
    force: ArrayLike, stroke_velocity: ArrayLike, actuator: ActuatorParams
) -> NDArray[np.float64]:
    """Electrical power drawn by the LEA, W (negative: regenerating).

    Parameters
    ----------
    force : array_like
        Strut force, N (+ extends the strut).
    stroke_velocity : array_like
        Strut extension rate ``dx2/dt``, m/s.
    actuator : ActuatorParams
        For the force constant (N/A) and winding resistance (ohm).
    """
    f = np.asarray(force, dtype=float)
    v = np.asarray(stroke_velocity, dtype=float)
    current = f / actuator.force_constant
    return f * v + actuator.winding_resistance * current**2


class LeaActuator:
    """The LEA on its own: clamp, transport delay, first-order lag, stepped every ``dt``.

    This is the actuator as the drive sees it (command in, actual force out);
    the exact discrete lag ``F[k+1] = a F[k] + (1 - a) u[k - n]`` with
    ``a = exp(-dt / tau)`` matches the plant's joint integration.

    Parameters
    ----------
    actuator : ActuatorParams
        Delay, bandwidth and peak force.
    dt : float
        Step, s.
    """

    __slots__ = ("_a", "delay", "force", "peak_force")

    def __init__(self, actuator: ActuatorParams, dt: float) -> None:
        self.peak_force = actuator.peak_force
        self._a = math.exp(-dt / actuator.time_constant)
        self.delay = DelayLine(delay_steps(actuator, dt))
        self.force = 0.0

    def step(self, command: float) -> float:
        """Take the command for this step (N); return the actual force after it (N)."""
        f = self.peak_force
        u = f if command > f else (-f if command < -f else command)
        u = self.delay.push(u)
        self.force = self._a * self.force + (1.0 - self._a) * u
        return self.force

    def reset(self) -> None:
        """Zero force and an empty delay line."""
        self.delay.reset()
        self.force = 0.0
