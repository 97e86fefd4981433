"""Crash safety of a real ``learig run``: SIGKILL, SIGTERM and SIGINT mid-run, and a full disk.

Each test runs ``learig run`` as a subprocess on a sequence long enough to be cut in the
middle of a step, reads the run's simulated time from its progress line, and then:

* SIGKILL (virtual and real-time clock): the MCAP reads back as a gap-free prefix up to
  the last written chunk, at most 1 s of run time short of where the run was, and
  ``learig report`` marks it INCOMPLETE (exit 2), never PASS;
* SIGTERM (real time) and SIGINT (virtual): the file is finalized (summary and footer),
  the rig stops cleanly, and the verdict is not PASS (the run has no result);
* a full disk (a 3 MiB tmpfs in a private mount namespace): the run aborts with a clear
  error naming the file and the safe state, no traceback, exit 2.
"""

from __future__ import annotations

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

SEQ = """\
name: long_ride
description: a long passive ride, to be cut short
rig: {model: four_corner, speed: 22.0, road: {class: B, length: 2000, seed: 1}}
steps:
  - mode: passive
  - settle: 60.0
"""
TOTAL_S = 60.0
_PCT = re.compile(r"\]\s+([0-9.]+) %")


class Run:
    """``learig run`` in a subprocess, with its simulated time read from the progress bar."""

    def __init__(self, tmp_path: Path, *args: str) -> None:
        seq = tmp_path / "long_ride.yaml"
        seq.write_text(SEQ)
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

    def wait_sim(self, seconds: float, timeout: float = 120.0) -> float | None:
        """Wait until the run reached ``seconds`` of run time; the last seen, or None when
        the run ended first (a real-time run the VM stalled into its safe state)."""
        t_end = time.monotonic() + timeout
        while self.sim_s < seconds:
            if self.proc.poll() is not None:
                return None
            assert time.monotonic() < t_end, "the run did not get going"
            time.sleep(0.01)
        return self.sim_s


    def stop(self, sig: int) -> int:
        self.proc.send_signal(sig)
        rc = self.proc.wait(timeout=120)
        self._t.join(timeout=10)
        return rc

    def stderr(self) -> str:
        return self.err.decode(errors="replace")


def _started(tmp_path: Path, seconds: float, *args: str) -> tuple[Run, float]:
    """A run that reached ``seconds``; a second try when the first ended early (a real-time
    run stalled by this shared VM ends in its safe state), then a skip: not a crash-safety
    failure."""
    for attempt in range(2):
        d = tmp_path / f"try{attempt}"
        d.mkdir()
        run = Run(d, *args)
        reached = run.wait_sim(seconds)
        if reached is not None:
            return run, reached
        assert "--clock" in args and "realtime" in args, run.stderr()
    pytest.skip(f"the real-time run ended before {seconds} s twice (VM stalls): "
                f"{run.stderr()[-300:]}")


def _report(path: Path, out: Path) -> tuple[int, dict]:
    p = subprocess.run([sys.executable, "-m", "learig", "report", str(path), "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    return p.returncode, json.loads((out / "summary.json").read_text())


def _gap_free(r: EvidenceReader, realtime: bool = False) -> list[float]:
    """Cycle times of the file: every cycle from 0 in the virtual clock; in real time, in
    order on the 1 ms grid (a cycle the real-time clock skipped after a VM stall is not
    in the run either)."""
    ts = [m["t"] for _, m in r.messages("/plant/cycle")]
    if not realtime:
        assert ts == pytest.approx([k * 1e-3 for k in range(len(ts))], abs=1e-9)
    else:
        steps = [round((b - a) * 1e3, 6) for a, b in itertools.pairwise(ts)]
        assert ts[0] == 0.0 and all(s >= 1 and s == int(s) for s in steps)
    return ts


@pytest.mark.parametrize("clock", ["virtual", "realtime"])
def test_sigkill_mid_run_loses_at_most_one_second_and_reports_incomplete(tmp_path, clock):
    run, reached = _started(tmp_path, 3.0, "--clock", clock, "--no-telemetry")
    assert run.stop(signal.SIGKILL) == -signal.SIGKILL
    r = EvidenceReader(run.evidence)
    assert not r.complete
    ts = _gap_free(r, clock == "realtime")
    lost = reached - ts[-1]
    print(f"SIGKILL ({clock}): run at >= {reached:.2f} s, file up to {ts[-1]:.3f} s: "
          f"lost <= {lost:.3f} s of run time")
    assert lost <= 1.0
    rc, summary = _report(run.evidence, tmp_path / "rep")
    assert rc == 2 and summary["verdict"] == "INCOMPLETE"


def test_sigterm_mid_realtime_run_finalizes_the_file(tmp_path):
    run, reached = _started(tmp_path, 2.0, "--clock", "realtime", "--no-telemetry")
    assert run.stop(signal.SIGTERM) == 128 + signal.SIGTERM
    r = EvidenceReader(run.evidence)
    assert r.complete, r.incomplete_reason
    ts = _gap_free(r, realtime=True)
    assert ts[-1] >= reached - 1.0
    text = run.stderr()
    assert "Traceback" not in text and "leaked shared_memory" not in text
    rc, summary = _report(run.evidence, tmp_path / "rep")
    assert summary["verdict"] != "PASS" and rc == 2


def test_sigint_mid_run_finalizes_the_file(tmp_path):
    run, _ = _started(tmp_path, 3.0)
    rc = run.stop(signal.SIGINT)
    assert rc in (-signal.SIGINT, 128 + signal.SIGINT, 1)
    r = EvidenceReader(run.evidence)
    assert r.complete, r.incomplete_reason
    _gap_free(r)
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
                        str(seq), str(res)], capture_output=True, text=True, timeout=300,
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
