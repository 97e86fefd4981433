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

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from learig import numerics as nm
from learig.plant_rt.params import ActuatorParams


def delay_steps(actuator: ActuatorParams, dt: float) -> int:
    """The transport delay in whole samples of ``dt`` (rounded to nearest)."""
    return round(actuator.delay / dt)


@njit(cache=True)
def delay_push(line: NDArray[np.float64], value: float) -> float:
    """Push ``value`` into a delay line held as ``[write index, buffer...]``; return the
    value pushed ``n = len(line) - 1`` samples ago (``n = 0``: ``value`` itself).

    The compiled form every delay line of the package runs (:class:`DelayLine`,
    the ride controller's command history, the LEA's transport delay).
    """
    n = line.size - 1
    if n == 0:
        return value
    i = int(line[0])
    out = line[1 + i]
    line[1 + i] = value
    i += 1
    line[0] = i if i < n else 0
    return out


_SCRATCH = np.zeros(1)  # a pass-through line, for the warm-up call


class DelayLine:
    """A fixed transport delay of ``n`` samples (``n = 0``: pass-through).

    Parameters
    ----------
    n : int
        Delay in samples.
    initial : float
        Value the line holds at start, N.
    line : ndarray, optional
        Storage ``[write index, buffer of n]`` to use as it is (a view into an
        owner's state array, so compiled kernels and this object share it);
        ``initial`` is then not applied.
    """

    __slots__ = ("line", "n")

    def __init__(self, n: int, initial: float = 0.0,
                 line: NDArray[np.float64] | None = None) -> None:
        if n < 0:
            raise ValueError(f"delay must be >= 0 samples, got {n}")
        self.n = n
        if line is None:
            line = np.zeros(n + 1)
            line[1:] = initial
        elif line.shape != (n + 1,):
            raise ValueError(f"delay storage must have shape ({n + 1},), not {line.shape}")
        self.line = line
        # The first compiled call of a process loads the code (tenths of a second): here,
        # not in a real-time cycle.
        delay_push(_SCRATCH, 0.0)

    def push(self, value: float) -> float:
        """Put ``value`` in; return the value put in ``n`` samples ago."""
        return float(delay_push(self.line, value))

    def newest_first(self) -> list[float]:
        """Contents, the most recent command first (length ``n``)."""
        # The slot at the write index holds the oldest value.
        i = int(self.line[0])
        b = self.line[1:].tolist()
        return (b[i:] + b[:i])[::-1]

    def reset(self, value: float = 0.0) -> None:
        """Fill the line with ``value``."""
        self.line[0] = 0.0
        self.line[1:] = value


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
    return f * v + actuator.winding_resistance * (current * current)


#: Layout of an LEA state row (:func:`lea_row`): lag coefficient, peak force (N),
#: actual force (N), then the delay line ``[write index, buffer...]``.
LEA_A, LEA_PEAK, LEA_FORCE, LEA_DELAY = range(4)


def lea_row(actuator: ActuatorParams, dt: float) -> NDArray[np.float64]:
    """A fresh LEA state row for :func:`lea_step` (zero force, empty delay line)."""
    row = np.zeros(LEA_DELAY + 1 + delay_steps(actuator, dt))
    row[LEA_A] = nm.exp(-dt / actuator.time_constant)
    row[LEA_PEAK] = actuator.peak_force
    return row


@njit(cache=True)
def lea_step(row: NDArray[np.float64], command: float) -> float:
    """One step of the LEA in ``row`` (:func:`lea_row`): clamp, delay, lag; the actual
    force after it, N."""
    f = row[LEA_PEAK]
    u = f if command > f else (-f if command < -f else command)
    u = delay_push(row[LEA_DELAY:], u)
    a = row[LEA_A]
    row[LEA_FORCE] = a * row[LEA_FORCE] + (1.0 - a) * u
    return row[LEA_FORCE]


@njit(cache=True)
def lea_reset(row: NDArray[np.float64]) -> None:
    """Zero force and an empty delay line (write index 0) in ``row`` (:func:`lea_row`)."""
    row[LEA_FORCE:] = 0.0  # the delay line follows the force


class LeaActuator:
    """The LEA on its own: clamp, transport delay, first-order lag, stepped every ``dt``.

    This is the actuator as the drive sees it (command in, actual force out);
    the exact discrete lag ``F[k+1] = a F[k] + (1 - a) u[k - n]`` with
    ``a = exp(-dt / tau)`` matches the plant's joint integration. The state
    lives in one row (:func:`lea_row`) that compiled kernels step directly
    (the drive steps its four LEAs in one call).

    Parameters
    ----------
    actuator : ActuatorParams
        Delay, bandwidth and peak force.
    dt : float
        Step, s.
    row : ndarray, optional
        Storage to use (a row of an owner's array, laid out as :func:`lea_row`);
        it is initialised here.
    """

    __slots__ = ("delay", "row")

    def __init__(self, actuator: ActuatorParams, dt: float,
                 row: NDArray[np.float64] | None = None) -> None:
        fresh = lea_row(actuator, dt)
        if row is None:
            row = fresh
        elif row.shape != fresh.shape:
            raise ValueError(f"LEA storage must have shape {fresh.shape}, not {row.shape}")
        else:
            row[:] = fresh
        self.row = row
        self.delay = DelayLine(fresh.size - LEA_DELAY - 1, line=row[LEA_DELAY:])

    @property
    def peak_force(self) -> float:
        """Command clamp, N."""
        return float(self.row[LEA_PEAK])

    @property
    def force(self) -> float:
        """Actual force now, N."""
        return float(self.row[LEA_FORCE])

    def step(self, command: float) -> float:
        """Take the command for this step (N); return the actual force after it (N)."""
        return float(lea_step(self.row, command))

    def reset(self) -> None:
        """Zero force and an empty delay line."""
        lea_reset(self.row)
