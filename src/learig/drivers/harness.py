"""A lockstep harness: scripted rig frames against the emulated drive over a virtual bus.

Each :meth:`LockstepHarness.step` is one millisecond of virtual time: the rig
side sends ``StrutState`` and ``StrutTruth`` (every step, unless told not to)
and ``RigControl`` and ``BodyMotion`` (at their DBC cycles); the
:class:`~learig.drivers.emulated.DriveNode` receives them and steps; and the
rig side reads back ``ForceDemand`` and ``DriveStatus``. All of it goes
through python-can ``virtual`` buses, the real codec and E2E on both ends.
Tests and CI checks of the drive use it; the full plant loop replaces the
scripted states with the simulated vehicle.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import dataclass

from learig.drivers.bus import data_frame, open_bus
from learig.drivers.emulated import CORNERS, DriveNode, DriveState, EmulatedDrive
from learig.drivers.rigside import RigSide, strut_state_values, strut_truth_values

#: A corner's quarter-car state ``(x1, x2, x3, x4)``: m, m, m/s, m/s.
CornerState = tuple[float, float, float, float]

_channels = itertools.count()


@dataclass(frozen=True)
class Sample:
    """What one step showed.

    Attributes
    ----------
    t : float
        Virtual time of the step, s.
    state : DriveState
        The drive's state after the step.
    command, force : dict
        Command into the LEA and actual force by corner, N (drive internals).
    bus_force : dict or None
        The ``ForceDemand`` values the rig side decoded from the bus this
        step (``None`` when none arrived or it failed E2E).
    """

    t: float
    state: DriveState
    command: dict[str, float]
    force: dict[str, float]
    bus_force: dict[str, float] | None


class LockstepHarness:
    """Rig side and drive on one virtual bus, stepped together.

    Parameters
    ----------
    drive : EmulatedDrive
        The drive under test.
    channel : str, optional
        Virtual channel name (default: a fresh one per harness).

    Attributes
    ----------
    rig_values : dict
        ``RigControl`` signals sent at its cycle (see
        :func:`learig.drivers.rigside.rig_control_values`).
    body_values : dict or None
        ``BodyMotion`` signals sent at its cycle (``None``: not sent).
    send_strut, send_rig : bool
        Set False to stop a stream (timeout tests).
    """

    def __init__(self, drive: EmulatedDrive, channel: str | None = None) -> None:
        ch = channel or f"learig-harness-{next(_channels)}"
        self.drive = drive
        self.rig_bus = open_bus(f"virtual:{ch}")
        self.drive_bus = open_bus(f"virtual:{ch}")
        self.node = DriveNode(self.drive_bus, drive)
        self.rig = RigSide(drive.db)
        self.dt = drive.config.dt
        self.k = 0
        self.rig_values: dict[str, float] = {}
        self.body_values: dict[str, float] | None = None
        self.send_strut = True
        self.send_rig = True
        self._rig_every = drive.db["RigControl"].every(self.dt)
        self._body_every = drive.db["BodyMotion"].every(self.dt)
        self._corrupt: dict[str, int] = {}
        self._fd = {ep.frame_id: ep.is_fd for ep in self.rig.tx.values()}

    def close(self) -> None:
        """Shut both buses down."""
        self.rig_bus.shutdown()
        self.drive_bus.shutdown()

    def __enter__(self) -> LockstepHarness:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def corrupt_next(self, message: str, byte: int = -1) -> None:
        """Flip the low bit of ``byte`` in the next frame of ``message``, after its CRC."""
        self._corrupt[message] = byte

    def _send(self, name: str, values: Mapping[str, float]) -> None:
        fid, data = self.rig.frame(name, values)
        if name in self._corrupt:
            buf = bytearray(data)
            buf[self._corrupt.pop(name)] ^= 0x01
            data = bytes(buf)
        self.rig_bus.send(data_frame(fid, data, self._fd[fid]))

    def step(self, states: Mapping[str, CornerState] | None = None) -> Sample:
        """One step: send the rig's frames for ``states`` (zeros by default), step the drive.

        Parameters
        ----------
        states : mapping, optional
            ``(x1, x2, x3, x4)`` by corner; the strut rate sent is ``x4 - x3``.
        """
        now = self.k * self.dt
        st = states or dict.fromkeys(CORNERS, (0.0, 0.0, 0.0, 0.0))
        if self.send_strut:
            x1 = {c: st[c][0] for c in CORNERS}
            x2 = {c: st[c][1] for c in CORNERS}
            x3 = {c: st[c][2] for c in CORNERS}
            x4 = {c: st[c][3] for c in CORNERS}
            x2dot = {c: x4[c] - x3[c] for c in CORNERS}
            self._send("StrutState", strut_state_values(self.k, x2, x2dot))
            self._send("StrutTruth", strut_truth_values(self.k, x1, x3, x4))
        if self.send_rig and self.k % self._rig_every == 0:
            self._send("RigControl", self.rig_values)
        if self.body_values is not None and self.k % self._body_every == 0:
            self._send("BodyMotion", self.body_values)
        self.node.step(now)
        bus_force = None
        while (msg := self.rig_bus.recv(0.0)) is not None:
            status = self.rig.receive(msg.arbitration_id, msg.data, now)
            if msg.arbitration_id == self.rig.rx_force.frame_id and status is not None \
                    and status.usable:
                bus_force = self.rig.force
        self.k += 1
        d = self.drive
        return Sample(now, d.state, dict(d.command), dict(d.force), bus_force)

    def run(self, steps: int, states: Mapping[str, CornerState] | None = None) -> list[Sample]:
        """``steps`` steps with the same ``states``."""
        return [self.step(states) for _ in range(steps)]
