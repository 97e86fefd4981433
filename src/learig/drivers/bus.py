"""The bus factory and the bus monitor.

:func:`open_bus` makes a python-can bus from a short spec (the rig config's
``bus`` field or the ``--bus`` option), from a mapping, or from python-can's
own configuration (``can.conf`` / ``~/.canrc`` and the ``CAN_INTERFACE``,
``CAN_CHANNEL``, ``CAN_CONFIG`` environment variables) when neither is given:

``virtual[:CHANNEL]``
    In-process (python-can ``virtual``), the embedded default
    (:data:`DEFAULT_VIRTUAL_CHANNEL`). Used by the lockstep clock. Opened as a
    :class:`FastVirtualBus`: the same channel registry, so it exchanges frames
    with plain python-can ``virtual`` buses on the channel, without the per-frame
    deep copy and queue locking that cost the lockstep loop most of its time.
``socketcan:IFACE``
    Linux SocketCAN, ``can0`` on the rig, ``vcan0`` on a dev box. The bit
    rates are the interface's (``ip link``), not the bus object's; the bus is
    opened with CAN FD frames enabled. Before opening, the interface is checked
    (:func:`check_socketcan`, from ``/sys/class/net/IFACE``): it must exist, be a
    CAN interface, be up and running, and (for CAN FD) have the CAN FD MTU of 72
    bytes; otherwise a :class:`~learig.errors.BusError` names the interface, the
    reason and the ``ip link`` command that fixes it. Bring-up of a real ``can0``
    (bit rates, FD, ``restart-ms``), see ``docs/can.md``, "SocketCAN bring-up"::

        ip link set can0 down
        ip link set can0 type can bitrate 1000000 dbitrate 5000000 fd on restart-ms 100
        ip link set can0 up

    ``restart-ms`` restarts the controller that long after a bus-off; without it
    (0, the kernel's default) a bus-off controller stays off until ``ip link set
    can0 type can restart``, and its interface reports no carrier (``operstate``
    down), which the check refuses.
``udp_multicast[:GROUP]``
    Multi-process on one host (python-can ``udp_multicast``, hop limit 1);
    default group :data:`DEFAULT_UDP_GROUP`. It sends multicast: use it only
    on a host or in a network namespace meant for it (the tests make their
    own with ``unshare -n``).

:class:`BusMonitor` sits on the receive path: error frames are counted and
logged with their decoded class (never passed on as data, never dropped
silently), and bus-state changes (error active, error passive, bus off) are
logged when :meth:`BusMonitor.poll_state` sees them (python-can's
``bus.state``) or when an error frame reports them (SocketCAN: controller
error passive, back to active, bus off, restarted).
"""

from __future__ import annotations

import logging
import os
import queue
import time
from collections.abc import Mapping
from copy import deepcopy
from pathlib import Path
from typing import Any

import can
from can.interfaces import virtual as _virtual
from can.interfaces.udp_multicast import UdpMulticastBus

from learig.errors import BusError

log = logging.getLogger(__name__)

#: Channel of the in-process default bus.
DEFAULT_VIRTUAL_CHANNEL = "learig"
#: IPv4 multicast group of ``udp_multicast`` (python-can's own IPv4 default).
DEFAULT_UDP_GROUP = "239.74.163.2"
#: Interfaces the factory knows.
INTERFACES = ("virtual", "socketcan", "udp_multicast")
#: Where Linux lists its network interfaces (``/sys/class/net/IFACE/{type,flags,...}``).
SYSFS_NET = Path("/sys/class/net")
#: The MTU of a CAN FD capable SocketCAN interface (``CANFD_MTU``), and of classic CAN.
CANFD_MTU, CAN_MTU = 72, 16
_ARPHRD_CAN = 280  # /sys/class/net/IFACE/type of a CAN interface
_IFF_UP = 0x1


def data_frame(frame_id: int, data: bytes | bytearray, fd: bool) -> can.Message:
    """A standard-id data frame to send: CAN FD with bit-rate switch when ``fd``.

    The same message as ``can.Message(arbitration_id=frame_id, data=data,
    is_extended_id=False, is_fd=fd, bitrate_switch=fd)``, built from positional
    arguments: keywords reach python-can's ``__init__`` through a dict, which
    made every frame's message about 35 % dearer (0.2 us) in the loops that
    build one per frame.
    """
    # timestamp, arbitration_id, is_extended_id, is_remote_frame, is_error_frame,
    # channel, dlc, data, is_fd, is_rx, bitrate_switch
    return can.Message(0.0, frame_id, False, False, False, None, None, data, fd, True, fd)


