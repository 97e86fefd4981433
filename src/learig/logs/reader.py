"""EvidenceReader: reads an evidence file back, complete or truncated.

The file is read front to back as a stream (the summary and footer are not
needed): a run killed with SIGKILL leaves a file that ends inside a chunk or
before its footer, and everything up to the last complete chunk is read back
with :attr:`EvidenceReader.complete` False. A file that is not MCAP, or whose
complete records are corrupt (bad CRC, undecodable chunk, malformed JSON),
raises :class:`~learig.errors.EvidenceError` naming the file and the reason.
"""

from __future__ import annotations

import hashlib
import json
import struct
import zlib
from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, Footer, Metadata, Schema

from learig.errors import EvidenceError
from learig.logs import schemas as sch
from learig.logs.results import Measurement, RunResult, StepResult, Verdict

try:
    import orjson

    _loads = orjson.loads
except ImportError:  # pragma: no cover
    _loads = json.loads

try:
    import lz4.frame as _lz4
except ImportError:  # pragma: no cover
    _lz4 = None
try:
    import zstandard as _zstd
except ImportError:  # pragma: no cover
    _zstd = None

MAGIC = b"\x89MCAP0\r\n"
_HDR = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")
_VALID_OPCODES = {int(o) for o in Opcode}


@dataclass(frozen=True)
class AttachmentData:
    """One attachment of the evidence file.

    Attributes
    ----------
    name : str
        Attachment name.
    media_type : str
        MIME type.
    data : bytes
        Content.
    log_time_ns : int
        Log time, ns.
    """

    name: str
    media_type: str
    data: bytes
    log_time_ns: int = 0

    @property
    def text(self) -> str:
        """The content as UTF-8 text (undecodable bytes replaced)."""
        return self.data.decode("utf-8", errors="replace")


@dataclass
class ChannelInfo:
    """One channel: topic, schema and what was read of it.

    Attributes
    ----------
    topic : str
        Topic name.
    schema_name : str
        MCAP schema name (the JSON Schema's title).
    schema : dict
        The JSON Schema.
    metadata : dict of str to str
        Channel metadata (``learig.plot``, ``learig.fields``).
    message_count : int
        Messages read.
    """

    topic: str
    schema_name: str
    schema: dict[str, Any]
    metadata: dict[str, str] = field(default_factory=dict)
    message_count: int = 0

    @property
    def fields(self) -> list[str]:
        """Field names of a flat-record channel (``[]`` for others)."""
        text = self.metadata.get("learig.fields", "")
        return text.split(",") if text else []


