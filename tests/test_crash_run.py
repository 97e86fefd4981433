"""Crash safety of a real ``learig run``: SIGKILL, SIGTERM and SIGINT mid-run, and a full disk.

Each test runs ``learig run`` as a subprocess on a sequence long enough to be cut in the
middle of a step, reads the run's simulated time from its progress line (printed once the
run has handed every cycle before it to the evidence writer), and once it is far enough:

* SIGKILL (virtual and real-time clock): the MCAP reads back as a gap-free prefix holding
  every cycle of the last progress line but the writer's open chunk (under its flush
  interval of log time), and ``learig report`` marks it INCOMPLETE (exit 2), never PASS;
* SIGTERM (real time) and SIGINT (virtual): the file is finalized (summary and footer) with
  every cycle of the last progress line, the rig stops cleanly, and the verdict is not PASS
  (the run has no result);
* a full disk (a 3 MiB tmpfs in a private mount namespace): the run aborts with a clear
  error naming the file and the safe state, no traceback, exit 2.

The real-time runs E-stop the rig first. A stall of the process longer than the clock's
catch-up limit (100 cycles; a loaded machine makes them) skips cycles, which the plant sees
as a lost demand stream: its safe state, which ends a run that did not ask for it. With
the safe state asked for, the run goes on through any stall (the SIGKILL test makes one),
and the loop, the bus and the evidence run as in any ride.
"""

from __future__ import annotations

import inspect
import itertools
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from learig.logs.reader import EvidenceReader
from learig.logs.writer import EvidenceWriter

from .polling import wait

SEQ = """\
name: long_ride
description: a long passive ride, to be cut short
rig: {model: four_corner, speed: 22.0, road: {class: B, length: 2000, seed: 1}}
steps:
  - mode: passive
  - settle: 60.0
"""
SEQ_ESTOPPED = SEQ.replace("  - settle:", "  - estop: {}\n  - settle:")
TOTAL_S = 60.0
_PCT = re.compile(r"\]\s+([0-9.]+) %")
#: The progress line's resolution, s of run time: its percentage has one decimal.
PCT_S = 0.05e-2 * TOTAL_S
#: The flush interval ``learig run`` writes with (the writer's default), s of log time: a
#: chunk is closed once it spans that, so a SIGKILL takes only what came after in log time.
FLUSH_S = inspect.signature(EvidenceWriter).parameters["flush_interval_s"].default
DT = 1e-3


class Run:
    """``learig run`` in a subprocess, with its simulated time read from the progress bar."""

    def __init__(self, tmp_path: Path, *args: str) -> None:
        realtime = "realtime" in args
        seq = tmp_path / "long_ride.yaml"
        seq.write_text(SEQ_ESTOPPED if realtime else SEQ)
        self.out = tmp_path / "out"
        self.evidence = self.out / "evidence.mcap"
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "learig", "run", str(seq), "--out", str(self.out),
             "--progress", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        self.sim_s = 0.0
        self.err = b""
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        while chunk := self.proc.stderr.read1(4096):
            self.err += chunk
            found = _PCT.findall(chunk.decode(errors="replace"))
            if found:
                self.sim_s = float(found[-1]) / 100.0 * TOTAL_S

    def wait_sim(self, seconds: float) -> float:
        """Wait until the run reached ``seconds`` of run time (as its progress line says);
        the time it says then. The run must still be going."""
        assert wait(lambda: self.sim_s >= seconds or self.proc.poll() is not None,
                    timeout=600), f"the run did not get going: {self.stderr()[-300:]}"
        reached = self.sim_s
        assert reached >= seconds and self.proc.poll() is None, (
            f"the run ended at {reached:.2f} s: {self.stderr()[-500:]}")
        return reached

    def stall(self, seconds: float) -> None:
        """Stop the process for ``seconds`` (a stall such as a loaded machine makes)."""
        self.proc.send_signal(signal.SIGSTOP)
        time.sleep(seconds)
        self.proc.send_signal(signal.SIGCONT)

    def stop(self, sig: int) -> int:
        self.proc.send_signal(sig)
        rc = self.proc.wait(timeout=300)
        self._t.join(timeout=10)
        return rc

    def stderr(self) -> str:
        return self.err.decode(errors="replace")


