"""Two processes in lockstep on SocketCAN (``socketcan:vcan0``).

``learig drive --lockstep`` and ``learig run --bus socketcan:vcan0 --dut external
--lockstep`` as processes on vcan0 must give the in-process run's evidence, to the bit
(the udp_multicast counterpart: test_plant_loop). This machine's kernel has no CAN:
``scripts/test-socketcan`` runs this in a User Mode Linux guest with vcan0
(``scripts/uml-run``), with LEARIG_REQUIRE_VCAN=1 so that a missing vcan0 fails
there; elsewhere without vcan0 it skips.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

BUS = "socketcan:vcan0"


def _vcan() -> bool:
    return Path("/sys/class/net/vcan0").exists()


pytestmark = [pytest.mark.elsewhere_in_ci, pytest.mark.skipif(
    not (_vcan() or os.environ.get("LEARIG_REQUIRE_VCAN") == "1"),
    reason="no vcan0 (ip link add dev vcan0 type vcan; mtu 72; up; or scripts/test-socketcan)")]

# Short, so that it stays cheap in a UML guest (one CPU; starting Python there is slow).
SEQ = """\
name: lockstep_socketcan
description: passive then active, for the lockstep-over-SocketCAN comparison
rig: {model: four_corner, speed: 22.0, road: {class: B, length: 300, seed: 2}}
steps:
  - mode: passive
  - settle: 0.3
  - mode: active
  - measure:
      name: active
      duration: 1.0
      checks:
        - {name: force_peak, signal: force_*, stat: peak, unit: N, limits: {at_most: 5000}}
"""


def _in_process_run(seq_file: Path, out: Path) -> str:
    """``learig run SEQ --out OUT`` in this process (the CLI's own configuration): the
    reference, without paying a second interpreter start in the guest."""
    from learig.rig.commands.run import configure, rig_config
    from learig.test_sequences.library import find
    from learig.test_sequences.runner import run_sequence

    parser = argparse.ArgumentParser()
    configure(parser)
    args = parser.parse_args([str(seq_file), "--out", str(out), "--no-progress"])
    outcome = run_sequence(find(args.sequence), out, rig_config(args), progress=False)
    return outcome.report.verdict


def test_lockstep_over_socketcan_with_the_drive_in_another_process(tmp_path):
    from learig.logs.reader import EvidenceReader

    assert _vcan(), "LEARIG_REQUIRE_VCAN=1 but there is no vcan0"
    seq = tmp_path / "seq.yaml"
    seq.write_text(SEQ)
    log_path = tmp_path / "drive.log"
    with log_path.open("w") as log:
        drive = subprocess.Popen([sys.executable, "-m", "learig", "drive", "--bus", BUS,
                                  "--lockstep"], stdout=log, stderr=subprocess.STDOUT)
    try:
        # the reference while the drive starts (it builds gains, loads compiled code)
        assert _in_process_run(seq, tmp_path / "a") == "PASS"
        deadline = time.monotonic() + 120
        while "opened bus" not in log_path.read_text():
            assert drive.poll() is None, log_path.read_text()
            assert time.monotonic() < deadline, "the drive never opened its bus"
            time.sleep(0.1)
        r = subprocess.run([sys.executable, "-m", "learig", "run", str(seq), "--bus", BUS,
                            "--dut", "external", "--lockstep", "--no-progress",
                            "--out", str(tmp_path / "b")],
                           capture_output=True, text=True, timeout=300)
    finally:
        drive.terminate()
        drive.wait(timeout=60)
    drive_log = log_path.read_text()
    assert r.returncode == 0, f"{r.stdout}\n{r.stderr}\n{drive_log}"
    a = EvidenceReader(tmp_path / "a" / "evidence.mcap")
    b = EvidenceReader(tmp_path / "b" / "evidence.mcap")
    for topic in ("/plant/cycle", "/can/signals/ForceDemand", "/can/signals/StrutState"):
        ma, mb = a.messages(topic), b.messages(topic)
        assert len(ma) > 1000 and ma == mb, topic
    summary = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert summary["verdict"] == "PASS"
    assert "opened bus socketcan:vcan0 (fd=True)" in drive_log
    assert "drive stopped after 1300 steps; state ACTIVE" in drive_log
