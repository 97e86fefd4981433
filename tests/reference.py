"""Plain-Python references for the drive's corners, written from the documented equations.

Nothing here imports learig's code: these are the expectations the compiled drive is
checked against, so a slip in :mod:`learig.lea`, :mod:`learig.drivers.thermal` or
:mod:`learig.drivers.corners` shows up as a difference instead of being copied.

* LEA (``learig.lea`` module docstring, paper section 3.1): the command clamped to the
  peak force, a pure delay of ``n = round(delay / dt)`` samples, then the first-order
  lag ``tau dF/dt = u - F``, ``tau = 1 / (2 pi f_bw)``, integrated exactly over a step:
  ``F[k+1] = a F[k] + (1 - a) u[k - n]``, ``a = exp(-dt / tau)``.
* Electrical power: ``P = F dx2/dt + R (F / k_f)^2``.
* Winding (``learig.drivers.thermal`` docstring): ``C dT/dt = R (F/k_f)^2 - (T - T_a) /
  R_th``, exact for the loss held over a step, ``R_th`` such that the RMS rating holds
  the winding at ``derate_start``; the limit falls linearly from the peak force at
  ``derate_start`` to the RMS rating at ``derate_end``.
"""

from __future__ import annotations

import math
from collections import deque


def clamp(value: float, limit: float) -> float:
    """``value`` limited to ``[-limit, limit]``."""
    return max(-limit, min(limit, value))


def electrical_power(force: float, velocity: float, force_constant: float,
                     resistance: float) -> float:
    """``F v + R (F / k_f)^2``, W (force N, velocity m/s, N/A, ohm)."""
    return force * velocity + resistance * (force / force_constant) ** 2


class Lea:
    """Clamp, a delay of whole samples, an exact first-order lag; zero at start."""

    def __init__(self, delay: float, bandwidth: float, peak_force: float, dt: float) -> None:
        self.peak = peak_force
        self.a = math.exp(-dt * 2.0 * math.pi * bandwidth)
        self.line = deque([0.0] * round(delay / dt))
        self.force = 0.0

    def step(self, command: float) -> float:
        """Take this step's command (N); the force after the step (N)."""
        self.line.append(clamp(command, self.peak))
        u = self.line.popleft()
        self.force = self.a * self.force + (1.0 - self.a) * u
        return self.force


class Winding:
    """Lumped winding temperature and the force limit it sets; at ambient at start."""

    def __init__(self, actuator, thermal, dt: float) -> None:
        a, t = actuator, thermal
        self.kf, self.r = a.force_constant, a.winding_resistance
        self.peak, self.rms = a.peak_force, a.rms_force_rating
        self.ambient, self.start, self.end = t.ambient, t.derate_start, t.derate_end
        self.r_th = (t.derate_start - t.ambient) / (self.r * (self.rms / self.kf) ** 2)
        self.decay = math.exp(-dt / t.time_constant)
        self.temperature = t.ambient

    def step_limit(self, force: float) -> float:
        """Heat with ``force`` (N) over one step; the force limit after it (N)."""
        t_inf = self.ambient + self.r_th * self.r * (force / self.kf) ** 2
        self.temperature = t_inf + (self.temperature - t_inf) * self.decay
        share = (self.temperature - self.start) / (self.end - self.start)
        return self.peak - min(max(share, 0.0), 1.0) * (self.peak - self.rms)