def parse_bus_spec(spec: str) -> dict[str, Any]:
    """``"interface[:channel]"`` to python-can keyword arguments.

    Raises
    ------
    BusError
        For an unknown interface or a socketcan spec without an interface name.
    """
    iface, _, channel = spec.partition(":")
    iface = iface.strip()
    channel = channel.strip()
    if iface not in INTERFACES:
        raise BusError(f"bus {spec!r}: unknown interface {iface!r}; known: {list(INTERFACES)}")
    if iface == "virtual":
        return {"interface": "virtual", "channel": channel or DEFAULT_VIRTUAL_CHANNEL}
    if iface == "socketcan":
        if not channel:
            raise BusError(f"bus {spec!r}: socketcan needs an interface, e.g. socketcan:can0")
        return {"interface": "socketcan", "channel": channel}
    return {"interface": "udp_multicast", "channel": channel or DEFAULT_UDP_GROUP}


def python_can_config(path: str | None = None) -> dict[str, Any]:
    """python-can's own configuration, or the virtual default when it names no interface.

    Parameters
    ----------
    path : str, optional
        A python-can config file instead of the default search path.
    """
    sources = [dict(can.rc), can.util.load_environment_config(), can.util.load_file_config(path)]
    if not any(s.get("interface") or s.get("bustype") for s in sources):
        return {"interface": "virtual", "channel": DEFAULT_VIRTUAL_CHANNEL}
    try:
        return dict(can.util.load_config(path=path))
    except (can.CanError, ValueError, TypeError) as err:
        raise BusError(f"python-can configuration ({path or 'can.conf, CAN_*'}): {err}") from err


