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

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

from learig.control.gains import RollGain
from learig.control.ride import RideController
from learig.lea import LeaActuator

if TYPE_CHECKING:  # only the type: the controller never imports the plant
    from learig.plant_rt.params import ActuatorParams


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

    __slots__ = ("_a", "_ay", "_gf", "_gr", "cancellation", "gain", "last")

    def __init__(self, gain: RollGain, cancellation: float = 1.0, *,
                 filter_time_constant: float = 0.0, dt: float = 1e-3) -> None:
        if not 0.0 <= cancellation <= 1.0:
            raise ValueError(f"cancellation must lie in [0, 1], got {cancellation}")
        self.gain = gain
        self.cancellation = float(cancellation)
        self._gf = self.cancellation * gain.front
        self._gr = self.cancellation * gain.rear
        self._a = 0.0 if filter_time_constant <= 0 else math.exp(-dt / filter_time_constant)
        self._ay = 0.0
        self.last: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    def reset(self) -> None:
        """Forget the filtered lateral acceleration."""
        self._ay = 0.0
        self.last = (0.0, 0.0, 0.0, 0.0)

    def update(self, lateral_accel: float) -> tuple[float, float, float, float]:
        """Force demands (FL, FR, RL, RR), N, for a lateral acceleration (m/s^2, + = left)."""
        self._ay = self._a * self._ay + (1.0 - self._a) * lateral_accel
        ff = self._gf * self._ay
        fr = self._gr * self._ay
        self.last = (-ff, ff, -fr, fr)
        return self.last


class ChassisController:
    """Ride control per corner plus roll control, clamped to the peak force.

    Parameters
    ----------
    ride : sequence of 4 RideController or None
        One per corner (FL, FR, RL, RR); ``None``: no ride control.
    roll : RollController or None
        ``None``: no roll control.
    actuator : ActuatorParams
        The LEA (peak force, delay and lag, for the model of the roll force).
    dt : float
        Step, s.
    """

    __slots__ = ("_models", "peak_force", "ride", "roll")

    def __init__(self, ride: Sequence[RideController] | None, roll: RollController | None,
                 actuator: ActuatorParams, dt: float = 1e-3) -> None:
        if ride is not None and len(ride) != 4:
            raise ValueError(f"need 4 ride controllers (FL, FR, RL, RR), got {len(ride)}")
        self.ride = list(ride) if ride is not None else None
        self.roll = roll
        self.peak_force = float(actuator.peak_force)
        self._models = [LeaActuator(actuator, dt) for _ in range(4)]

    def reset(self) -> None:
        """Reset every controller."""
        for c in self.ride or ():
            c.reset()
        if self.roll is not None:
            self.roll.reset()
        for m in self._models:
            m.reset()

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
        out = [0.0, 0.0, 0.0, 0.0]
        if self.roll is not None:
            out = list(self.roll.update(lateral_accel))
        if self.ride is not None:
            for i, c in enumerate(self.ride):
                # The roll part of the actual force now (the model's state before this step).
                roll_now = self._models[i].force
                out[i] += c.update(corner_states[i], actual_forces[i] - roll_now)
        if self.roll is not None:
            for m, f_roll in zip(self._models, self.roll.last, strict=True):
                m.step(f_roll)
        f = self.peak_force
        return [f if u > f else (-f if u < -f else u) for u in out]
