"""Winding temperature of the LEA and the force derating it imposes.

A first-order thermal model of the winding (one lumped capacity ``C`` to
ambient through ``R_th``), heated by the copper loss ``R (F / k_f)^2``:

.. math:: C \\frac{dT}{dt} = R \\left(\\frac{F}{k_f}\\right)^2 - \\frac{T - T_a}{R_{th}}

integrated exactly over each step for the loss held constant. Since the loss
is proportional to ``F^2``, the temperature rise is a first-order filter of
the squared force: this model *is* the RMS force limit, with the thermal time
constant ``R_th C`` as its averaging window. The defaults put the steady
temperature at the continuous rating (``rms_force_rating``) at
``derate_start``, so a drive running at its rating never derates.

Derating: the force limit falls linearly from the peak force at
``derate_start`` to the RMS rating at ``derate_end`` and stays there above
it; at the rating the winding cools back towards ``derate_start``, so the
limit is self-consistent and the temperature stays bounded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from learig.plant_rt.params import ActuatorParams


@dataclass(frozen=True)
class ThermalParams:
    """Thermal model and derating of one LEA winding.

    Attributes
    ----------
    ambient : float
        Ambient (coolant) temperature, °C.
    time_constant : float
        Thermal time constant ``R_th C``, s.
    derate_start : float
        Temperature where derating starts, °C; also the steady temperature
        at the continuous RMS rating (which fixes ``R_th``).
    derate_end : float
        Temperature where the limit reaches the RMS rating, °C.
    """

    ambient: float = 25.0
    time_constant: float = 60.0
    derate_start: float = 120.0
    derate_end: float = 150.0


class WindingThermal:
    """Winding temperature and force limit of one corner, stepped every ``dt``.

    Parameters
    ----------
    actuator : ActuatorParams
        Force constant, winding resistance, peak force and RMS rating.
    thermal : ThermalParams
        The thermal model.
    dt : float
        Step, s.

    Attributes
    ----------
    temperature : float
        Winding temperature, °C.
    """

    __slots__ = ("_a", "_kf", "_r", "_rth", "actuator", "temperature", "thermal")

    def __init__(self, actuator: ActuatorParams, thermal: ThermalParams, dt: float) -> None:
        self.actuator = actuator
        self.thermal = thermal
        self._kf = actuator.force_constant
        self._r = actuator.winding_resistance
        p_rated = self._r * (actuator.rms_force_rating / self._kf) ** 2
        rise = thermal.derate_start - thermal.ambient
        # R_th from "rated RMS force holds the winding at derate_start"; with no copper
        # loss (R = 0) the winding never heats and R_th does not matter.
        self._rth = rise / p_rated if p_rated > 0 else 1.0
        self._a = math.exp(-dt / thermal.time_constant)
        self.temperature = thermal.ambient

    def copper_loss(self, force: float) -> float:
        """Copper loss at ``force`` (N), W."""
        i = force / self._kf
        return self._r * i * i

    def step(self, force: float) -> float:
        """Advance one step with the actual force ``force`` (N); return the temperature (°C)."""
        t_inf = self.thermal.ambient + self._rth * self.copper_loss(force)
        self.temperature = t_inf + (self.temperature - t_inf) * self._a
        return self.temperature

    def step_limit(self, force: float) -> float:
        """:meth:`step` then :meth:`force_limit` in one call (the drive's hot loop); N."""
        i = force / self._kf
        t_inf = self.thermal.ambient + self._rth * (self._r * i * i)
        t = self.temperature = t_inf + (self.temperature - t_inf) * self._a
        th = self.thermal
        if t <= th.derate_start:
            return self.actuator.peak_force
        return self.force_limit()

    def force_limit(self) -> float:
        """Force limit at the present temperature, N."""
        th, act = self.thermal, self.actuator
        t = self.temperature
        if t <= th.derate_start:
            return act.peak_force
        if t >= th.derate_end:
            return act.rms_force_rating
        frac = (t - th.derate_start) / (th.derate_end - th.derate_start)
        return act.peak_force - frac * (act.peak_force - act.rms_force_rating)
