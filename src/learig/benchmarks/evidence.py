"""Evidence figures: MCAP writing and reading speed with a plant-loop message mix."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from learig.benchmarks import Figure, median
from learig.logs.reader import EvidenceReader
from learig.logs.writer import EvidenceWriter

#: Plant cycles per repeat; each cycle writes 1 plant record, 8 CAN frames, 1 signal record.
CYCLES = 20_000


def write_mix(path: Path, cycles: int = CYCLES) -> tuple[int, float]:
    """Write ``cycles`` 1 kHz cycles of the typical mix; returns (messages, seconds).

    The mix per cycle: one 24-field plant record, the four corners' force
    demand and status frames (CAN FD, 8 frames) and one decoded-signal record.
    The time includes closing (summary and footer).
    """
    fields = [f"s{i}_si" for i in range(24)]
    values = [0.001 * i for i in range(24)]
    payload = bytes(range(16))
    t0 = time.perf_counter()
    with EvidenceWriter(path, metadata={"benchmark": "evidence"}) as ev:
        plant = ev.add_record_channel("/plant/cycle", fields)
        sig = ev.add_record_channel("/can/signals/LEA_Status_FL",
                                    ["force_N", "current_A", "temperature_C", "alive", "crc"])
        for k in range(cycles):
            t = k * 1_000_000
            ev.write_record(plant, t, values)
            for c in range(8):
                ev.write_can(t, 0x100 + c, payload, direction="tx" if c < 4 else "rx",
                             bus="vcan0", is_fd=True)
            ev.write_record(sig, t, (100.0, 2.5, 40.0, k & 15, 0))
        n = ev.messages_written
    return n, time.perf_counter() - t0


def run(repeat: int = 3) -> list[Figure]:
    """``evidence_write_msgs_per_s`` (target 100k) and ``evidence_read_msgs_per_s``."""
    writes, reads = [], []
    with tempfile.TemporaryDirectory(prefix="learig-bench-") as tmp:
        path = Path(tmp) / "bench.mcap"
        for _ in range(max(1, repeat)):
            n, dt = write_mix(path)
            writes.append(n / dt)
            t0 = time.perf_counter()
            ev = EvidenceReader(path)
            m = sum(len(ev.messages(t)) for t in ev.topics())
            reads.append(m / (time.perf_counter() - t0))
    return [
        Figure("evidence_write_msgs_per_s", median(writes), "msg/s", target=100_000.0,
               better="higher", max=max(writes)),
        Figure("evidence_read_msgs_per_s", median(reads), "msg/s", better="higher",
               max=max(reads)),
    ]