def _report(path: Path, out: Path) -> tuple[int, dict]:
    p = subprocess.run([sys.executable, "-m", "learig", "report", str(path), "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    return p.returncode, json.loads((out / "summary.json").read_text())


def _gap_free(r: EvidenceReader, realtime: bool = False) -> list[float]:
    """Cycle times of the file: every cycle from 0 in the virtual clock; in real time, in
    order on the 1 ms grid (a cycle the real-time clock skipped after a stall is not in
    the run either)."""
    ts = [m["t"] for _, m in r.messages("/plant/cycle")]
    assert ts, "no cycle read back"
    if not realtime:
        assert ts == pytest.approx([k * DT for k in range(len(ts))], abs=1e-9)
    else:  # a stall of more than the catch-up limit before cycle 0 skips the first ones too
        steps = [round((b - a) / DT, 6) for a, b in itertools.pairwise(ts)]
        first = round(ts[0] / DT, 6)
        assert first >= 0 and first == int(first) and all(s >= 1 and s == int(s) for s in steps)
    return ts


@pytest.mark.parametrize("clock", ["virtual", "realtime"])
def test_sigkill_mid_run_loses_only_the_open_chunk_and_reports_incomplete(tmp_path, clock):
    run = Run(tmp_path, "--clock", clock, "--no-telemetry")
    if clock == "realtime":  # a stall past the catch-up limit: cycles are skipped
        run.wait_sim(1.0)
        run.stall(0.3)
    reached = run.wait_sim(3.0)
    assert run.stop(signal.SIGKILL) == -signal.SIGKILL
    r = EvidenceReader(run.evidence)
    assert not r.complete
    ts = _gap_free(r, clock == "realtime")
    if clock == "realtime":  # the file went on through the stall, with its cycles skipped
        gaps = [round(b - a, 6) for a, b in itertools.pairwise(ts)]
        assert max(gaps) >= 0.3 - 100 * DT, max(gaps)
    # At the progress line every cycle before ``reached`` was in the writer; the kill took
    # at most the open chunk, whose cycles come less than FLUSH_S after the last on disk
    # (its span starts at or before that cycle's next one).
    lost = reached - ts[-1]
    print(f"SIGKILL ({clock}): run at >= {reached:.2f} s, file up to {ts[-1]:.3f} s: "
          f"lost <= {lost:.3f} s of run time (open chunk < {FLUSH_S} s)")
    assert lost <= PCT_S + FLUSH_S + 2 * DT
    rc, summary = _report(run.evidence, tmp_path / "rep")
    assert rc == 2 and summary["verdict"] == "INCOMPLETE"


def test_sigterm_mid_realtime_run_finalizes_the_file(tmp_path):
    run = Run(tmp_path, "--clock", "realtime", "--no-telemetry")
    reached = run.wait_sim(2.0)
    assert run.stop(signal.SIGTERM) == 128 + signal.SIGTERM
    r = EvidenceReader(run.evidence)
    assert r.complete, r.incomplete_reason
    ts = _gap_free(r, realtime=True)
    assert ts[-1] >= reached - PCT_S - DT  # closing the file wrote the open chunk
    text = run.stderr()
    assert "Traceback" not in text and "leaked shared_memory" not in text
    rc, summary = _report(run.evidence, tmp_path / "rep")
    assert summary["verdict"] != "PASS" and rc == 2


def test_sigint_mid_run_finalizes_the_file(tmp_path):
    run = Run(tmp_path)
    reached = run.wait_sim(3.0)
    # KeyboardInterrupt goes up through the runner (the rig stops) and out: Python then
    # ends by SIGINT.
    assert run.stop(signal.SIGINT) == -signal.SIGINT
    r = EvidenceReader(run.evidence)
    assert r.complete, r.incomplete_reason
    ts = _gap_free(r)
    assert ts[-1] >= reached - PCT_S - DT
    assert "leaked shared_memory" not in run.stderr()
    _, summary = _report(run.evidence, tmp_path / "rep")
    assert summary["verdict"] != "PASS"


FULL_DISK = """\
set -e
mount -t tmpfs -o size=3m learig-full "$1"
set +e
"$2" -m learig run "$3" --out "$1/out" > "$4/stdout" 2> "$4/stderr"
echo $? > "$4/rc"
cp "$1/out/evidence.mcap" "$4/" 2>/dev/null
exit 0
"""


def test_a_full_disk_aborts_the_run_to_the_safe_state_with_a_clear_error(tmp_path):
    if shutil.which("unshare") is None:
        pytest.skip("no unshare")
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    res = tmp_path / "res"
    res.mkdir()
    seq = tmp_path / "long_ride.yaml"
    seq.write_text(SEQ)
    script = tmp_path / "full.sh"
    script.write_text(FULL_DISK)
    p = subprocess.run(["unshare", "-rm", "sh", str(script), str(mnt), sys.executable,
                        str(seq), str(res)], capture_output=True, text=True, timeout=600,
                       env={**os.environ, "CI": "1"})
    if p.returncode != 0 or not (res / "rc").exists():
        pytest.skip(f"cannot mount a tmpfs here: {p.stderr.strip()[:200]}")
    err = (res / "stderr").read_text()
    assert (res / "rc").read_text().strip() == "2", err
    assert "Traceback" not in err
    assert "evidence.mcap" in err and "No space left on device" in err
    assert "safe state" in err
    r = EvidenceReader(res / "evidence.mcap")  # what fitted: a readable prefix
    assert not r.complete and r.count("/plant/cycle") > 0
