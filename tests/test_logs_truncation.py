"""Crash safety: truncated files read back to the last chunk; signals finalize the file."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import xml.etree.ElementTree as ET
from collections import Counter

import pytest
from mcap.data_stream import ReadDataStream
from mcap.reader import breakup_chunk, make_reader
from mcap.records import Chunk, Message

from learig.errors import EvidenceError
from learig.logs.example import write_example
from learig.logs.reader import EvidenceReader
from learig.logs.report import write_reports
from learig.logs.results import Verdict
from learig.logs.signals import finalize_on_signals
from learig.logs.writer import EvidenceWriter

from .polling import wait

#: The writer's flush interval in the tests below, s of log time: a chunk is closed once it
#: spans this much, so a SIGKILL takes at most the open chunk's records, under this span.
FLUSH_S = 0.5


def _chunks(blob: bytes) -> list[tuple[int, Counter[str]]]:
    """Each chunk of a complete MCAP file as (the byte its record ends at, messages in it per
    topic), read with the ``mcap`` library from the file's own chunk index."""
    summary = make_reader(io.BytesIO(blob)).get_summary()
    assert summary is not None
    topic = {cid: ch.topic for cid, ch in summary.channels.items()}
    out = []
    for ci in summary.chunk_indexes:
        end = ci.chunk_start_offset + ci.chunk_length
        body = blob[ci.chunk_start_offset + 9:end]  # past the opcode and the length
        chunk = Chunk.read(ReadDataStream(io.BytesIO(body)))
        out.append((end, Counter(topic[r.channel_id] for r in breakup_chunk(chunk)
                                 if isinstance(r, Message))))
    return out


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    path = tmp_path_factory.mktemp("trunc") / "full.mcap"
    write_example(path, step_s=1.0, flush_interval_s=0.2)
    whole = EvidenceReader(path)
    chunks = _chunks(path.read_bytes())
    # every message of the file is in a chunk, and there are chunks to cut between
    assert sum((c for _, c in chunks), Counter()) == {t: whole.count(t) for t in whole.topics()}
    assert len(chunks) >= 8
    return path, whole, chunks


@pytest.mark.parametrize("frac", [0.0, 0.01, 0.25, 0.5, 0.75, 0.97, 0.999, 1.0])
def test_cut_file_reads_back_a_prefix_and_reports_incomplete(full, tmp_path, frac):
    path, whole, chunks = full
    blob = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    n = max(8, min(len(blob) - 1, int(len(blob) * frac)))  # 8 = the magic alone
    cut.write_bytes(blob[:n])
    r = EvidenceReader(cut)
    assert not r.complete and r.incomplete_reason
    # What the cut left whole: every chunk that ends before it, and nothing of the others.
    kept = sum((c for end, c in chunks if end <= n), Counter())
    assert r.chunks == sum(1 for end, _ in chunks if end <= n)
    for topic in whole.topics():  # each topic is a prefix of the full file's: the kept part
        got = r.messages(topic)
        assert len(got) == kept[topic], topic
        assert got == whole.messages(topic)[:len(got)]
    assert bool(kept) == (n >= chunks[0][0])  # nothing read back only before a chunk ends
    assert r.verdict is Verdict.INCOMPLETE
    rep = write_reports(cut, tmp_path / "report")
    assert rep.verdict is Verdict.INCOMPLETE and rep.exit_status == 2
    summary = json.loads(rep.summary.read_text())
    assert summary["verdict"] == "INCOMPLETE" and summary["complete"] is False
    cases = ET.parse(rep.junit).getroot().iter("testcase")
    run_case = [c for c in cases if c.get("name") == "run"]
    assert run_case and run_case[0].find("error").get("type") == "INCOMPLETE"
    assert "INCOMPLETE" in rep.html.read_text()


def test_a_cut_in_the_magic_is_not_mcap(full, tmp_path):
    cut = tmp_path / "tiny.mcap"
    cut.write_bytes(full[0].read_bytes()[:5])
    with pytest.raises(EvidenceError, match=r"tiny\.mcap: not an MCAP file"):
        EvidenceReader(cut)


