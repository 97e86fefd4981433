"""The rig's CAN database: the DBC file, read with cantools, and its conventions.

The DBC (``learig/data/learig_rig.dbc``) is the single source of truth for
ids, layouts, scaling, cycle times and E2E data ids. Besides the standard
attributes (``GenMsgCycleTime`` in ms, ``VFrameFormat``, ``CANFD_BRS``,
``Baudrate``, ``BaudrateCANFD``) it uses learig's own:

``E2EProfile`` (message, string)
    ``"P05"`` for AUTOSAR E2E Profile 5, empty for an unprotected frame.
``E2EDataId`` (message, int)
    The 16-bit data id folded into the CRC (never transmitted).
``E2EMaxDeltaCounter`` (message, int)
    Largest accepted counter step (1: any lost frame is a wrong sequence).
``E2ETimeoutMs`` (message, int)
    Receive timeout, ms.
``PlantTruth`` (signal, int)
    1 for a virtual sensor a production car does not have.

A protected message ``Name`` carries ``Name_CRC`` (16 bits at bit 0) and
``Name_Counter`` (8 bits at bit 16), the Profile 5 header at offset 0.
:func:`load_database` checks all of this and names the file, the message or
signal and the reason in its errors.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path

import cantools
from cantools.database.can import Database, Message

from learig.errors import DbcError

#: The DBC shipped with learig.
DEFAULT_DBC_NAME = "learig_rig.dbc"

#: Profile names in ``E2EProfile`` that learig implements.
E2E_PROFILES = ("P05",)


@dataclass(frozen=True)
class E2EConfig:
    """E2E protection of one message, from its DBC attributes.

    Attributes
    ----------
    profile : str
        ``"P05"``.
    data_id : int
        16-bit data id.
    max_delta_counter : int
        Largest accepted counter step.
    timeout : float
        Receive timeout, s.
    crc_signal, counter_signal : str
        Names of the header signals.
    """

    profile: str
    data_id: int
    max_delta_counter: int
    timeout: float
    crc_signal: str
    counter_signal: str


@dataclass(frozen=True)
class MessageInfo:
    """A message with the learig attributes read out.

    Attributes
    ----------
    message : cantools Message
        The cantools message.
    cycle_time : float
        Send period, s (0 for an event message).
    e2e : E2EConfig or None
        Its protection, ``None`` when unprotected.
    """

    message: Message
    cycle_time: float
    e2e: E2EConfig | None

    @property
    def name(self) -> str:
        """Message name."""
        return str(self.message.name)

    @property
    def frame_id(self) -> int:
        """Arbitration id."""
        return int(self.message.frame_id)

    def every(self, dt: float) -> int:
        """Steps of ``dt`` (s) between two frames: the cycle time in whole steps, at least
        1 (an event message: every step it has something to send)."""
        return max(1, round(self.cycle_time / dt))


class RigDatabase:
    """The loaded DBC with the learig attributes of each message.

    Parameters
    ----------
    db : cantools Database
        As loaded by cantools.
    source : str
        The file it came from, for messages.
    """

    def __init__(self, db: Database, source: str) -> None:
        self.db = db
        self.source = source
        self.messages: dict[str, MessageInfo] = {}
        self.by_id: dict[int, MessageInfo] = {}
        for m in db.messages:
            info = _message_info(m, source)
            self.messages[info.name] = info
            self.by_id[info.frame_id] = info

    def __getitem__(self, name: str) -> MessageInfo:
        try:
            return self.messages[name]
        except KeyError:
            raise DbcError(self.source, name,
                           f"no such message; known: {sorted(self.messages)}") from None

    def bus_attribute(self, name: str, default: int) -> int:
        """A bus-level integer attribute (e.g. ``Baudrate``), or ``default``."""
        attrs = getattr(self.db.dbc, "attributes", None) or {}
        if name in attrs:
            return int(attrs[name].value)
        defs = getattr(self.db.dbc, "attribute_definitions", None) or {}
        if name in defs and defs[name].default_value is not None:
            return int(defs[name].default_value)
        return default

    @property
    def nominal_bitrate(self) -> int:
        """Arbitration bit rate from the DBC (``Baudrate``), bit/s."""
        return self.bus_attribute("Baudrate", 1_000_000)

    @property
    def data_bitrate(self) -> int:
        """CAN FD data bit rate from the DBC (``BaudrateCANFD``), bit/s."""
        return self.bus_attribute("BaudrateCANFD", 5_000_000)


def _attr(m: Message, name: str) -> object | None:
    attrs = m.dbc.attributes if m.dbc is not None else {}
    if name in attrs:
        return attrs[name].value
    return None


def _message_info(m: Message, source: str) -> MessageInfo:
    where = f"BO_ {m.name} (0x{m.frame_id:X})"
    if m.cycle_time is None:
        raise DbcError(source, where, "no GenMsgCycleTime: every rig message is cyclic")
    for s in m.signals:
        if s.byte_order != "little_endian":
            raise DbcError(source, f"{where}.{s.name}", "big-endian signal: the rig bus is Intel")
        if s.is_multiplexer or s.multiplexer_ids:
            raise DbcError(source, f"{where}.{s.name}", "multiplexed signals are not supported")
    profile = _attr(m, "E2EProfile") or ""
    e2e = None
    if profile:
        if profile not in E2E_PROFILES:
            raise DbcError(source, f"{where}.E2EProfile",
                           f"unknown profile {profile!r}; known: {list(E2E_PROFILES)}")
        crc_name, ctr_name = f"{m.name}_CRC", f"{m.name}_Counter"
        names = {s.name: s for s in m.signals}
        crc, ctr = names.get(crc_name), names.get(ctr_name)
        if crc is None or crc.start != 0 or crc.length != 16 or crc.is_signed:
            raise DbcError(source, f"{where}.{crc_name}",
                           "Profile 5 needs an unsigned 16-bit CRC signal at bit 0")
        if ctr is None or ctr.start != 16 or ctr.length != 8 or ctr.is_signed:
            raise DbcError(source, f"{where}.{ctr_name}",
                           "Profile 5 needs an unsigned 8-bit counter signal at bit 16")
        data_id = _attr(m, "E2EDataId")
        if data_id is None or not 0 <= int(data_id) <= 0xFFFF:
            raise DbcError(source, f"{where}.E2EDataId", "missing or not a 16-bit data id")
        timeout_ms = _attr(m, "E2ETimeoutMs")
        if timeout_ms is None or int(timeout_ms) <= 0:
            raise DbcError(source, f"{where}.E2ETimeoutMs", "missing or not positive")
        e2e = E2EConfig(
            profile=str(profile),
            data_id=int(data_id),
            max_delta_counter=int(_attr(m, "E2EMaxDeltaCounter") or 1),
            timeout=int(timeout_ms) / 1000.0,
            crc_signal=crc_name,
            counter_signal=ctr_name,
        )
    return MessageInfo(message=m, cycle_time=m.cycle_time / 1000.0, e2e=e2e)


def default_dbc_path() -> Path:
    """Path of the shipped DBC."""
    return Path(str(resources.files("learig.data").joinpath(DEFAULT_DBC_NAME)))


def load_database(path: str | Path | None = None) -> RigDatabase:
    """Load and check a rig DBC; ``None`` loads the shipped one (cached).

    Raises
    ------
    DbcError
        For an unreadable or unparsable file, or one that breaks the
        conventions above; the message names the file, message and reason.
    """
    if path is None:
        return _default_database()
    return _load(Path(path))


@lru_cache(maxsize=1)
def _default_database() -> RigDatabase:
    return _load(default_dbc_path())


def _load(path: Path) -> RigDatabase:
    source = str(path)
    try:
        db = cantools.database.load_file(source, database_format="dbc", strict=True)
    except OSError as err:
        raise DbcError(source, "", f"cannot read: {err.strerror or err}") from err
    except Exception as err:  # cantools raises its own ParseError and ValueError kinds
        raise DbcError(source, "", f"not a valid DBC: {err}") from err
    if not isinstance(db, Database):
        raise DbcError(source, "", "not a CAN database")
    return RigDatabase(db, source)