def bus_config(spec: str | Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The keyword arguments :func:`open_bus` passes to :class:`can.Bus`.

    Parameters
    ----------
    spec : str, mapping or None
        A spec string (see the module docstring), a mapping with at least
        ``interface`` (and ``channel``, plus any python-can option), or
        ``None`` for python-can's own configuration.
    """
    if spec is None:
        cfg = python_can_config()
    elif isinstance(spec, str):
        cfg = parse_bus_spec(spec)
    else:
        cfg = dict(spec)
        if "bustype" in cfg and "interface" not in cfg:
            cfg["interface"] = cfg.pop("bustype")
        if cfg.get("interface") not in INTERFACES:
            raise BusError(f"bus config {dict(spec)!r}: interface must be one of "
                           f"{list(INTERFACES)}")
    iface = cfg["interface"]
    if iface in ("socketcan", "udp_multicast"):
        cfg.setdefault("fd", True)  # the rig bus is CAN FD: 64-byte frames
    if iface == "udp_multicast":
        cfg.setdefault("hop_limit", 1)  # never beyond the host (or namespace)
    if iface == "socketcan":
        # python-can cannot set bit rates on socketcan (ip link does); drop them quietly
        # so one config file serves every interface.
        for key in ("bitrate", "data_bitrate"):
            cfg.pop(key, None)
    return cfg


class _FastQueue(queue.Queue):  # type: ignore[type-arg]
    """The receive queue of a :class:`FastVirtualBus`: a :class:`queue.Queue` (so plain
    virtual buses put into it as usual) with a cheaper unbounded put."""

    def put_fast(self, item: can.Message) -> None:
        """Put without the bounded-queue machinery (unbounded queues never block)."""
        with self.mutex:
            self.queue.append(item)
            self.unfinished_tasks += 1
            # Getters register as waiters under the mutex, so no wake-up is lost;
            # notify() itself is costly, and nobody waits in the lockstep loop.
            if self.not_empty._waiters:  # type: ignore[attr-defined]
                self.not_empty.notify()


class FastVirtualBus(_virtual.VirtualBus):
    """python-can's ``virtual`` bus, made cheap enough for the lockstep loop.

    It joins python-can's channel registry like any ``virtual`` bus, so it
    exchanges frames both ways with plain python-can virtual buses on the same
    channel (``can.Bus(interface="virtual", channel=...)``). Two differences,
    both safe for the rig's senders, which build a fresh :class:`can.Message`
    for every send and never touch it again:

    * **No deep copy per frame.** python-can deep-copies every sent message
      for every receiver (about 4 us a frame). Here a sent message is handed
      over: the last receiver gets the sender's object (its ``timestamp``,
      ``channel`` and ``is_rx`` set as python-can sets them on the copy),
      only extra receivers get copies. A sender must not reuse or mutate a
      message after :meth:`send`.
    * **Non-blocking receive without locks.** ``recv(0)`` pops the queue's
      deque directly (thread-safe under the GIL) and skips the filter loop
      and the level-9 trace log when no filters are set; a receive with a
      timeout, or with filters, is python-can's own.

    Parameters are those of :class:`can.interfaces.virtual.VirtualBus`.
    """

    def __init__(self, channel: Any = "channel-0", receive_own_messages: bool = False,
                 rx_queue_size: int = 0, preserve_timestamps: bool = False,
                 **kwargs: Any) -> None:
        super().__init__(channel, receive_own_messages, rx_queue_size, preserve_timestamps,
                         **kwargs)
        self._deque: Any = None
        if rx_queue_size:
            return  # a bounded queue keeps python-can's blocking put
        fast = _FastQueue()
        with _virtual.channels_lock:
            # Swap our queue for the fast one; frames that already arrived move over
            # (a frame put by another thread in this instant may be lost, as one sent
            # just before the bus opened would be).
            for i, q in enumerate(self.channel):
                if q is self.queue:
                    while True:
                        try:
                            fast.put_fast(q.get_nowait())
                        except queue.Empty:
                            break
                    self.channel[i] = fast
                    break
        self.queue = fast
        self._deque = fast.queue

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send ``msg`` to every other bus on the channel (``msg`` is handed over).

        Raises
        ------
        can.CanOperationError
            When the bus is closed, or a bounded receiver's queue stayed full.
        """
        if not self._open:  # python-can's _check_if_open, inline: it runs for every frame
            raise can.CanOperationError("Cannot operate on a closed bus")
        timestamp = msg.timestamp if self.preserve_timestamps else time.time()
        own = self.queue
        chan = self.channel
        if len(chan) == 2 and not self.receive_own_messages:
            # The lockstep case: one other bus on the channel gets the message itself.
            try:
                a, b = chan
            except ValueError:  # a bus joined or left meanwhile: the general path
                pass
            else:
                q = b if a is own else a
                if type(q) is _FastQueue and (a is own or b is own):
                    msg.timestamp = timestamp
                    msg.channel = self.channel_id
                    msg.is_rx = True
                    q.put_fast(msg)
                    return
        targets = [q for q in chan if q is not own or self.receive_own_messages]
        last = len(targets) - 1
        all_sent = True
        for i, q in enumerate(targets):
            m = msg if i == last else deepcopy(msg)
            m.timestamp = timestamp
            m.channel = self.channel_id
            m.is_rx = q is not own
            if type(q) is _FastQueue:
                q.put_fast(m)
                continue
            try:
                q.put(m, block=True, timeout=timeout)
            except queue.Full:
                all_sent = False
        if not all_sent:
            raise can.CanOperationError("Could not send message to one or more recipients")

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """Receive a message; ``timeout`` 0 returns at once (see the class notes)."""
        if timeout == 0 and self._filters is None and self._deque is not None:
            if not self._open:  # _check_if_open, inline (every poll)
                raise can.CanOperationError("Cannot operate on a closed bus")
            d = self._deque
            # Only this bus pops its deque, so a non-empty one stays so until popleft;
            # no IndexError for the empty poll that ends every drain (raising costs ~0.3 us).
            return d.popleft() if d else None
        return super().recv(timeout)


class EchoFreeUdpMulticastBus(UdpMulticastBus):
    """python-can's ``udp_multicast`` bus without its own frames coming back.

    Multicast loopback hands every socket on the host each datagram, this bus's
    own too, and python-can passes them on (its ``receive_own_messages`` is not
    honoured): a process would read every frame it sent as received. Here each
    frame sent carries this bus's token in its ``channel`` field (which
    ``udp_multicast`` transmits), and a frame that comes back with it is dropped.
    Other receivers see the token as the frame's channel.

    Parameters are those of :class:`can.interfaces.udp_multicast.UdpMulticastBus`.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._token = f"learig-{os.getpid()}-{id(self):x}"

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send ``msg`` (its ``channel`` is restored afterwards)."""
        channel = msg.channel
        msg.channel = self._token
        try:
            super().send(msg, timeout)
        finally:
            msg.channel = channel

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            msg, filtered = super()._recv_internal(timeout)
            if msg is None or msg.channel != self._token:
                return msg, filtered
            if deadline is not None:  # our own echo: wait out the rest of the timeout
                timeout = max(0.0, deadline - time.monotonic())