def test_open_file_loses_at_most_the_flush_interval_of_log_time(tmp_path):
    """What is on disk while writing is what a SIGKILL leaves."""
    path = tmp_path / "open.mcap"
    ev = EvidenceWriter(path, flush_interval_s=FLUSH_S, wall_clock=lambda: 0.0)  # wall never due
    ch = ev.add_record_channel("/plant/cycle", ["x"])
    for k in range(10_000):  # 10 s of 1 kHz cycles of virtual time, written in no time
        ev.write_record(ch, k * 1_000_000, [float(k)])
        if k in (2_345, 7_777, 9_999):
            r = EvidenceReader(path)
            assert not r.complete
            lost_s = (k * 1_000_000 - (r.last_log_time_ns or 0)) * 1e-9
            assert lost_s <= FLUSH_S + 1e-3, f"lost {lost_s:.3f} s at k={k}"
            # in records: the open chunk holds less than FLUSH_S of 1 ms cycles
            assert k + 1 - r.count("/plant/cycle") < FLUSH_S / 1e-3, k
    ev.close()
    assert EvidenceReader(path).complete


def test_wall_clock_flushes_a_slow_stream(tmp_path):
    now = [0.0]
    ev = EvidenceWriter(tmp_path / "slow.mcap", flush_interval_s=1.0, wall_clock=lambda: now[0])
    ch = ev.add_record_channel("/plant/cycle", ["x"])
    ev.write_record(ch, 0, [1.0])  # log time never advances: only the wall clock can flush
    ev.write_record(ch, 0, [2.0])
    assert EvidenceReader(ev.path).count("/plant/cycle") == 0
    now[0] = 1.01
    ev.write_record(ch, 0, [3.0])
    assert EvidenceReader(ev.path).count("/plant/cycle") == 3
    ev.write_record(ch, 0, [4.0])
    now[0] = 2.5
    ev.poll()  # an idle loop can flush without writing
    assert EvidenceReader(ev.path).count("/plant/cycle") == 4
    ev.close()


# A writer process at 1 kHz, paced by the wall clock. After each record it stores how many
# it has handed to the writer in a shared 8-byte counter file, so that the test knows what
# had been written at the moment it kills the process, whenever that is.
_WRITER = textwrap.dedent("""
    import mmap, sys, time
    from learig.logs.writer import EvidenceWriter
    from learig.logs.signals import finalize_on_signals
    ev = EvidenceWriter(sys.argv[1], flush_interval_s=float(sys.argv[2]),
                        metadata={"clock": "realtime"})
    if sys.argv[3] == "finalize":
        finalize_on_signals(ev)
    with open(sys.argv[4], "r+b") as f:
        written = memoryview(mmap.mmap(f.fileno(), 8)).cast("q")
    ch = ev.add_record_channel("/plant/cycle", ["k"])
    print("ready", flush=True)
    k = 0
    while True:  # log time = CLOCK_MONOTONIC: records at least 1 ms apart
        t = time.monotonic_ns()
        ev.write_record(ch, t, [float(k)])
        k += 1
        written[0] = k
        ev.write_can(t, 0x110, b"12345678", direction="tx", bus="virtual")
        time.sleep(max(0.0, 1e-3 - (time.monotonic_ns() - t) * 1e-9))
""")


class _Writer:
    """The writer process and its counter of records handed to the writer."""

    def __init__(self, path, mode: str, counter) -> None:
        counter.write_bytes(bytes(8))
        self.counter = counter
        self.proc = subprocess.Popen(
            [sys.executable, "-c", _WRITER, str(path), str(FLUSH_S), mode, str(counter)],
            stdout=subprocess.PIPE, text=True)
        assert self.proc.stdout.readline().strip() == "ready"

    def written(self) -> int:
        return int.from_bytes(self.counter.read_bytes(), sys.byteorder, signed=True)

    def signal_at(self, records: int, sig: int) -> int:
        """Send ``sig`` once ``records`` are written; wait for the end; the records written."""
        assert wait(lambda: self.written() >= records or self.proc.poll() is not None,
                    timeout=300), f"{self.written()} records written"
        assert self.proc.poll() is None, "the writer ended by itself"
        self.proc.send_signal(sig)
        self.proc.wait(timeout=60)
        return self.written()