class EvidenceReader:
    """Reads one evidence file into memory.

    Parameters
    ----------
    path : str or Path
        The MCAP evidence file.

    Raises
    ------
    EvidenceError
        If the file cannot be read, is not MCAP, or is corrupt.

    Examples
    --------
    >>> ev = EvidenceReader("run/evidence.mcap")  # doctest: +SKIP
    >>> ev.complete, ev.verdict, ev.topics()  # doctest: +SKIP
    >>> t_s, force = ev.series("/plant/cycle", "force_N")  # doctest: +SKIP
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            blob = self.path.read_bytes()
        except OSError as err:
            raise EvidenceError(self.path, "", f"cannot read: {err.strerror or err}") from err
        self.sha256: str = hashlib.sha256(blob).hexdigest()
        self.size_bytes: int = len(blob)
        #: False when the file has no footer (killed, or not closed).
        self.complete: bool = False
        #: Why the file is incomplete (None when complete).
        self.incomplete_reason: str | None = None
        self.profile: str = ""
        self.library: str = ""
        #: Metadata records: name -> string map.
        self.metadata: dict[str, dict[str, str]] = {}
        #: Attachments by name.
        self.attachments: dict[str, AttachmentData] = {}
        #: Channels by topic.
        self.channels: dict[str, ChannelInfo] = {}
        self.chunks: int = 0
        self._raw: dict[str, list[tuple[int, bytes]]] = defaultdict(list)
        self._decoded: dict[str, list[tuple[int, dict[str, Any]]]] = {}
        self._scan(blob)

    # ------------------------------------------------------------- scanning
    def _error(self, where: str, reason: str) -> EvidenceError:
        return EvidenceError(self.path, where, reason)

    def _scan(self, blob: bytes) -> None:
        if len(blob) < len(MAGIC) or blob[:8] != MAGIC:
            what = "empty" if not blob else f"starts with {blob[:8]!r}"
            raise self._error("", f"not an MCAP file (no MCAP magic; {what})")
        schemas: dict[int, Schema] = {}
        by_id: dict[int, ChannelInfo] = {}
        pos, end = 8, len(blob)
        data_ended = False
        while True:
            if pos == end:
                self.incomplete_reason = "no footer: the file was not closed (truncated)"
                return
            if end - pos < _HDR.size:
                self.incomplete_reason = f"truncated in a record header at byte {pos}"
                return
            opcode, length = _HDR.unpack_from(blob, pos)
            body_at = pos + _HDR.size
            if opcode not in _VALID_OPCODES and opcode < 0x80:
                raise self._error(f"byte {pos}", f"corrupt: unknown record opcode {opcode:#04x}")
            if body_at + length > end:
                name = Opcode(opcode).name if opcode in _VALID_OPCODES else hex(opcode)
                self.incomplete_reason = (f"truncated in a {name} record at byte {pos} "
                                          f"({end - body_at} of {length} bytes present)")
                return
            body = blob[body_at:body_at + length]
            pos = body_at + length
            try:
                if opcode == Opcode.FOOTER:
                    Footer.read(ReadDataStream(BytesIO(body)))
                    if blob[pos:pos + 8] != MAGIC:
                        self.incomplete_reason = "truncated in the closing magic"
                        return
                    self.complete = True
                    return
                if data_ended:
                    continue  # summary section: everything is already read
                if opcode == Opcode.CHUNK:
                    self._chunk(Chunk.read(ReadDataStream(BytesIO(body))), body_at - 9,
                                schemas, by_id)
                    self.chunks += 1
                elif opcode == Opcode.HEADER:
                    s = ReadDataStream(BytesIO(body))
                    self.profile = s.read_prefixed_string()
                    self.library = s.read_prefixed_string()
                elif opcode == Opcode.DATA_END:
                    data_ended = True
                else:
                    self._record(opcode, body, schemas, by_id)
            except EvidenceError:
                raise
            except Exception as err:  # struct, UTF-8, decompression errors: corrupt
                raise self._error(f"byte {body_at - 9}",
                                  f"corrupt {_opname(opcode)} record: {err!r}") from err

    def _record(self, opcode: int, body: bytes, schemas: dict[int, Schema],
                by_id: dict[int, ChannelInfo]) -> None:
        s = ReadDataStream(BytesIO(body))
        if opcode == Opcode.SCHEMA:
            sc = Schema.read(s)
            schemas[sc.id] = sc
        elif opcode == Opcode.CHANNEL:
            self._channel(Channel.read(s), schemas, by_id)
        elif opcode == Opcode.MESSAGE:
            cid, _seq, t, _pub = _MSG.unpack_from(body, 0)
            self._message(cid, t, body[_MSG.size:], by_id)
        elif opcode == Opcode.METADATA:
            md = Metadata.read(s)
            self.metadata[md.name] = dict(md.metadata)
        elif opcode == Opcode.ATTACHMENT:
            a = Attachment.read(s)
            crc = struct.unpack_from("<I", body, len(body) - 4)[0]
            if crc and zlib.crc32(body[:-4]) != crc:
                raise self._error(f"attachment {a.name}", "corrupt: CRC mismatch")
            self.attachments[a.name] = AttachmentData(a.name, a.media_type, bytes(a.data),
                                                      a.log_time)
        # Indexes, statistics and unknown (user) records carry nothing we need.

    def _channel(self, ch: Channel, schemas: dict[int, Schema],
                 by_id: dict[int, ChannelInfo]) -> None:
        sc = schemas.get(ch.schema_id)
        schema: dict[str, Any] = {}
        if sc is not None and sc.data:
            try:
                schema = json.loads(sc.data)
            except ValueError as err:
                raise self._error(f"schema {sc.name}", f"corrupt JSON schema: {err}") from err
        info = ChannelInfo(ch.topic, sc.name if sc else "", schema, dict(ch.metadata))
        by_id[ch.id] = info
        self.channels[ch.topic] = info

    def _message(self, cid: int, t: int, data: bytes, by_id: dict[int, ChannelInfo]) -> None:
        info = by_id.get(cid)
        if info is None:
            raise self._error(f"channel {cid}", "corrupt: message on an unknown channel")
        info.message_count += 1
        self._raw[info.topic].append((t, data))

    def _chunk(self, chunk: Chunk, offset: int, schemas: dict[int, Schema],
               by_id: dict[int, ChannelInfo]) -> None:
        if chunk.compression == "lz4":
            if _lz4 is None:
                raise self._error(f"chunk at byte {offset}", "needs the lz4 package")
            data = _lz4.decompress(chunk.data)
        elif chunk.compression == "zstd":
            if _zstd is None:
                raise self._error(f"chunk at byte {offset}", "needs the zstandard package")
            data = _zstd.decompress(chunk.data, max_output_size=chunk.uncompressed_size)
        elif chunk.compression == "":
            data = chunk.data
        else:
            raise self._error(f"chunk at byte {offset}",
                              f"unknown compression {chunk.compression!r}")
        if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
            raise self._error(f"chunk at byte {offset}", "corrupt: CRC mismatch")
        pos, end = 0, len(data)
        unpack_hdr, unpack_msg, msg_size = _HDR.unpack_from, _MSG.unpack_from, _MSG.size
        raw = self._raw
        while pos < end:
            opcode, length = unpack_hdr(data, pos)
            body_at = pos + 9
            pos = body_at + length
            if pos > end:
                raise self._error(f"chunk at byte {offset}", "corrupt: record overruns chunk")
            if opcode == Opcode.MESSAGE:
                cid, _seq, t, _pub = unpack_msg(data, body_at)
                info = by_id.get(cid)
                if info is None:
                    raise self._error(f"chunk at byte {offset}",
                                      f"corrupt: message on unknown channel {cid}")
                info.message_count += 1
                raw[info.topic].append((t, data[body_at + msg_size:pos]))
            elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
                self._record(opcode, data[body_at:pos], schemas, by_id)

    # --------------------------------------------------------------- access
    def topics(self) -> list[str]:
        """Topics of the file, in registration order."""
        return list(self.channels)

    def count(self, topic: str) -> int:
        """Messages read on ``topic`` (0 if absent)."""
        return len(self._raw.get(topic, ()))

    def messages(self, topic: str) -> list[tuple[int, dict[str, Any]]]:
        """Decoded messages of ``topic`` as ``(log_time_ns, object)`` (``[]`` if absent).

        Raises
        ------
        EvidenceError
            If a message is not valid JSON.
        """
        out = self._decoded.get(topic)
        if out is None:
            out = []
            for t, data in self._raw.get(topic, ()):
                try:
                    out.append((t, _loads(data)))
                except ValueError as err:
                    raise self._error(topic, f"message at log time {t} ns is not JSON: "
                                      f"{err}") from err
            self._decoded[topic] = out
        return out

    def iter_messages(self) -> Iterator[tuple[str, int, dict[str, Any]]]:
        """Every decoded message as ``(topic, log_time_ns, object)``, topic by topic."""
        for topic in self.channels:
            for t, obj in self.messages(topic):
                yield topic, t, obj

    def series(self, topic: str, name: str) -> tuple[Any, Any]:
        """Log time (s) and values of one numeric field, as NumPy arrays.

        Parameters
        ----------
        topic : str
            Channel topic.
        name : str
            Field name; missing or null values become NaN.
        """
        import numpy as np

        msgs = self.messages(topic)
        t = np.fromiter((m[0] for m in msgs), dtype=float, count=len(msgs)) * 1e-9
        vals = []
        for _, obj in msgs:
            v = obj.get(name)
            vals.append(float(v) if isinstance(v, int | float) else np.nan)
        return t, np.asarray(vals, dtype=float)

    @property
    def last_log_time_ns(self) -> int | None:
        """Latest log time of any message read (None for no messages)."""
        ends = [msgs[-1][0] for msgs in self._raw.values() if msgs]
        return max(ends) if ends else None

    @property
    def identity(self) -> dict[str, str]:
        """The ``learig`` metadata record (software identity and run facts)."""
        return dict(self.metadata.get("learig", {}))

    @property
    def recorded_result(self) -> RunResult | None:
        """The :class:`RunResult` the run wrote (the last one), re-judged; None if absent."""
        msgs = self.messages(sch.TOPIC_RESULT)
        if not msgs:
            return None
        return RunResult.from_dict(msgs[-1][1], source=str(self.path))

    @property
    def recorded_verdict(self) -> str | None:
        """The verdict string the run itself stored with its result (None if absent)."""
        msgs = self.messages(sch.TOPIC_RESULT)
        return str(msgs[-1][1].get("verdict")) if msgs else None

    def run_result(self) -> RunResult:
        """The run result: the recorded one, or one rebuilt from the measurements read.

        A file without a result (killed before the end) gives a result with
        ``finished=False`` holding the measurements that made it to disk.
        """
        result = self.recorded_result
        if result is not None:
            return result
        steps: dict[str, list[Measurement]] = {}
        for _, obj in self.messages(sch.TOPIC_MEASUREMENTS):
            try:
                m = Measurement.from_dict(obj)
            except (KeyError, TypeError, ValueError) as err:
                raise self._error(sch.TOPIC_MEASUREMENTS,
                                  f"malformed measurement: {err!r}") from err
            steps.setdefault(m.step, []).append(m)
        return RunResult(sequence=self.identity.get("sequence", self.path.stem),
                         steps=tuple(StepResult(n, measurements=tuple(ms))
                                     for n, ms in steps.items()),
                         rig_health=None, finished=False,
                         duration_s=(self.last_log_time_ns or 0) * 1e-9,
                         info={"note": "no run result in the evidence"})

    @property
    def verdict(self) -> Verdict:
        """The verdict from this file alone: INCOMPLETE if truncated or without a result."""
        return self.run_result().verdict_for(self.complete)


def _opname(opcode: int) -> str:
    return Opcode(opcode).name if opcode in _VALID_OPCODES else f"opcode {opcode:#04x}"
