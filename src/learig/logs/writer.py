"""EvidenceWriter: one MCAP file per run, JSON-encoded, crash-safe to the last chunk.

Messages are grouped in chunks; a chunk is closed and handed to the operating
system when it reaches ``chunk_size_bytes``, when it spans ``flush_interval_s``
of log time, or when ``flush_interval_s`` of wall time has passed since the last
flush, whichever comes first. A process killed with SIGKILL therefore loses only
the open chunk: at most ``flush_interval_s`` (0.5 s by default) of data, both in
log time and in wall time. :meth:`EvidenceWriter.close` writes the summary and
footer (the file is then *complete*); :func:`learig.logs.signals.finalize_on_signals`
makes SIGINT and SIGTERM do the same.

Log times are integer nanoseconds on the run clock: simulated time in the
virtual clock, monotonic time since the run start in the real-time clock (the
``clock`` and ``time_origin_utc`` metadata say which).

The writer is not thread-safe: call it from one thread (the main thread if
signals are to finalize it). Records are laid out by :mod:`learig.logs.mcapfile`
(the ``mcap`` package's record classes, with a fast path for messages).
"""

from __future__ import annotations

import contextlib
import json
import math
import mimetypes
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

from mcap.writer import LIBRARY_IDENTIFIER

import learig
from learig.errors import EvidenceError
from learig.logs import schemas as sch
from learig.logs.identity import software_identity
from learig.logs.mcapfile import McapFile
from learig.logs.results import Measurement, RunResult, StepResult

try:
    import orjson
except ImportError:  # optional: the stdlib fallback is ~10x slower
    orjson = None

#: Name of the metadata record holding the software identity and run facts.
METADATA_NAME = "learig"
#: MCAP profile string of learig evidence.
PROFILE = "learig-evidence-1"
#: Bytes of an MCAP Message record besides its payload (opcode, length, header).
_MSG_OVERHEAD = 1 + 8 + 2 + 4 + 8 + 8

_COMPRESSION = {"zstd": "zstd", "lz4": "lz4", "none": ""}