def _gap_free(r: EvidenceReader) -> int:
    ks = [m["k"] for _, m in r.messages("/plant/cycle")]
    assert ks == [float(i) for i in range(len(ks))]  # a gap-free prefix
    return len(ks)


def test_sigkill_mid_run_loses_only_the_open_chunk(tmp_path):
    path = tmp_path / "killed.mcap"
    w = _Writer(path, "plain", tmp_path / "written")
    written = w.signal_at(2_000, signal.SIGKILL)  # whenever the kill lands: mid-write, too
    assert w.proc.returncode == -signal.SIGKILL
    r = EvidenceReader(path)
    assert not r.complete and r.chunks > 0
    on_disk = _gap_free(r)
    # The counter lags the writer by at most the record in hand; the open chunk spans less
    # than FLUSH_S of log time, which holds fewer than FLUSH_S / 1 ms of these records.
    lost = written - on_disk
    print(f"SIGKILL after {written} records: {on_disk} on disk, {lost} lost")
    assert -1 <= lost < FLUSH_S / 1e-3
    out = subprocess.run([sys.executable, "-m", "learig", "report", str(path), "--out",
                          str(tmp_path / "rep")], capture_output=True, text=True, timeout=300)
    assert out.returncode == 2, out.stderr
    assert json.loads((tmp_path / "rep" / "summary.json").read_text())["verdict"] == "INCOMPLETE"


@pytest.mark.parametrize("sig,code", [(signal.SIGTERM, 128 + signal.SIGTERM),
                                      (signal.SIGINT, -signal.SIGINT)])
def test_sigterm_and_sigint_finalize_the_file(tmp_path, sig, code):
    """SIGTERM ends with 128 + 15; SIGINT's KeyboardInterrupt escapes, and Python ends by
    SIGINT. Either way the file is closed with everything handed to the writer in it."""
    path = tmp_path / f"sig{int(sig)}.mcap"
    w = _Writer(path, "finalize", tmp_path / "written")
    written = w.signal_at(600, sig)
    assert w.proc.returncode == code
    r = EvidenceReader(path)
    assert r.complete, r.incomplete_reason
    on_disk = _gap_free(r)
    assert on_disk - written in (0, 1)  # and the record in hand, when there was one


def test_a_signal_during_a_write_waits_for_the_write(tmp_path):
    path = tmp_path / "deferred.mcap"
    ev = EvidenceWriter(path)
    ch = ev.add_record_channel("/plant/cycle", ["x"])
    ev.write_record(ch, 0, [0.0])
    restore = finalize_on_signals(ev, [signal.SIGUSR1])
    try:
        ev.busy = True  # as if the signal came inside the MCAP library
        os.kill(os.getpid(), signal.SIGUSR1)
        time.sleep(0.01)  # the Python-level handler runs here
        assert not ev.closed  # deferred, the chunk is not cut in half
        ev.busy = False
        with pytest.raises(SystemExit) as exc:
            ev.write_record(ch, 1_000_000, [1.0])  # the write completes, then the file closes
        assert exc.value.code == 128 + signal.SIGUSR1 and ev.closed
    finally:
        restore()
    r = EvidenceReader(path)
    assert r.complete and r.count("/plant/cycle") == 2


def test_an_exception_leaves_a_closed_file_without_a_verdict(tmp_path):
    path = tmp_path / "aborted.mcap"
    with pytest.raises(RuntimeError), EvidenceWriter(path) as ev:
        ev.write_record(ev.add_record_channel("/plant/cycle", ["x"]), 5, [1.0])
        raise RuntimeError("DUT vanished")
    r = EvidenceReader(path)
    assert r.complete and r.verdict is Verdict.INCOMPLETE
    assert r.messages("/sequence/events")[-1][1]["message"] == "RuntimeError: DUT vanished"
