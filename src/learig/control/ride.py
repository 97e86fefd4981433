"""Ride control at run time: the state feedback ``F = -K z`` of an LQR gain.

For a delay-aware gain (see :func:`learig.calibration.lqr.design_delay_aware`)
the controller keeps the commands it sent that are still in flight in the
actuator's delay line, most recent first, and feeds them back with the actual
force; for a delay-free gain only ``x1..x4`` are used.
"""

from __future__ import annotations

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

    __slots__ = ("_hist", "_k", "_kf", "_kh", "gain", "peak_force")

    def __init__(self, gain: RideGain, peak_force: float) -> None:
        self.gain = gain
        self.peak_force = peak_force
        k = [float(v) for v in gain.K]
        self._k = tuple(k[:4])
        self._kf = k[4] if len(k) > 4 else 0.0
        self._kh = tuple(k[5:])
        self._hist = DelayLine(len(self._kh))

    def reset(self) -> None:
        """Forget the command history."""
        self._hist.reset()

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
        f = self.peak_force
        u = f if u > f else (-f if u < -f else u)
        if self._kh:
            self._hist.push(u)
        return u
