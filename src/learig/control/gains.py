"""Controller gains as data: what calibration produces and the drive runs.

A leaf module (NumPy only), so the drive side can hold gains without
importing the design code or the plant physics behind it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class RideGain:
    """A ride-control state-feedback gain, ``F = -K z``.

    Attributes
    ----------
    K : ndarray
        Gain. For the delay-free design 4 numbers (N/m, N/m, N s/m, N s/m) on
        ``x1..x4``. For the delay-aware design ``4 + 1 + n_delay``: on
        ``x1..x4``, the actual force (N/N) and the commands in flight, most
        recent first (N/N); with levelling one more, on the low-passed
        suspension deflection ``q`` (N/m).
    alpha, beta : float
        The cost weights, 1/s^4 (so that ``α x1²`` is in (m/s²)²).
    dt : float or None
        Sample time of a discrete design, s; ``None`` for continuous.
    n_delay : int
        Commands in flight the gain expects (0 for delay-free).
    level_hz : float
        Corner of the levelling low-pass ``q`` of ``x2``, Hz (0: no levelling).
    level_weight : float
        Weight of ``q^2`` in the cost, 1/s^4 (the frequency-shaped term).
    """

    K: Array
    alpha: float
    beta: float
    dt: float | None = None
    n_delay: int = 0
    level_hz: float = 0.0
    level_weight: float = 0.0

    @property
    def state_gain(self) -> Array:
        """The four gains on ``x1..x4``."""
        return self.K[:4]

    @property
    def size(self) -> int:
        """Length ``K`` must have: 4 (delay-free) or 5 + n_delay (+1 with levelling)."""
        if self.dt is None:
            return 4
        return 5 + self.n_delay + (1 if self.level_hz > 0 else 0)

    def static_stiffness(self) -> tuple[float, float]:
        """Static stiffness of the gain on ``x1`` and ``x2``, N/m.

        In steady state the actual force and the commands in flight all equal
        ``F`` and ``q = x2``, so ``F = -(k1 x1 + k2 x2)`` with
        ``k1 = K1 / d``, ``k2 = (K2 + Kq) / d``, ``d = 1 + K_F + sum K_h``.
        """
        k = [float(v) for v in self.K]
        if self.dt is None:
            return k[0], k[1]
        end = 5 + self.n_delay
        den = 1.0 + sum(k[4:end])
        kq = k[end] if self.level_hz > 0 else 0.0
        return k[0] / den, (k[1] + kq) / den



@dataclass(frozen=True)
class RollGain:
    """Open-loop roll-control gains (eq 11) for full cancellation.

    Attributes
    ----------
    front, rear : float
        Strut force per unit lateral acceleration, N/(m/s^2): the right strut
        extends by ``G a_y``, the left one retracts by as much.
    front_share : float
        Share of the roll moment the front axle takes, -.
    """

    front: float
    rear: float
    front_share: float
