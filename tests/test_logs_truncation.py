"""Crash safety: truncated files read back to the last chunk; signals finalize the file."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import xml.etree.ElementTree as ET

import pytest

from learig.errors import EvidenceError
from learig.logs.example import write_example
from learig.logs.reader import EvidenceReader
from learig.logs.report import write_reports
from learig.logs.results import Verdict
from learig.logs.signals import finalize_on_signals
from learig.logs.writer import EvidenceWriter


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    path = tmp_path_factory.mktemp("trunc") / "full.mcap"
    write_example(path, step_s=1.0, flush_interval_s=0.2)
    return path, EvidenceReader(path)


@pytest.mark.parametrize("frac", [0.0, 0.01, 0.25, 0.5, 0.75, 0.97, 0.999, 1.0])
def test_cut_file_reads_back_a_prefix_and_reports_incomplete(full, tmp_path, frac):
    path, whole = full
    blob = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    n = max(8, min(len(blob) - 1, int(len(blob) * frac)))  # 8 = the magic alone
    cut.write_bytes(blob[:n])
    r = EvidenceReader(cut)
    assert not r.complete and r.incomplete_reason
    for topic in r.topics():  # each topic is a prefix of the full file's
        got = r.messages(topic)
        assert got == whole.messages(topic)[:len(got)]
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
    ev = EvidenceWriter(path, flush_interval_s=0.5, wall_clock=lambda: 0.0)  # wall never due
    ch = ev.add_record_channel("/plant/cycle", ["x"])
    for k in range(10_000):  # 10 s of 1 kHz cycles of virtual time, written in no time
        ev.write_record(ch, k * 1_000_000, [float(k)])
        if k in (2_345, 7_777, 9_999):
            r = EvidenceReader(path)
            assert not r.complete
            lost_s = (k * 1_000_000 - (r.last_log_time_ns or 0)) * 1e-9
            assert lost_s <= 0.5 + 1e-3, f"lost {lost_s:.3f} s at k={k}"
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


_WRITER = textwrap.dedent("""
    import sys, time
    from learig.logs.writer import EvidenceWriter
    from learig.logs.signals import finalize_on_signals
    ev = EvidenceWriter(sys.argv[1], flush_interval_s=float(sys.argv[2]),
                        metadata={"clock": "realtime"})
    if sys.argv[3] == "finalize":
        finalize_on_signals(ev)
    ch = ev.add_record_channel("/plant/cycle", ["k"])
    print("ready", flush=True)
    k = 0
    while True:  # 1 kHz, paced by the wall clock, log time = CLOCK_MONOTONIC
        t = time.monotonic_ns()
        ev.write_record(ch, t, [float(k)])
        ev.write_can(t, 0x110, b"12345678", direction="tx", bus="virtual")
        k += 1
        time.sleep(max(0.0, 1e-3 - (time.monotonic_ns() - t) * 1e-9))
""")


def _start(path, mode, flush_s=0.5):
    proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(path), str(flush_s), mode],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    return proc


def test_sigkill_mid_run_loses_at_most_one_second(tmp_path):
    path = tmp_path / "killed.mcap"
    proc = _start(path, "plain")
    time.sleep(2.3)
    killed_at = time.monotonic_ns()
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    assert proc.returncode == -signal.SIGKILL
    r = EvidenceReader(path)
    assert not r.complete and r.count("/plant/cycle") > 500
    lost_s = (killed_at - r.last_log_time_ns) * 1e-9
    assert 0.0 <= lost_s <= 1.0, f"lost {lost_s:.3f} s"
    ks = [m["k"] for _, m in r.messages("/plant/cycle")]
    assert ks == [float(i) for i in range(len(ks))]  # a gap-free prefix
    out = subprocess.run([sys.executable, "-m", "learig", "report", str(path), "--out",
                          str(tmp_path / "rep")], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stderr
    assert json.loads((tmp_path / "rep" / "summary.json").read_text())["verdict"] == "INCOMPLETE"


@pytest.mark.parametrize("sig,code", [(signal.SIGTERM, 128 + signal.SIGTERM),
                                      (signal.SIGINT, None)])
def test_sigterm_and_sigint_finalize_the_file(tmp_path, sig, code):
    path = tmp_path / f"sig{int(sig)}.mcap"
    proc = _start(path, "finalize")
    time.sleep(0.6)
    os.kill(proc.pid, sig)
    proc.wait(timeout=20)
    if code is not None:
        assert proc.returncode == code
    else:  # KeyboardInterrupt escapes: Python ends with SIGINT's status
        assert proc.returncode in (-signal.SIGINT, 128 + signal.SIGINT, 1)
    r = EvidenceReader(path)
    assert r.complete, r.incomplete_reason
    assert r.count("/plant/cycle") > 100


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
