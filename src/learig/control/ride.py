"""Ride control at run time: the state feedback ``F = -K z`` of an LQR gain.

For a delay-aware gain (see :func:`learig.calibration.lqr.design_delay_aware`)
the controller keeps the commands it sent that are still in flight in the
actuator's delay line, most recent first, and feeds them back with the actual
force; for a delay-free gain only ``x1..x4`` are used. A levelled gain
(``level_hz > 0``) also feeds back ``q``, the controller's own first-order
low-pass of the suspension deflection, as its design assumed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numba import njit
from numpy.typing import NDArray

from learig import numerics as nm
from learig.control.gains import RideGain
from learig.lea import DelayLine, delay_push

#: Layout of a ride-controller row (:func:`ride_row`): gains on x1..x4, on the actual
#: force and on q; the levelling low-pass coefficient and its state q (m); the command
#: clamp (N); the number n of commands in flight, their n gains, then the command
#: history as a delay line ``[write index, n commands]``.
RIDE_K, RIDE_KF, RIDE_KQ, RIDE_A, RIDE_Q, RIDE_PEAK, RIDE_N, RIDE_KH = 0, 4, 5, 6, 7, 8, 9, 10


def ride_row(gain: RideGain, peak_force: float) -> NDArray[np.float64]:
    """A fresh ride-controller row for :func:`ride_law` (empty history, q = 0).

    Raises
    ------
    ValueError
        When a discrete gain does not have the length its ``n_delay`` and
        levelling ask for.
    """
    k = [float(v) for v in gain.K]
    if gain.dt is not None and len(k) != gain.size:
        raise ValueError(f"gain has {len(k)} entries, expected {gain.size}")
    end = 5 + gain.n_delay if gain.dt is not None else len(k)
    kh = k[5:end]
    n = len(kh)
    row = np.zeros(RIDE_KH + 2 * n + 1)
    row[RIDE_K:RIDE_K + 4] = k[:4]
    row[RIDE_KF] = k[4] if len(k) > 4 else 0.0
    # Levelling: the controller's own low-pass q of x2 (see calibration.lqr).
    row[RIDE_KQ] = k[end] if gain.level_hz > 0 else 0.0
    row[RIDE_A] = nm.exp(-2.0 * math.pi * gain.level_hz * (gain.dt or 1e-3))
    row[RIDE_PEAK] = peak_force
    row[RIDE_N] = n
    row[RIDE_KH:RIDE_KH + n] = kh
    return row


@njit(cache=True)
def ride_law(row: NDArray[np.float64], x1: float, x2: float, x3: float, x4: float,
             actual_force: float) -> float:
    """The force demand of the ride controller in ``row`` (:func:`ride_row`) for one
    step, N; its history and levelling state move on.

    ``x1..x4``: tyre deflection (m), suspension deflection (m), wheel and body
    vertical velocity (m/s); ``actual_force``: the strut force measured now, N.
    """
    u = -(row[0] * x1 + row[1] * x2 + row[2] * x3 + row[3] * x4)
    n = int(row[RIDE_N])
    h = RIDE_KH + n  # the history line
    if n > 0:
        u -= row[RIDE_KF] * actual_force
        i = int(row[h])
        for j in range(n):  # the commands in flight, most recent first
            m = i - 1 - j
            if m < 0:
                m += n
            u -= row[RIDE_KH + j] * row[h + 1 + m]
    kq = row[RIDE_KQ]
    if kq != 0.0:
        a = row[RIDE_A]
        u -= kq * row[RIDE_Q]
        row[RIDE_Q] = a * row[RIDE_Q] + (1.0 - a) * x2
    f = row[RIDE_PEAK]
    u = f if u > f else (-f if u < -f else u)
    if n > 0:
        delay_push(row[h:h + n + 1], u)
    return u


@njit(cache=True)
def ride_reset(row: NDArray[np.float64]) -> None:
    """Forget the command history and the levelling state in ``row`` (:func:`ride_row`)."""
    row[RIDE_KH + int(row[RIDE_N]):] = 0.0
    row[RIDE_Q] = 0.0


class RideController:
    """State feedback for one corner, stepped at the gain's sample time.

    The state lives in one row (:func:`ride_row`); four of them make the rows
    of a :class:`learig.control.roll.ChassisController`, which steps them in
    one compiled call.

    Parameters
    ----------
    gain : RideGain
        The LQR gain.
    peak_force : float
        Commands are clamped to ``±peak_force`` (N), as the actuator will be.
    """

    __slots__ = ("gain", "row")

    def __init__(self, gain: RideGain, peak_force: float) -> None:
        self.gain = gain
        self.row = ride_row(gain, peak_force)

    @property
    def peak_force(self) -> float:
        """Command clamp, N."""
        return float(self.row[RIDE_PEAK])

    @peak_force.setter
    def peak_force(self, value: float) -> None:
        self.row[RIDE_PEAK] = value

    @property
    def history(self) -> DelayLine:
        """The commands in flight (a view of the row's history)."""
        n = int(self.row[RIDE_N])
        return DelayLine(n, line=self.row[RIDE_KH + n:])

    def rebind(self, row: NDArray[np.float64]) -> None:
        """Move the state into ``row`` (a row of an owner's array, same layout) and use it."""
        row[:] = self.row
        self.row = row

    def reset(self) -> None:
        """Forget the command history and the levelling state."""
        ride_reset(self.row)

    def update(self, state: Sequence[float], actual_force: float = 0.0) -> float:
        """The force demand for this step, N.

        Parameters
        ----------
        state : sequence of 4 floats
            ``x1..x4``: tyre deflection (m), suspension deflection (m), wheel
            and body vertical velocity (m/s).
        actual_force : float
            The strut force the drive measures now, N.
        """
        return float(ride_law(self.row, state[0], state[1], state[2], state[3],
                              actual_force))
