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
        recent first (N/N).
    alpha, beta : float
        The cost weights, 1/s^4 (so that ``α x1²`` is in (m/s²)²).
    dt : float or None
        Sample time of a discrete design, s; ``None`` for continuous.
    n_delay : int
        Commands in flight the gain expects (0 for delay-free).
    """

    K: Array
    alpha: float
    beta: float
    dt: float | None = None
    n_delay: int = 0

    @property
    def state_gain(self) -> Array:
        """The four gains on ``x1..x4``."""
        return self.K[:4]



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
