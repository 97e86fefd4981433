"""Roll control at run time (paper section 4.2, eq 11), and its sum with ride control.

Open loop on the lateral acceleration, which the drive estimates from the tyre
forces (``a_y = sum F_y / M``, eq 10) or takes from a sensor: each axle's struts
get ``-/+ c G a_y`` (left retracts, right extends for ``a_y > 0``, a left turn),
equal and opposite, so the roll control adds no heave. Corners are ordered front
left, front right, rear left, rear right.

:class:`ChassisController` adds the per-corner LQR ride control
(:class:`learig.control.ride.RideController`) to it and clamps the sum to the
actuator's peak force. Plant-free: it sees only the signals the drive has.
The delay-aware ride gain feeds back the actual strut force and its own commands
in flight; the roll part of the actual force is therefore taken out first, from a
model of the actuator (:class:`learig.lea.LeaActuator`) fed with the roll
demands, so the ride loop does not fight the roll control.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numba import njit
from numpy.typing import NDArray

from learig import numerics as nm
from learig.control.gains import RollGain
from learig.control.ride import RideController, ride_law, ride_reset
from learig.lea import LEA_FORCE, LeaActuator, lea_reset, lea_row, lea_step

if TYPE_CHECKING:  # only the type: the controller never imports the plant
    from learig.plant_rt.params import ActuatorParams

#: Layout of a roll-controller row: filter coefficient, front and rear gain at the
#: cancellation asked (N per m/s^2), the filtered lateral acceleration (m/s^2), then the
#: last demands FL, FR, RL, RR (N).
ROLL_A, ROLL_GF, ROLL_GR, ROLL_AY, ROLL_LAST = range(5)


@njit(cache=True)
def roll_law(row: NDArray[np.float64], lateral_accel: float) -> None:
    """Step the roll controller in ``row`` with a lateral acceleration (m/s^2, + = left);
    its demands FL, FR, RL, RR (N) are then ``row[ROLL_LAST:ROLL_LAST + 4]``."""
    a = row[ROLL_A]
    ay = a * row[ROLL_AY] + (1.0 - a) * lateral_accel
    row[ROLL_AY] = ay
    ff = row[ROLL_GF] * ay
    fr = row[ROLL_GR] * ay
    row[ROLL_LAST] = -ff
    row[ROLL_LAST + 1] = ff
    row[ROLL_LAST + 2] = -fr
    row[ROLL_LAST + 3] = fr


@njit(cache=True)
def roll_set(row: NDArray[np.float64], cancellation: float, gain_front: float,
             gain_rear: float, a: float) -> None:
    """A fresh roll row: ``cancellation`` (0..1) of the full-cancellation gains (N per
    m/s^2), filter coefficient ``a``, no filtered acceleration or demands yet."""
    row[:] = 0.0
    row[ROLL_GF] = cancellation * gain_front
    row[ROLL_GR] = cancellation * gain_rear
    row[ROLL_A] = a


@njit(cache=True)
def roll_reset(row: NDArray[np.float64]) -> None:
    """Forget the filtered lateral acceleration (and the last demands) in ``row``."""
    row[ROLL_AY:] = 0.0


class RollController:
    """Roll-control force demands from the lateral acceleration.

    Parameters
    ----------
    gain : RollGain
        Gains for full cancellation (:func:`learig.calibration.roll.design_roll_gain`).
    cancellation : float
        Share of the roll to cancel, 0 (none) to 1 (100 %).
    filter_time_constant : float
        First-order low-pass on the lateral acceleration, s (0: none).
    dt : float
        Step, s (for the filter).
    """

    __slots__ = ("cancellation", "gain", "row")

    def __init__(self, gain: RollGain, cancellation: float = 1.0, *,
                 filter_time_constant: float = 0.0, dt: float = 1e-3) -> None:
        if not 0.0 <= cancellation <= 1.0:
            raise ValueError(f"cancellation must lie in [0, 1], got {cancellation}")
        self.gain = gain
        self.cancellation = float(cancellation)
        self.row = np.zeros(ROLL_LAST + 4)
        roll_set(self.row, self.cancellation, gain.front, gain.rear,
                 0.0 if filter_time_constant <= 0 else nm.exp(-dt / filter_time_constant))

    @property
    def last(self) -> tuple[float, float, float, float]:
        """The last demands (FL, FR, RL, RR), N."""
        a, b, c, d = self.row[ROLL_LAST:ROLL_LAST + 4].tolist()
        return a, b, c, d

    def reset(self) -> None:
        """Forget the filtered lateral acceleration."""
        roll_reset(self.row)

    def update(self, lateral_accel: float) -> tuple[float, float, float, float]:
        """Force demands (FL, FR, RL, RR), N, for a lateral acceleration (m/s^2, + = left)."""
        roll_law(self.row, lateral_accel)
        return self.last


@njit(cache=True)
def chassis_law(ride: NDArray[np.float64], models: NDArray[np.float64],
                roll: NDArray[np.float64], has_ride: bool, has_roll: bool,
                states: NDArray[np.float64], actual: NDArray[np.float64],
                lateral_accel: float, peak_force: float, out: NDArray[np.float64]) -> None:
    """One step of :class:`ChassisController` on its rows; the demands go to ``out`` (N).

    ``ride``: 4 ride rows; ``models``: 4 LEA rows (the roll part of the actual force);
    ``roll``: the roll row; ``states``: x1..x4 per corner (16); ``actual``: measured
    strut forces (N).
    """
    if has_roll:
        roll_law(roll, lateral_accel)
        for i in range(4):
            out[i] = roll[ROLL_LAST + i]
    else:
        for i in range(4):
            out[i] = 0.0
    if has_ride:
        for i in range(4):
            # The roll part of the actual force now (the model's state before this step).
            roll_now = models[i, LEA_FORCE]
            out[i] += ride_law(ride[i], states[4 * i], states[4 * i + 1], states[4 * i + 2],
                               states[4 * i + 3], actual[i] - roll_now)
    if has_roll:
        for i in range(4):
            lea_step(models[i], roll[ROLL_LAST + i])
    f = peak_force
    for i in range(4):
        u = out[i]
        out[i] = f if u > f else (-f if u < -f else u)


@njit(cache=True)
def chassis_reset(ride: NDArray[np.float64], models: NDArray[np.float64],
                  roll: NDArray[np.float64], has_ride: bool, has_roll: bool) -> None:
    """:meth:`ChassisController.reset` on its rows (as :func:`chassis_law` takes them)."""
    for i in range(4):
        if has_ride:
            ride_reset(ride[i])
        lea_reset(models[i])
    if has_roll:
        roll_reset(roll)


class ChassisController:
    """Ride control per corner plus roll control, clamped to the peak force.

    The four ride controllers' and the roll models' states are rows of two
    arrays here, stepped by one compiled call (:func:`chassis_law`).

    Parameters
    ----------
    ride : sequence of 4 RideController or None
        One per corner (FL, FR, RL, RR); ``None``: no ride control. Their
        state moves into this controller's array (they keep working on it).
    roll : RollController or None
        ``None``: no roll control.
    actuator : ActuatorParams
        The LEA (peak force, delay and lag, for the model of the roll force).
    dt : float
        Step, s.
    """

    __slots__ = ("_actual", "_models", "_no_roll", "_out", "_states", "model_rows",
                 "peak_force", "ride", "ride_rows", "roll")

    def __init__(self, ride: Sequence[RideController] | None, roll: RollController | None,
                 actuator: ActuatorParams, dt: float = 1e-3) -> None:
        if ride is not None and len(ride) != 4:
            raise ValueError(f"need 4 ride controllers (FL, FR, RL, RR), got {len(ride)}")
        self.ride = list(ride) if ride is not None else None
        self.roll = roll
        self.peak_force = float(actuator.peak_force)
        width = max((c.row.size for c in self.ride), default=1) if self.ride else 1
        #: The ride controllers' rows (FL..RR), zero-padded to one width.
        self.ride_rows = np.zeros((4, width))
        for i, c in enumerate(self.ride or ()):
            c.rebind(self.ride_rows[i, :c.row.size])
        #: The roll force models' LEA rows (FL..RR).
        self.model_rows = np.zeros((4, lea_row(actuator, dt).size))
        self._models = [LeaActuator(actuator, dt, row=self.model_rows[i]) for i in range(4)]
        self._no_roll = np.zeros(ROLL_LAST + 4)
        self._states = np.zeros(16)
        self._actual = np.zeros(4)
        self._out = np.zeros(4)

    def reset(self) -> None:
        """Reset every controller."""
        roll = self.roll
        chassis_reset(self.ride_rows, self.model_rows,
                      roll.row if roll is not None else self._no_roll, self.ride is not None,
                      roll is not None)

    def step(self, states: NDArray[np.float64], actual: NDArray[np.float64],
             lateral_accel: float, out: NDArray[np.float64]) -> None:
        """:meth:`update` on arrays, without allocation (the drive's hot loop).

        ``states``: x1..x4 per corner (16, FL first); ``actual``: the four measured
        forces (N); ``out``: where the four demands go (N).
        """
        roll = self.roll
        chassis_law(self.ride_rows, self.model_rows,
                    roll.row if roll is not None else self._no_roll, self.ride is not None,
                    roll is not None, states, actual, lateral_accel, self.peak_force, out)

    def update(self, corner_states: Sequence[Sequence[float]], actual_forces: Sequence[float],
               lateral_accel: float) -> list[float]:
        """The four force demands, N.

        Parameters
        ----------
        corner_states : sequence of 4 sequences
            ``x1..x4`` of each corner (m, m, m/s, m/s).
        actual_forces : sequence of 4 floats
            Strut force each drive measures now, N.
        lateral_accel : float
            Estimated lateral acceleration, m/s^2.
        """
        s = self._states
        for i in range(4):
            s[4 * i:4 * i + 4] = corner_states[i]
        self._actual[:] = actual_forces
        self.step(s, self._actual, float(lateral_accel), self._out)
        return self._out.tolist()
