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

import numpy as np
from numba import njit
from numpy.typing import NDArray

from learig import numerics as nm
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


#: Layout of a winding state row (:func:`winding_row`): step coefficient, R_th (K/W),
#: winding resistance (ohm), force constant (N/A), ambient, derate start and end (degC),
#: peak force and RMS rating (N), temperature (degC), then two fault inputs: the share of
#: the limit left (phase loss, undervoltage: 1 healthy) and a temperature the winding is
#: held at least at (over-temperature fault; -inf: none).
(TH_A, TH_RTH, TH_R, TH_KF, TH_AMBIENT, TH_START, TH_END, TH_PEAK, TH_RMS, TH_TEMP,
 TH_SCALE, TH_HOLD) = range(12)
_TH_SIZE = 12


def winding_row(actuator: ActuatorParams, thermal: ThermalParams,
                dt: float) -> NDArray[np.float64]:
    """A fresh winding state row (at ambient, no fault) for :func:`winding_step_limit`."""
    kf, r = actuator.force_constant, actuator.winding_resistance
    i_rated = actuator.rms_force_rating / kf
    p_rated = r * (i_rated * i_rated)  # a product, not pow(): the same bits everywhere
    rise = thermal.derate_start - thermal.ambient
    row = np.empty(_TH_SIZE)
    row[TH_A] = nm.exp(-dt / thermal.time_constant)
    # R_th from "rated RMS force holds the winding at derate_start"; with no copper
    # loss (R = 0) the winding never heats and R_th does not matter.
    row[TH_RTH] = rise / p_rated if p_rated > 0 else 1.0
    row[TH_R], row[TH_KF] = r, kf
    row[TH_AMBIENT], row[TH_START], row[TH_END] = (thermal.ambient, thermal.derate_start,
                                                   thermal.derate_end)
    row[TH_PEAK], row[TH_RMS] = actuator.peak_force, actuator.rms_force_rating
    row[TH_TEMP] = thermal.ambient
    row[TH_SCALE], row[TH_HOLD] = 1.0, -math.inf
    return row


@njit(cache=True)
def winding_step(row: NDArray[np.float64], force: float) -> float:
    """Advance the winding in ``row`` one step with the actual force ``force`` (N), exact
    for the copper loss held; the temperature after it (degC, at least the hold)."""
    i = force / row[TH_KF]
    t_inf = row[TH_AMBIENT] + row[TH_RTH] * (row[TH_R] * i * i)
    t = t_inf + (row[TH_TEMP] - t_inf) * row[TH_A]
    if t < row[TH_HOLD]:
        t = row[TH_HOLD]
    row[TH_TEMP] = t
    return t


@njit(cache=True)
def winding_limit(row: NDArray[np.float64]) -> float:
    """The force limit at the winding's temperature, times the share a fault leaves, N."""
    t, start, end = row[TH_TEMP], row[TH_START], row[TH_END]
    if t <= start:
        lim = row[TH_PEAK]
    elif t >= end:
        lim = row[TH_RMS]
    else:
        frac = (t - start) / (end - start)
        lim = row[TH_PEAK] - frac * (row[TH_PEAK] - row[TH_RMS])
    return lim * row[TH_SCALE]


@njit(cache=True)
def winding_step_limit(row: NDArray[np.float64], force: float) -> float:
    """:func:`winding_step` then :func:`winding_limit` (the drive's hot loop), N."""
    winding_step(row, force)
    return winding_limit(row)


class WindingThermal:
    """Winding temperature and force limit of one corner, stepped every ``dt``.

    The state lives in one row (:func:`winding_row`) that the drive's compiled
    step advances directly.

    Parameters
    ----------
    actuator : ActuatorParams
        Force constant, winding resistance, peak force and RMS rating.
    thermal : ThermalParams
        The thermal model.
    dt : float
        Step, s.
    row : ndarray, optional
        Storage to use (a row of an owner's array); it is initialised here.
    """

    __slots__ = ("actuator", "row", "thermal")

    def __init__(self, actuator: ActuatorParams, thermal: ThermalParams, dt: float,
                 row: NDArray[np.float64] | None = None) -> None:
        self.actuator = actuator
        self.thermal = thermal
        fresh = winding_row(actuator, thermal, dt)
        if row is None:
            row = fresh
        else:
            row[:] = fresh
        self.row = row

    @property
    def temperature(self) -> float:
        """Winding temperature, degC."""
        return float(self.row[TH_TEMP])

    @temperature.setter
    def temperature(self, value: float) -> None:
        self.row[TH_TEMP] = value

    @property
    def scale(self) -> float:
        """Share of the force limit a drive fault leaves (1: healthy)."""
        return float(self.row[TH_SCALE])

    @scale.setter
    def scale(self, value: float) -> None:
        self.row[TH_SCALE] = value

    @property
    def hold(self) -> float | None:
        """Temperature an over-temperature fault holds the winding at least at, degC
        (``None``: no such fault)."""
        h = float(self.row[TH_HOLD])
        return None if h == -math.inf else h

    @hold.setter
    def hold(self, value: float | None) -> None:
        self.row[TH_HOLD] = -math.inf if value is None else value
        if value is not None and self.row[TH_TEMP] < value:
            self.row[TH_TEMP] = value

    def copper_loss(self, force: float) -> float:
        """Copper loss at ``force`` (N), W."""
        i = force / self.row[TH_KF]
        return float(self.row[TH_R] * i * i)

    def step(self, force: float) -> float:
        """Advance one step with the actual force ``force`` (N); return the temperature (°C)."""
        return float(winding_step(self.row, force))

    def step_limit(self, force: float) -> float:
        """:meth:`step` then :meth:`force_limit` in one call; N."""
        return float(winding_step_limit(self.row, force))

    def force_limit(self) -> float:
        """Force limit at the present temperature (and fault share), N."""
        return float(winding_limit(self.row))
