"""MCAP file assembly with a fast message path, on the ``mcap`` package's records.

The ``mcap`` package's ``Writer`` builds one Python record object per message
(about 4 µs each); evidence needs well over 100k messages/s next to the plant.
:class:`McapFile` packs each message with one ``struct`` call into the open
chunk and leaves every other record (header, schemas, channels, chunks,
metadata, attachments, summary, footer) to ``mcap.records``. Schemas and
channels are written outside chunks as soon as they are registered, so a
truncated file always declares what its surviving chunks hold. The output is
standard MCAP with chunk and message indexes, statistics and summary offsets
(the ``mcap`` readers read it; the tests check that).
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable, Mapping
from typing import IO

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = b"\x89MCAP0\r\n"
#: A Message record's head: opcode, record length, channel, sequence, log and publish time.
_MSG = struct.Struct("<BQHIQQ")
_MSG_FIXED = 2 + 4 + 8 + 8
_COMPRESSORS = ("lz4", "zstd", "")


def _compressor(name: str) -> Callable[[bytes], bytes]:
    if name == "lz4":
        import lz4.frame

        return lz4.frame.compress
    if name == "zstd":
        import zstandard

        return zstandard.ZstdCompressor(level=1).compress
    return bytes


class McapFile:
    """Writes an MCAP stream: records via ``mcap.records``, messages via one ``struct`` pack.

    Parameters
    ----------
    stream : binary file
        Where the bytes go (not closed here).
    compression : {"lz4", "zstd", ""}
        Chunk compression.
    """

    def __init__(self, stream: IO[bytes], compression: str = "lz4") -> None:
        if compression not in _COMPRESSORS:
            raise ValueError(f"compression {compression!r} is not one of {_COMPRESSORS}")
        self._out = stream
        self._compression = compression
        self._compress = _compressor(compression)
        self._buf = bytearray()
        self._index: dict[int, list[tuple[int, int]]] = {}
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = {}
        self._t_min: int | None = None
        self._t_max = 0
        self._messages = 0
        self._pos = 0  # bytes written so far (offsets for the indexes)

    # --------------------------------------------------------------- records
    def _emit(self, data: bytes | bytearray) -> None:
        self._out.write(data)
        self._pos += len(data)

    def _record(self, rec: object) -> int:
        b = RecordBuilder()
        rec.write(b)  # type: ignore[attr-defined]
        data = b.end()
        at = self._pos
        self._emit(data)
        return at

    def start(self, profile: str, library: str) -> None:
        """Write the magic and the header."""
        self._emit(MAGIC)
        self._record(Header(profile=profile, library=library))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Write a Schema record; returns its id (1, 2, ...)."""
        sc = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(sc)
        self._record(sc)
        return sc.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: Mapping[str, str] | None = None) -> int:
        """Write a Channel record; returns its id (1, 2, ...)."""
        ch = Channel(id=len(self._channels) + 1, topic=topic, message_encoding=message_encoding,
                     schema_id=schema_id, metadata=dict(metadata or {}))
        self._channels.append(ch)
        self._counts[ch.id] = 0
        self._record(ch)
        return ch.id

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write a Metadata record (outside chunks)."""
        at = self._record(Metadata(name=name, metadata=dict(data)))
        self._metadata_indexes.append(MetadataIndex(offset=at, length=self._pos - at, name=name))

    def add_attachment(self, create_time: int, log_time: int, name: str, media_type: str,
                       data: bytes) -> None:
        """Write an Attachment record (outside chunks)."""
        at = self._record(Attachment(create_time=create_time, log_time=log_time, name=name,
                                     media_type=media_type, data=data))
        self._attachment_indexes.append(AttachmentIndex(
            offset=at, length=self._pos - at, log_time=log_time, create_time=create_time,
            data_size=len(data), name=name, media_type=media_type))

    # -------------------------------------------------------------- messages
    def add_message(self, channel_id: int, log_time: int, data: bytes) -> None:
        """Append one message to the open chunk (publish time = log time)."""
        buf = self._buf
        at = len(buf)
        buf += _MSG.pack(5, _MSG_FIXED + len(data), channel_id, 0, log_time, log_time)
        buf += data
        idx = self._index.get(channel_id)
        if idx is None:
            idx = self._index[channel_id] = []
        idx.append((log_time, at))

    @property
    def chunk_bytes(self) -> int:
        """Uncompressed bytes in the open chunk."""
        return len(self._buf)

    def close_chunk(self) -> bool:
        """Compress and write the open chunk and its message indexes; False if it was empty."""
        if not self._buf:
            return False
        raw = bytes(self._buf)
        self._buf = bytearray()
        index, self._index = self._index, {}
        t0 = min(min(v)[0] for v in index.values())
        t1 = max(max(v)[0] for v in index.values())
        n = 0
        for cid, lst in index.items():
            self._counts[cid] += len(lst)
            n += len(lst)
        self._messages += n
        self._t_min = t0 if self._t_min is None else min(self._t_min, t0)
        self._t_max = max(self._t_max, t1)
        packed = self._compress(raw)
        chunk = Chunk(compression=self._compression, data=packed, message_start_time=t0,
                      message_end_time=t1, uncompressed_crc=zlib.crc32(raw),
                      uncompressed_size=len(raw))
        at = self._record(chunk)
        chunk_len = self._pos - at
        offsets: dict[int, int] = {}
        parts = []
        mi_at = self._pos
        for cid, lst in index.items():
            flat = [x for pair in lst for x in pair]
            body = struct.pack(f"<HI{len(flat)}Q", cid, 16 * len(lst), *flat)
            offsets[cid] = mi_at + sum(len(p) for p in parts)
            parts.append(struct.pack("<BQ", Opcode.MESSAGE_INDEX, len(body)) + body)
        blob = b"".join(parts)
        self._emit(blob)
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=t0, message_end_time=t1, chunk_start_offset=at,
            chunk_length=chunk_len, message_index_offsets=offsets,
            message_index_length=len(blob), compression=self._compression,
            compressed_size=len(packed), uncompressed_size=len(raw)))
        return True

    # ----------------------------------------------------------------- close
    def finish(self) -> None:
        """Close the open chunk, then write the data end, summary, footer and magic."""
        self.close_chunk()
        self._record(DataEnd(data_section_crc=0))
        summary_start = self._pos
        b = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, records: list) -> None:
            if not records:
                return
            start = b.count
            for r in records:
                r.write(b)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                         group_length=b.count - start))

        group(Opcode.SCHEMA, self._schemas)
        group(Opcode.CHANNEL, self._channels)
        group(Opcode.STATISTICS, [Statistics(
            message_count=self._messages, schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=len(self._attachment_indexes),
            metadata_count=len(self._metadata_indexes), chunk_count=len(self._chunk_indexes),
            message_start_time=self._t_min or 0, message_end_time=self._t_max,
            channel_message_counts=dict(self._counts))])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, self._attachment_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + b.count
        for o in offsets:
            o.write(b)
        summary = b.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start,
                                     summary_offset_start), crc)
        self._emit(summary)
        self._record(Footer(summary_start=summary_start,
                            summary_offset_start=summary_offset_start, summary_crc=crc))
        self._emit(MAGIC)