def json_safe(obj: Any) -> Any:
    """``obj`` with non-finite floats replaced by None (JSON has no NaN), numpy as lists."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if hasattr(obj, "tolist"):  # numpy scalar or array
        return json_safe(obj.tolist())
    return obj


def _dumps_stdlib(obj: Any) -> bytes:
    try:
        return json.dumps(obj, allow_nan=False, separators=(",", ":")).encode()
    except (ValueError, TypeError):
        return json.dumps(json_safe(obj), allow_nan=False, separators=(",", ":")).encode()


if orjson is not None:
    _OPT = orjson.OPT_SERIALIZE_NUMPY

    def dumps(obj: Any) -> bytes:
        """Compact JSON bytes of ``obj``; NaN/inf become null, numpy values are numbers."""
        return orjson.dumps(obj, option=_OPT)
else:  # pragma: no cover - exercised only without orjson
    def dumps(obj: Any) -> bytes:
        """Compact JSON bytes of ``obj``; NaN/inf become null, numpy values are numbers."""
        return _dumps_stdlib(obj)


class RecordChannel:
    """Handle of a flat-record channel (plant cycles, decoded CAN signals).

    Attributes
    ----------
    topic : str
        Channel topic.
    channel_id : int
        MCAP channel id.
    fields : tuple of str
        Field names, in the order :meth:`EvidenceWriter.write_record` takes values.
    """

    __slots__ = ("channel_id", "fields", "topic")

    def __init__(self, topic: str, channel_id: int, fields: tuple[str, ...]) -> None:
        self.topic = topic
        self.channel_id = channel_id
        self.fields = fields

    def __repr__(self) -> str:
        return f"RecordChannel({self.topic!r}, {len(self.fields)} fields)"


class EvidenceWriter:
    """Writes one run's MCAP evidence file.

    Parameters
    ----------
    path : str or Path
        The file to create (an existing one is replaced).
    metadata : mapping, optional
        Run facts for the ``learig`` metadata record beside the software
        identity: ``seed``, ``clock`` (``virtual``/``realtime``), ``sequence``,
        ``dut``, ``time_origin_utc``...
    chunk_size_bytes : int
        Largest uncompressed chunk, bytes (default 1 MiB).
    flush_interval_s : float
        Longest span of a chunk, seconds of log time and of wall time; bounds
        what a SIGKILL loses.
    compression : {"lz4", "zstd", "none"}
        Chunk compression (default lz4: the fastest; Foxglove reads all three).
    wall_clock : callable
        Monotonic wall clock in seconds (tests replace it).

    Raises
    ------
    EvidenceError
        If the file cannot be created.

    Examples
    --------
    >>> with EvidenceWriter(out / "evidence.mcap", metadata={"seed": 1}) as ev:  # doctest: +SKIP
    ...     plant = ev.add_record_channel("/plant/cycle", ["x1_m", "x2_m", "force_N"])
    ...     ev.write_record(plant, t_ns, (x1, x2, f))
    ...     ev.write_can(t_ns, 0x101, payload, direction="tx", bus="vcan0")
    ...     ev.write_result(result)
    """

    def __init__(self, path: str | Path, *, metadata: Mapping[str, object] | None = None,
                 chunk_size_bytes: int = 1 << 20, flush_interval_s: float = 0.5,
                 compression: str = "lz4",
                 wall_clock: Callable[[], float] = time.monotonic) -> None:
        self.path = Path(path)
        if compression not in _COMPRESSION:
            raise EvidenceError(self.path, "compression",
                                f"{compression!r} is not one of {sorted(_COMPRESSION)}")
        if chunk_size_bytes <= 0 or not flush_interval_s > 0:
            raise EvidenceError(self.path, "chunk_size_bytes/flush_interval_s",
                                "must be positive")
        try:
            self._file = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        except OSError as err:
            raise EvidenceError(self.path, "", f"cannot create: {err.strerror or err}") from err
        self._mcap = McapFile(self._file, _COMPRESSION[compression])
        self._add = self._mcap.add_message
        self._chunk_size = int(chunk_size_bytes)
        self._span_ns = int(flush_interval_s * 1e9)
        self._interval_s = float(flush_interval_s)
        self._wall = wall_clock
        self._deadline = wall_clock() + flush_interval_s
        self._t0 = 0  # log time the open chunk's span is measured from
        self._bytes = 0  # payload + record bytes in the open chunk
        self._count = 0
        self._chunks = 0
        self._cids: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._records: dict[str, RecordChannel] = {}
        self._can_tpl: dict[tuple[str, str, bool, bool], str] = {}
        self._closed = False
        self._result_written = False
        self._stop = False  # closed or failed: the hot path tests one flag
        self._failed: EvidenceError | None = None
        #: Set by :mod:`learig.logs.signals`; called once the current write is done.
        self.on_idle: Callable[[], None] | None = None
        #: True while a write is inside the MCAP library (a signal must wait).
        self.busy = False
        try:
            self._mcap.start(profile=PROFILE,
                             library=f"learig {learig.__version__}; {LIBRARY_IDENTIFIER}")
        except OSError as err:
            raise self._fail(err) from err
        self.add_metadata(METADATA_NAME, software_identity(metadata))

    # ------------------------------------------------------------------ setup
    def add_metadata(self, name: str, data: Mapping[str, object]) -> None:
        """Write a metadata record (outside chunks, flushed at once).

        Parameters
        ----------
        name : str
            Record name, e.g. ``learig``, ``calibration``.
        data : mapping
            Values; non-strings are stored as JSON text.
        """
        text = {str(k): v if isinstance(v, str) else dumps(v).decode() for k, v in data.items()}
        self._guard(lambda: self._mcap.add_metadata(name, text))

    def add_attachment(self, name: str, data: bytes | str | Path, media_type: str | None = None,
                       log_time_ns: int = 0) -> None:
        """Attach a file (sequence, vehicle parameters, calibration, DBC, rig config).

        Parameters
        ----------
        name : str
            Attachment name, e.g. ``sequence.yaml``.
        data : bytes, str or Path
            The content; a ``Path`` is read, a ``str`` is UTF-8 encoded.
        media_type : str, optional
            MIME type; guessed from ``name`` when omitted.
        log_time_ns : int
            Log time of the attachment, ns.
        """
        if isinstance(data, Path):
            try:
                data = data.read_bytes()
            except OSError as err:
                raise EvidenceError(self.path, f"attachment {name}",
                                    f"cannot read {data}: {err.strerror or err}") from err
        elif isinstance(data, str):
            data = data.encode()
        media = media_type or guess_media_type(name)
        now = time.time_ns()
        self._guard(lambda: self._mcap.add_attachment(now, log_time_ns, name, media, bytes(data)))

    def add_channel(self, topic: str, schema: Mapping[str, Any],
                    metadata: Mapping[str, str] | None = None) -> int:
        """Register a JSON channel with its JSON Schema; returns its MCAP channel id.

        Parameters
        ----------
        topic : str
            Topic name, e.g. ``/plant/cycle``.
        schema : mapping
            JSON Schema; its ``title`` names the MCAP schema.
        metadata : mapping of str to str, optional
            Channel metadata (the report reads ``learig.plot``).
        """
        if topic in self._cids:
            raise EvidenceError(self.path, topic, "channel registered twice")
        name = str(schema.get("title", topic))
        sid = self._schemas.get(name)
        if sid is None:
            sid = self._schemas[name] = self._mcap.register_schema(
                name, sch.SCHEMA_ENCODING, json.dumps(schema).encode())
        cid = self._cids[topic] = self._mcap.register_channel(
            topic, sch.MESSAGE_ENCODING, sid, dict(metadata or {}))
        return cid

    def add_record_channel(self, topic: str, fields: Sequence[str] | Mapping[str, str], *,
                           description: str = "", plot: Sequence[str] = ()) -> RecordChannel:
        """Register a flat-record channel: one named value per field, every message.

        Parameters
        ----------
        topic : str
            ``/plant/cycle`` for plant cycles, ``/can/signals/<message>`` for
            decoded signals.
        fields : sequence of str, or mapping of str to str
            Field names (all numbers), or name -> type (``number``, ``integer``,
            ``boolean``, ``string``). Put units in the names (``force_N``).
        description : str
            Shown by viewers.
        plot : sequence of str
            Fields the report plots as time series (default: the first few).

        Returns
        -------
        RecordChannel
            The handle for :meth:`write_record`.
        """
        types = dict(fields) if isinstance(fields, Mapping) else dict.fromkeys(fields, "number")
        try:
            schema = sch.record_schema(topic, types, description)
        except ValueError as err:
            raise EvidenceError(self.path, topic, str(err)) from err
        unknown = [p for p in plot if p not in types]
        if unknown:
            raise EvidenceError(self.path, topic, f"plot fields {unknown} are not fields")
        meta = {"learig.fields": ",".join(types)}
        if plot:
            meta["learig.plot"] = ",".join(plot)
        ch = RecordChannel(topic, self.add_channel(topic, schema, meta), tuple(types))
        self._records[topic] = ch
        return ch

    def record_channel(self, topic: str) -> RecordChannel:
        """The handle of a registered flat-record channel."""
        try:
            return self._records[topic]
        except KeyError:
            raise EvidenceError(self.path, topic, "no such record channel") from None

    def _cid(self, topic: str) -> int:
        cid = self._cids.get(topic)
        if cid is None:
            schema = sch.STANDARD_TOPICS.get(topic)
            if schema is None:
                raise EvidenceError(self.path, topic, "channel not registered "
                                    "(add_channel or add_record_channel first)")
            cid = self.add_channel(topic, schema)
        return cid

    # --------------------------------------------------------------- hot path
    def _put(self, cid: int, t_ns: int, data: bytes) -> None:
        if self._stop:
            raise self._failed or EvidenceError(self.path, "", "write after close")
        self.busy = True
        try:
            self._add(cid, t_ns, data)
        except OSError as err:
            self.busy = False
            raise self._fail(err) from err
        self._count += 1
        self._bytes += len(data) + _MSG_OVERHEAD
        if (self._bytes >= self._chunk_size or t_ns - self._t0 >= self._span_ns
                or self._wall() >= self._deadline):
            self._flush_chunk(t_ns)
        self.busy = False
        if self.on_idle is not None:
            self.on_idle()

    def _flush_chunk(self, t_ns: int) -> None:
        try:
            if self._mcap.close_chunk():
                self._chunks += 1
            self._file.flush()  # to the OS: what a SIGKILL cannot take back
        except OSError as err:
            self.busy = False
            raise self._fail(err) from err
        self._bytes = 0
        self._t0 = t_ns
        self._deadline = self._wall() + self._interval_s

    def write(self, topic: str, log_time_ns: int, obj: Mapping[str, Any]) -> None:
        """Write one JSON message.

        Parameters
        ----------
        topic : str
            A registered or standard topic (see :mod:`learig.logs.schemas`).
        log_time_ns : int
            Log time, ns on the run clock.
        obj : mapping
            The message; it should match the channel's schema.
        """
        self._put(self._cid(topic), int(log_time_ns), dumps(obj))

    def write_record(self, channel: RecordChannel | str, log_time_ns: int,
                     values: Sequence[Any]) -> None:
        """Fast path: one flat record, ``values`` in the channel's field order.

        Parameters
        ----------
        channel : RecordChannel or str
            The handle from :meth:`add_record_channel` (or its topic).
        log_time_ns : int
            Log time, ns.
        values : sequence
            One value per field (a NumPy array is fine); NaN becomes null.
        """
        ch = channel if isinstance(channel, RecordChannel) else self.record_channel(channel)
        if hasattr(values, "tolist"):
            values = values.tolist()
        if len(values) != len(ch.fields):
            raise EvidenceError(self.path, ch.topic,
                                f"{len(values)} values for {len(ch.fields)} fields")
        self._put(ch.channel_id, log_time_ns, dumps(dict(zip(ch.fields, values, strict=True))))

    def write_can(self, log_time_ns: int, can_id: int, data: bytes | bytearray, *,
                  direction: str = "rx", bus: str = "can0", is_fd: bool = False,
                  is_extended: bool = False, dlc: int | None = None) -> None:
        """Fast path: one raw CAN frame on ``/can/frames``.

        Parameters
        ----------
        log_time_ns : int
            Log time of the frame, ns.
        can_id : int
            Arbitration id.
        data : bytes
            Payload (0 to 64 bytes).
        direction : {"rx", "tx"}
            As seen by the plant side.
        bus : str
            Bus/channel name.
        is_fd, is_extended : bool
            CAN FD frame; 29-bit id.
        dlc : int, optional
            Data length in bytes (default ``len(data)``).
        """
        key = (direction, bus, is_fd, is_extended)
        tpl = self._can_tpl.get(key)
        if tpl is None:
            tpl = self._can_template(key)
        n = len(data) if dlc is None else dlc
        self._put(self._cids.get(sch.TOPIC_CAN) or self._cid(sch.TOPIC_CAN), log_time_ns,
                  (tpl % (log_time_ns * 1e-9, can_id, n, data.hex())).encode())

    def _can_template(self, key: tuple[str, str, bool, bool]) -> str:
        direction, bus, is_fd, is_extended = key
        if direction not in ("rx", "tx"):
            raise EvidenceError(self.path, "/can/frames.direction",
                                f"{direction!r} is not 'rx' or 'tx'")
        # Pre-encoded constant part; bus is JSON-escaped once, not per frame.
        tail = (f',"is_fd":{json.dumps(bool(is_fd))},"is_extended":{json.dumps(bool(is_extended))}'
                f',"direction":"{direction}","bus":{json.dumps(str(bus))}}}')
        tpl = '{"t_s":%.9f,"id":%d,"dlc":%d,"data":"%s"' + tail.replace("%", "%%")
        self._can_tpl[key] = tpl
        return tpl

    def write_can_message(self, log_time_ns: int, msg: Any, *, direction: str = "rx",
                          bus: str | None = None) -> None:
        """One python-can ``Message`` (duck-typed) on ``/can/frames``.

        Parameters
        ----------
        log_time_ns : int
            Log time, ns.
        msg : can.Message
            Anything with ``arbitration_id``, ``data``, ``dlc``, ``is_fd``,
            ``is_extended_id`` and ``channel``.
        direction : {"rx", "tx"}
            As seen by the plant side.
        bus : str, optional
            Bus name (default ``msg.channel`` or ``can``).
        """
        self.write_can(log_time_ns, msg.arbitration_id, bytes(msg.data), direction=direction,
                       bus=bus or str(getattr(msg, "channel", None) or "can"),
                       is_fd=bool(msg.is_fd), is_extended=bool(msg.is_extended_id),
                       dlc=len(msg.data))

    # ---------------------------------------------------------- typed records
    def write_drive_status(self, log_time_ns: int, corner: str, state: str,
                           fault: str | None = None, **values: float) -> None:
        """One drive status on ``/drive/status``.

        Parameters
        ----------
        log_time_ns : int
            Log time, ns.
        corner : str
            ``FL``, ``FR``, ``RL`` or ``RR``.
        state : str
            Drive state, e.g. ``ENABLED``, ``SAFE``, ``FAULT``.
        fault : str or None
            Active fault.
        **values : float
            ``force_N``, ``current_A``, ``temperature_C``, ``dc_link_V``, ``derate``
            and other numeric fields (units in the names).
        """
        self.write(sch.TOPIC_DRIVE, log_time_ns, {"t_s": log_time_ns * 1e-9, "corner": corner,
                                                "state": state, "fault": fault, **values})

    def write_event(self, log_time_ns: int, kind: str, step: str = "", message: str = "",
                    **data: Any) -> None:
        """One sequence event on ``/sequence/events``.

        Parameters
        ----------
        log_time_ns : int
            Log time, ns.
        kind : str
            ``step_start``, ``step_end``, ``fault_injected``, ``fault_cleared``,
            ``mode``, ``note``...
        step : str
            The step it belongs to.
        message : str
            Human-readable text.
        **data
            Event details (fault target, duration...).
        """
        self.write(sch.TOPIC_EVENTS, log_time_ns, {"t_s": log_time_ns * 1e-9, "kind": kind,
                                                 "step": step, "message": message, "data": data})

    def write_measurement(self, log_time_ns: int, measurement: Measurement) -> None:
        """One judged measurement on ``/run/measurements``."""
        m = measurement if measurement.outcome is not None else measurement.judged()
        self.write(sch.TOPIC_MEASUREMENTS, log_time_ns, m.as_dict())

    def write_verdict(self, log_time_ns: int, scope: str, name: str, verdict: str) -> None:
        """A step outcome (``scope="step"``) or the run verdict on ``/run/verdicts``."""
        self.write(sch.TOPIC_VERDICTS, log_time_ns, {"t_s": log_time_ns * 1e-9, "scope": scope,
                                                   "name": name, "verdict": str(verdict)})

    def write_step(self, log_time_ns: int, step: StepResult) -> None:
        """A finished step: its measurements, then its outcome on ``/run/verdicts``."""
        for m in step.measurements:
            self.write_measurement(log_time_ns, m)
        self.write_verdict(log_time_ns, "step", step.name, step.outcome)

    def write_timing(self, log_time_ns: int, name: str, unit: str, bin_edges: Sequence[float],
                     counts: Sequence[int], **stats: float | int | None) -> None:
        """A rig timing histogram snapshot on ``/rig/timing``.

        Parameters
        ----------
        log_time_ns : int
            Log time, ns.
        name : str
            ``wake_latency``, ``compute``...
        unit : str
            Unit of the bin edges, e.g. ``us``.
        bin_edges : sequence of float
            ``len(counts) + 1`` edges.
        counts : sequence of int
            Samples per bin.
        **stats
            ``count``, ``min``, ``max``, ``mean``, ``p99``, ``budget``, ``overruns``.
        """
        if len(bin_edges) != len(counts) + 1:
            raise EvidenceError(self.path, f"/rig/timing {name}",
                                f"{len(bin_edges)} edges for {len(counts)} bins")
        self.write(sch.TOPIC_TIMING, log_time_ns, {
            "t_s": log_time_ns * 1e-9, "name": name, "unit": unit,
            "bin_edges": list(bin_edges), "counts": [int(c) for c in counts], **stats})

    def write_result(self, result: RunResult, log_time_ns: int | None = None) -> None:
        """The run result on ``/run/result`` and its verdict on ``/run/verdicts``; flushed.

        Parameters
        ----------
        result : RunResult
            The one result record (``learig report`` re-judges it).
        log_time_ns : int, optional
            Log time, ns (default: the end of the run, ``duration_s``).
        """
        t = int(result.duration_s * 1e9) if log_time_ns is None else int(log_time_ns)
        self.write(sch.TOPIC_RESULT, t, result.as_dict())
        self._result_written = True
        self.write_verdict(t, "run", result.sequence, result.verdict)
        self.flush()

    # ---------------------------------------------------------------- closing
    def flush(self) -> None:
        """Close the open chunk and hand everything to the operating system."""
        if not self._closed:
            self.busy = True
            self._flush_chunk(self._t0)
            self.busy = False

    def poll(self) -> None:
        """Flush if the wall-clock interval has passed; for idle loops that write nothing."""
        if not self._closed and not self.busy and self._wall() >= self._deadline:
            self.flush()

    def close(self) -> None:
        """Write the summary and footer and close the file (idempotent).

        Raises
        ------
        EvidenceError
            If the file cannot be finished (disk full...).
        """
        if self._closed:
            return
        self._closed = self._stop = True
        try:
            if self._failed is None:
                self._mcap.finish()
                self._file.flush()
        except OSError as err:
            raise self._fail(err) from err
        finally:
            with contextlib.suppress(OSError):
                self._file.close()

    def _fail(self, err: OSError) -> EvidenceError:
        self._failed = EvidenceError(self.path, "", f"write failed: {err.strerror or err}")
        self._stop = True
        return self._failed

    def _guard(self, fn: Callable[[], None]) -> None:
        if self._stop:
            raise self._failed or EvidenceError(self.path, "", "write after close")
        self.busy = True
        try:
            fn()
            self._file.flush()
        except OSError as err:
            raise self._fail(err) from err
        finally:
            self.busy = False
        if self.on_idle is not None:
            self.on_idle()

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has run."""
        return self._closed

    @property
    def messages_written(self) -> int:
        """Messages written so far."""
        return self._count

    @property
    def chunks_written(self) -> int:
        """Chunks closed so far."""
        return self._chunks

    def __enter__(self) -> EvidenceWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is not None and not self._stop and not self._result_written:
            # Say why the run ended without a result; the file stays INCOMPLETE-judged.
            with contextlib.suppress(EvidenceError):
                self.write_event(self._t0, "aborted", message=f"{exc_type.__name__}: {exc}")
        self.close()


def guess_media_type(name: str) -> str:
    """MIME type for an attachment name (YAML, DBC, JSON, CSV...)."""
    suffix = Path(name).suffix.lower()
    known = {".yaml": "application/yaml", ".yml": "application/yaml", ".dbc": "text/plain",
             ".json": "application/json", ".csv": "text/csv", ".toml": "application/toml"}
    return known.get(suffix) or mimetypes.guess_type(name)[0] or "application/octet-stream"
