"""The rig's side of the contract: what the plant sends and what it reads back.

The plant loop (and the tests) build ``StrutState``, ``StrutTruth``,
``BodyMotion`` and ``RigControl`` frames from physical values and check and
decode the drive's ``ForceDemand`` and ``DriveStatus``, through the same
endpoints the drive uses. Nothing here knows the physics: values come in as
numbers in the DBC's units and sign conventions.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from learig.drivers.database import RigDatabase, load_database
from learig.drivers.e2e import E2EStatus
from learig.drivers.endpoint import RxEndpoint, TxEndpoint

CORNERS = ("FL", "FR", "RL", "RR")


def strut_state_values(tick: int, x2: Mapping[str, float], x2_dot: Mapping[str, float],
                       body_accel: Mapping[str, float] | None = None,
                       wheel_accel: Mapping[str, float] | None = None,
                       valid: int = 0xF) -> dict[str, float]:
    """``StrutState`` signals from per-corner values.

    Parameters
    ----------
    tick : int
        Plant cycle count.
    x2, x2_dot : mapping
        Strut displacement (m, + rebound) and extension rate (m/s) by corner.
    body_accel, wheel_accel : mapping, optional
        Vertical accelerations, m/s^2 (+ up); zero when not given.
    valid : int
        Sensor-valid bits, bit 0 FL .. bit 3 RR.
    """
    v: dict[str, float] = {"StrutState_PlantTick": tick & 0xFFFFFFFF, "StrutSensorValid": valid}
    for c in CORNERS:
        v[f"StrutDisp_{c}"] = x2[c]
        v[f"StrutVel_{c}"] = x2_dot[c]
        v[f"BodyAccel_{c}"] = body_accel[c] if body_accel else 0.0
        v[f"WheelAccel_{c}"] = wheel_accel[c] if wheel_accel else 0.0
    return v


def strut_truth_values(tick: int, x1: Mapping[str, float], x3: Mapping[str, float],
                       x4: Mapping[str, float]) -> dict[str, float]:
    """``StrutTruth`` signals: tyre deflection x1 (m), wheel x3 and body x4 velocity (m/s)."""
    v: dict[str, float] = {"StrutTruth_PlantTick": tick & 0xFFFFFFFF}
    for c in CORNERS:
        v[f"TyreDefl_{c}"] = x1[c]
        v[f"WheelVel_{c}"] = x3[c]
        v[f"BodyVel_{c}"] = x4[c]
    return v


def rig_control_values(mode: int, enable: bool, estop: bool = False, heartbeat: int = 0,
                       setpoints: Mapping[str, float] | None = None,
                       roll_cancellation: float = 0.0) -> dict[str, float]:
    """``RigControl`` signals; ``setpoints`` (N) by corner for force-test mode."""
    v: dict[str, float] = {"RigMode": int(mode), "RigEnable": int(enable),
                           "RigEStop": int(estop), "RigHeartbeat": heartbeat & 0xFFFF,
                           "RollCancellation": roll_cancellation}
    for c in CORNERS:
        v[f"ForceSetpoint_{c}"] = setpoints[c] if setpoints else 0.0
    return v


def corner_map(values: Sequence[float] | float) -> dict[str, float]:
    """A per-corner mapping from one value or four (FL, FR, RL, RR)."""
    if isinstance(values, int | float):
        return dict.fromkeys(CORNERS, float(values))
    return dict(zip(CORNERS, (float(x) for x in values), strict=True))


class RigSide:
    """Send the plant's frames and read the drive's, E2E on both ways.

    Parameters
    ----------
    database : RigDatabase, optional
        The DBC (default the shipped one).

    Attributes
    ----------
    force, status : dict or None
        Latest usable ``ForceDemand`` and ``DriveStatus`` values.
    """

    def __init__(self, database: RigDatabase | None = None) -> None:
        rdb = database or load_database()
        self.tx = {n: TxEndpoint(rdb, n)
                   for n in ("StrutState", "StrutTruth", "RigControl", "BodyMotion")}
        self.rx_force = RxEndpoint(rdb, "ForceDemand")
        self.rx_status = RxEndpoint(rdb, "DriveStatus")
        self._rx = {self.rx_force.frame_id: self.rx_force,
                    self.rx_status.frame_id: self.rx_status}

    def frame(self, name: str, values: Mapping[str, float]) -> tuple[int, bytes]:
        """``(frame id, bytes)`` of the next protected frame of message ``name``."""
        ep = self.tx[name]
        return ep.frame_id, ep.frame(values)

    def receive(self, frame_id: int, data: bytes | bytearray, now: float) -> E2EStatus | None:
        """Check and decode a frame from the drive (None: not a drive frame)."""
        ep = self._rx.get(frame_id)
        return None if ep is None else ep.check(data, now)

    @property
    def force(self) -> dict[str, float] | None:
        """Latest usable ``ForceDemand`` values."""
        return self.rx_force.values

    @property
    def status(self) -> dict[str, float] | None:
        """Latest usable ``DriveStatus`` values."""
        return self.rx_status.values
