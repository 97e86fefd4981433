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

from learig.control.gains import RideGain
from learig.lea import DelayLine


class RideController:
    """State feedback for one corner, stepped at the gain's sample time.

    Parameters
    ----------
    gain : RideGain
        The LQR gain.
    peak_force : float
        Commands are clamped to ``±peak_force`` (N), as the actuator will be.
    """

    __slots__ = ("_a", "_hist", "_k", "_kf", "_kh", "_kq", "_q", "gain", "peak_force")

    def __init__(self, gain: RideGain, peak_force: float) -> None:
        self.gain = gain
        self.peak_force = peak_force
        k = [float(v) for v in gain.K]
        if gain.dt is not None and len(k) != gain.size:
            raise ValueError(f"gain has {len(k)} entries, expected {gain.size}")
        self._k = tuple(k[:4])
        self._kf = k[4] if len(k) > 4 else 0.0
        end = 5 + gain.n_delay if gain.dt is not None else len(k)
        self._kh = tuple(k[5:end])
        self._hist = DelayLine(len(self._kh))
        # Levelling: the controller's own low-pass q of x2 (see calibration.lqr).
        self._kq = k[end] if gain.level_hz > 0 else 0.0
        self._a = math.exp(-2.0 * math.pi * gain.level_hz * (gain.dt or 1e-3))
        self._q = 0.0

    def reset(self) -> None:
        """Forget the command history and the levelling state."""
        self._hist.reset()
        self._q = 0.0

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
        k = self._k
        u = -(k[0] * state[0] + k[1] * state[1] + k[2] * state[2] + k[3] * state[3])
        if self._kh:
            u -= self._kf * actual_force
            for kh, past in zip(self._kh, self._hist.newest_first(), strict=True):
                u -= kh * past
        if self._kq:
            u -= self._kq * self._q
            self._q = self._a * self._q + (1.0 - self._a) * state[1]
        f = self.peak_force
        u = f if u > f else (-f if u < -f else u)
        if self._kh:
            self._hist.push(u)
        return u
