"""The safety supervisor that runs in every plant cycle.

It judges what the plant receives and what it computes, and drives the rig
to its defined safe state when a limit is broken:

* strut travel beyond the bump or rebound limit (65 mm each way), or not
  finite;
* an implausible force: beyond the actuator's peak force (with a margin for
  quantisation), or not finite;
* a non-finite plant state (a NaN or an infinity in the model's snapshot:
  deflections, velocities, accelerations, body motion), e.g. from a gap in an
  imported road;
* the force-demand stream lost: no valid frame for ``demand_timeout`` s;
* E2E failures: more than ``max_e2e_errors`` failed frames in a row;
* an E-stop.

Safe state: the plant applies no actuator force (the strut's spring carries
the body and the drive is commanded off), and the rig-control frames say
disabled with the E-stop bit set. The state is latched; only :meth:`rearm`
(an explicit act of the operator or the sequence) leaves it, and only while
the demand stream is healthy.

This lives in ``plant_rt`` rather than in ``rig`` because it must act inside
the loop's cycle and ``plant_rt`` does not import ``rig``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from learig.plant_rt.physics import four_corner as fc

_INF = math.inf
#: Non-finite state entries a reason names (the rest are counted).
_MAX_NAMED = 6


def _state_names() -> tuple[tuple[int | None, str], ...]:
    """What each entry of a model snapshot (``SNAP_*`` layout) is, for the reasons given:
    ``(corner index, quantity)``, the corner ``None`` for the body motion."""
    names: list[tuple[int | None, str]] = [(None, f"state[{j}]") for j in range(fc.N_SNAP)]
    for start, quantity in (
            (fc.SNAP_X1, "tyre deflection x1"), (fc.SNAP_X2, "suspension deflection x2"),
            (fc.SNAP_X3, "wheel velocity x3"), (fc.SNAP_X4, "body velocity x4"),
            (fc.SNAP_X2_DOT, "strut velocity"), (fc.SNAP_BODY_ACCEL, "body acceleration"),
            (fc.SNAP_WHEEL_ACCEL, "wheel acceleration")):
        for i in range(len(fc.CORNERS)):
            names[start + i] = (i, quantity)
    for j, quantity in (
            (fc.SNAP_LAT_ACCEL, "lateral acceleration"),
            (fc.SNAP_LONG_ACCEL, "longitudinal acceleration"), (fc.SNAP_ROLL, "roll"),
            (fc.SNAP_ROLL_RATE, "roll rate"), (fc.SNAP_YAW_RATE, "yaw rate"),
            (fc.SNAP_PITCH, "pitch"), (fc.SNAP_HEAVE, "heave"), (fc.SNAP_SPEED, "speed")):
        names[j] = (None, quantity)
    return tuple(names)


_STATE_NAMES = _state_names()


def _within(values: Sequence[float], lo: float, hi: float) -> bool:
    """Whether ``lo <= v <= hi`` for every value: False for a NaN (or an infinity beyond
    the range). Four values (the corners, every cycle) unrolled: about half the cost of
    ``min``, ``max`` and ``sum`` over them."""
    if len(values) == 4:
        a, b, c, d = values
        return lo <= a <= hi and lo <= b <= hi and lo <= c <= hi and lo <= d <= hi
    return all(lo <= v <= hi for v in values)


def _corner(i: int) -> str:
    """``corner 1 (FR)``."""
    return f"corner {i} ({fc.CORNERS[i]})" if i < len(fc.CORNERS) else f"corner {i}"


@dataclass(frozen=True)
class SafetyLimits:
    """Limits the supervisor enforces, SI units."""

    travel_bump: float = 0.065
    travel_rebound: float = 0.065
    peak_force: float = 5000.0
    force_margin: float = 1.02
    demand_timeout: float = 0.020
    max_e2e_errors: int = 3


@dataclass
class SafetyEvent:
    """One reason the supervisor entered (or would enter) the safe state."""

    time: float
    kind: str
    detail: str


@dataclass
class SafetySupervisor:
    """Watches each cycle; latches the safe state on a breach.

    Parameters
    ----------
    limits : SafetyLimits
        The limits.
    """

    limits: SafetyLimits = field(default_factory=SafetyLimits)
    safe: bool = False
    events: list[SafetyEvent] = field(default_factory=list)
    last_valid_demand: float = 0.0
    e2e_errors_in_row: int = 0
    demand_timeouts: int = 0
    e2e_failures: int = 0
    demands_received: int = 0

    def _trip(self, now: float, kind: str, detail: str) -> None:
        if not self.safe:
            self.events.append(SafetyEvent(now, kind, detail))
        self.safe = True

    def demand_received(self, now: float) -> None:
        """A force-demand frame passed the E2E check at ``now`` (s)."""
        self.last_valid_demand = now
        self.e2e_errors_in_row = 0
        self.demands_received += 1

    def demand_rejected(self, now: float, reason: str) -> None:
        """A force-demand frame failed the E2E check."""
        self.e2e_failures += 1
        self.e2e_errors_in_row += 1
        if self.e2e_errors_in_row > self.limits.max_e2e_errors:
            self._trip(now, "e2e", f"{self.e2e_errors_in_row} failed frames in a row ({reason})")

    def estop(self, now: float, source: str = "operator") -> None:
        """E-stop: safe state at once."""
        self._trip(now, "estop", f"E-stop from {source}")

    def check(self, now: float, travel: Sequence[float], forces: Sequence[float]) -> bool:
        """Judge one cycle; True when forces may be applied.

        Parameters
        ----------
        now : float
            Simulated time, s.
        travel : sequence of float
            Suspension deflection ``x2`` per corner, m (+ = rebound); empty when
            the LEA struts are not in the simulated car (passive reference).
        forces : sequence of float
            Strut forces received for this cycle, N.

        Returns
        -------
        bool
            False in the safe state (latched, or entered now).
        """
        lim = self.limits
        if now - self.last_valid_demand > lim.demand_timeout:
            if not self.safe:
                self.demand_timeouts += 1
            self._trip(now, "demand_timeout",
                       f"no valid force demand for {1e3 * (now - self.last_valid_demand):.1f} ms")
        # Each cycle passes, so the fast path is one chained comparison per corner: False
        # for a value out of range and for a NaN (min and max would skip a NaN after the
        # first place), so only a cycle with something to report looks further.
        lo, hi = -lim.travel_bump, lim.travel_rebound
        if travel and not _within(travel, lo, hi):
            self._judge(now, "travel", travel, lo, hi,
                        lambda x: f"travel {1e3 * x:.1f} mm beyond limit")
        cap = lim.peak_force * lim.force_margin
        if not _within(forces, -cap, cap):
            self._judge(now, "force", forces, -cap, cap, lambda f: f"implausible force {f} N")
        return not self.safe

    def _judge(self, now: float, kind: str, values: Sequence[float], lo: float, hi: float,
               why: Callable[[float], str]) -> None:
        """The slow path: trip once, naming every corner whose value is out of
        ``[lo, hi]`` (a non-finite one as such)."""
        out = [f"{_corner(i)}: {kind} not finite ({x!r})" if not math.isfinite(x)
               else f"{_corner(i)}: {why(x)}"
               for i, x in enumerate(values) if not lo <= x <= hi]
        if out:
            self._trip(now, kind, "; ".join(out))

    def check_state(self, now: float, state: NDArray[np.float64]) -> bool:
        """Judge the plant's state for this cycle; True when it is finite.

        A NaN or an infinity anywhere trips the safe state, the reason naming each
        non-finite quantity and its corner. The cost each cycle is one dot product and
        one comparison (False for NaN).

        Parameters
        ----------
        now : float
            Simulated time, s.
        state : ndarray
            The model's snapshot (layout ``SNAP_*`` of
            :mod:`learig.plant_rt.physics.four_corner`), SI units.

        Returns
        -------
        bool
            False when a value in ``state`` is not finite (the safe state is latched).
        """
        if state.dot(state) < _INF:  # NaN < inf is False; so is an overflow to inf
            return True
        bad = [j for j, x in enumerate(state.tolist()) if not math.isfinite(x)]
        what = "not finite"
        if not bad:  # finite, but its square overflows: as good as not finite
            bad, what = [int(np.argmax(np.abs(state)))], "beyond any plausible value"
        names = []
        for j in bad[:_MAX_NAMED]:
            corner, quantity = _STATE_NAMES[j] if j < len(_STATE_NAMES) else (None,
                                                                              f"state[{j}]")
            where = _corner(corner) if corner is not None else "body"
            names.append(f"{where}: {quantity} = {float(state[j])!r}")
        more = f" (+{len(bad) - _MAX_NAMED} more)" if len(bad) > _MAX_NAMED else ""
        self._trip(now, "state", f"plant state {what}: {'; '.join(names)}{more}")
        return False

    def rearm(self, now: float) -> bool:
        """Leave the safe state if the demand stream is healthy now; True when re-armed."""
        if now - self.last_valid_demand > self.limits.demand_timeout:
            return False
        self.safe = False
        self.e2e_errors_in_row = 0
        return True
