"""The safety supervisor that runs in every plant cycle.

It judges what the plant receives and what it computes, and drives the rig
to its defined safe state when a limit is broken:

* strut travel beyond the bump or rebound limit (65 mm each way);
* an implausible force: beyond the actuator's peak force (with a margin for
  quantisation), or not finite;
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
from collections.abc import Sequence
from dataclasses import dataclass, field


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
        forces : list of float
            Strut forces received for this cycle, N.
        """
        lim = self.limits
        if now - self.last_valid_demand > lim.demand_timeout:
            if not self.safe:
                self.demand_timeouts += 1
            self._trip(now, "demand_timeout",
                       f"no valid force demand for {1e3 * (now - self.last_valid_demand):.1f} ms")
        # Each cycle passes, so look at the corners one by one only when one may trip: the
        # range first (a NaN travel never trips; a NaN or infinite force makes the sum so).
        if travel and (max(travel) > lim.travel_rebound or -min(travel) > lim.travel_bump):
            for i, x in enumerate(travel):
                if x > lim.travel_rebound or -x > lim.travel_bump:
                    self._trip(now, "travel", f"corner {i}: travel {1e3 * x:.1f} mm beyond limit")
        cap = lim.peak_force * lim.force_margin
        if not (-cap <= min(forces) and max(forces) <= cap and math.isfinite(sum(forces))):
            for i, f in enumerate(forces):
                if not math.isfinite(f) or abs(f) > cap:
                    self._trip(now, "force", f"corner {i}: implausible force {f} N")
        return not self.safe

    def rearm(self, now: float) -> bool:
        """Leave the safe state if the demand stream is healthy now; True when re-armed."""
        if now - self.last_valid_demand > self.limits.demand_timeout:
            return False
        self.safe = False
        self.e2e_errors_in_row = 0
        return True