def _sysfs(iface: Path, name: str) -> str | None:
    try:
        return (iface / name).read_text().strip()
    except OSError:
        return None


def check_socketcan(channel: str, fd: bool = True) -> None:
    """Check that SocketCAN interface ``channel`` can carry the rig's frames.

    From ``/sys/class/net/<channel>/`` (``type``, ``flags``, ``operstate``,
    ``mtu``): the interface exists, is a CAN interface, is up (``IFF_UP``) and
    running (``operstate`` neither ``down`` nor ``lowerlayerdown``: a CAN
    controller that went bus-off without ``restart-ms`` has no carrier), and,
    with ``fd``, has the CAN FD MTU (72). What cannot be read is not judged (no
    sysfs, or a file missing: python-can's own error then says what is wrong).

    Parameters
    ----------
    channel : str
        Interface name (``can0``, ``vcan0``).
    fd : bool
        The bus is to carry CAN FD frames.

    Raises
    ------
    BusError
        Naming the interface, the reason and the command that fixes it.
    """
    where = f"socketcan:{channel}"
    sysfs = SYSFS_NET
    if not sysfs.is_dir():
        return
    iface = sysfs / channel
    if "/" in channel or channel in ("", ".", "..") or not iface.exists():
        names = sorted(p.name for p in sysfs.iterdir())
        raise BusError(f"bus {where}: no interface {channel!r} (have: {', '.join(names)}): "
                       f"no CAN adapter, or its driver not loaded; a virtual one: ip link add "
                       f"dev {channel} type vcan; ip link set {channel} mtu {CANFD_MTU} up")
    kind = _sysfs(iface, "type")
    if kind is not None and kind != str(_ARPHRD_CAN):
        raise BusError(f"bus {where}: {channel} is not a CAN interface (type {kind}, CAN is "
                       f"{_ARPHRD_CAN})")
    flags = _sysfs(iface, "flags")
    if flags is not None and not int(flags, 0) & _IFF_UP:
        raise BusError(f"bus {where}: interface {channel} is down (ip link set {channel} up)")
    oper = _sysfs(iface, "operstate")
    if oper in ("down", "lowerlayerdown"):
        raise BusError(f"bus {where}: interface {channel} is up but not running (operstate "
                       f"{oper}: no carrier, e.g. bus-off; set restart-ms, or ip link set "
                       f"{channel} type can restart)")
    mtu = _sysfs(iface, "mtu")
    if fd and mtu is not None and int(mtu) != CANFD_MTU:
        raise BusError(f"bus {where}: interface {channel} is not CAN FD capable (MTU {mtu}, "
                       f"CAN FD needs {CANFD_MTU}): ip link set {channel} down; ip link set "
                       f"{channel} mtu {CANFD_MTU} (vcan) or type can ... fd on (can); ip link "
                       f"set {channel} up")


#: Interfaces opened with learig's subclass of python-can's bus.
_BUS_CLASSES: dict[str, type[can.BusABC]] = {"virtual": FastVirtualBus,
                                              "udp_multicast": EchoFreeUdpMulticastBus}


def open_bus(spec: str | Mapping[str, Any] | None = None, **overrides: Any) -> can.BusABC:
    """Open a bus; see :func:`bus_config` for ``spec``.

    Parameters
    ----------
    spec : str, mapping or None
        Which bus.
    **overrides
        Extra python-can keyword arguments (e.g. ``receive_own_messages``).

    Raises
    ------
    BusError
        When python-can cannot open it, or a SocketCAN interface fails
        :func:`check_socketcan` (the message names the spec and the cause).
    """
    cfg = bus_config(spec)
    cfg.update(overrides)
    if cfg.get("interface") == "socketcan" and cfg.get("channel"):
        check_socketcan(str(cfg["channel"]), fd=bool(cfg.get("fd", True)))
    try:
        cls = _BUS_CLASSES.get(cfg["interface"])
        if cls is not None:
            # can.Bus with the class swapped: the same configuration loading.
            kwargs = dict(can.util.load_config(config=cfg))
            del kwargs["interface"]
            bus = cls(kwargs.pop("channel"), **kwargs)
        else:
            bus = can.Bus(**cfg)
    except (can.CanError, OSError, ValueError, ImportError) as err:
        raise BusError(f"cannot open bus {cfg.get('interface')}:{cfg.get('channel')}: {err}"
                       ) from err
    log.info("opened bus %s:%s (fd=%s)", cfg.get("interface"), cfg.get("channel"),
             cfg.get("fd", "n/a"))
    return bus


# SocketCAN error-frame classes (linux/can/error.h), bit of the error frame's id.
_ERROR_CLASSES = (
    (0x001, "TX timeout"),
    (0x002, "lost arbitration"),
    (0x004, "controller problem"),
    (0x008, "protocol violation"),
    (0x010, "transceiver status"),
    (0x020, "no ACK on transmission"),
    (0x040, "bus off"),
    (0x080, "bus error"),
    (0x100, "controller restarted"),
)
_CONTROLLER_STATUS = (
    (0x01, "RX overflow"), (0x02, "TX overflow"), (0x04, "RX warning"),
    (0x08, "TX warning"), (0x10, "RX passive"), (0x20, "TX passive"), (0x40, "back to active"),
)


def describe_error_frame(msg: can.Message) -> str:
    """Human-readable classes of a SocketCAN error frame (id bits and controller byte)."""
    classes = [text for bit, text in _ERROR_CLASSES if msg.arbitration_id & bit]
    if msg.arbitration_id & 0x004 and len(msg.data) > 1:
        classes += [text for bit, text in _CONTROLLER_STATUS if msg.data[1] & bit]
    return ", ".join(classes) or f"error frame id 0x{msg.arbitration_id:X}"


class BusMonitor:
    """Counts and logs error frames and bus-state changes of one bus.

    Parameters
    ----------
    bus : can.BusABC
        The bus to watch.
    logger : logging.Logger, optional
        Where to log (default this module's logger).

    Attributes
    ----------
    error_frames : int
        Error frames seen.
    state_changes : list of (can.BusState, can.BusState)
        Every change seen, old and new.
    """

    def __init__(self, bus: can.BusABC, logger: logging.Logger | None = None) -> None:
        self.bus = bus
        self.log = logger or log
        self.error_frames = 0
        self.state_changes: list[tuple[can.BusState, can.BusState]] = []
        self._state = self._read_state()

    def _read_state(self) -> can.BusState:
        try:
            return self.bus.state
        except (NotImplementedError, can.CanError):
            return can.BusState.ACTIVE

    def accept(self, msg: can.Message) -> bool:
        """True for a data frame; an error frame is counted, logged and refused."""
        if msg.is_error_frame:
            self.error_frames += 1
            self.log.warning("CAN error frame on %s: %s", self.bus.channel_info,
                             describe_error_frame(msg))
            self._state_from_error_frame(msg)
            return False
        return True

    def _state_from_error_frame(self, msg: can.Message) -> None:
        # SocketCAN reports controller state changes as error frames, not as bus.state.
        cid = msg.arbitration_id
        ctrl = msg.data[1] if len(msg.data) > 1 else 0
        if cid & 0x040:
            self._set_state(can.BusState.ERROR)
        elif cid & 0x100 or (cid & 0x004 and ctrl & 0x40):
            self._set_state(can.BusState.ACTIVE)
        elif cid & 0x004 and ctrl & 0x30:
            self._set_state(can.BusState.PASSIVE)

    def _set_state(self, new: can.BusState) -> None:
        if new != self._state:
            self.state_changes.append((self._state, new))
            level = logging.INFO if new == can.BusState.ACTIVE else logging.ERROR
            self.log.log(level, "CAN bus %s state %s -> %s", self.bus.channel_info,
                         self._state.name, new.name)
            self._state = new

    def poll_state(self) -> can.BusState:
        """Read the bus state, log a change; return the state."""
        self._set_state(self._read_state())
        return self._state

    def drain(self, limit: int = 1000) -> list[can.Message]:
        """Receive every frame waiting now (non-blocking), error frames filtered out.

        Raises
        ------
        BusError
            When the bus fails to receive.
        """
        out = []
        recv = self.bus.recv
        try:
            for _ in range(limit):
                msg = recv(0.0)
                if msg is None:
                    break
                if not msg.is_error_frame or self.accept(msg):  # accept() logs error frames
                    out.append(msg)
        except can.CanError as err:
            raise BusError(f"receive failed on {self.bus.channel_info}: {err}") from err
        return out
