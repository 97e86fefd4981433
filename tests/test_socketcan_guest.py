"""Two processes in lockstep on SocketCAN (``socketcan:vcan0``).

``learig drive --lockstep`` and ``learig run --bus socketcan:vcan0 --dut external
--lockstep`` as processes on vcan0 must give the in-process run's evidence, to the bit
(the udp_multicast counterpart: test_plant_loop), with frames that fail their E2E check
sent by ``cansend`` in the middle and the bus captured by ``candump``; and a failed
StrutState must fault the drive at the plant's cycle, not move its clock (the logic,
on virtual buses: test_lockstep_bad_frames). This machine's kernel has no CAN:
``scripts/test-socketcan`` runs this in a User Mode Linux guest with vcan0
(``scripts/uml-run``), with LEARIG_REQUIRE_VCAN=1 so that a missing vcan0 fails
there; elsewhere without vcan0 it skips.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import re
import signal
import subprocess
import sys
import time
from importlib import resources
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


def _in_process_run(seq_file: Path, out: Path, *options: str) -> str:
    """``learig run SEQ --out OUT [OPTIONS]`` in this process (the CLI's own
    configuration), without paying a second interpreter start in the guest."""
    from learig.rig.commands.run import configure, rig_config
    from learig.test_sequences.library import find
    from learig.test_sequences.runner import run_sequence

    parser = argparse.ArgumentParser()
    configure(parser)
    args = parser.parse_args([str(seq_file), "--out", str(out), "--no-progress", *options])
    outcome = run_sequence(find(args.sequence), out, rig_config(args), progress=False)
    return outcome.report.verdict


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The sequence file and its clean in-process run (virtual bus, emulated drive): what
    the two-process runs must give."""
    from learig.logs.reader import EvidenceReader

    d = tmp_path_factory.mktemp("reference")
    seq = d / "seq.yaml"
    seq.write_text(SEQ)
    assert _in_process_run(seq, d / "a") == "PASS"
    return seq, EvidenceReader(d / "a" / "evidence.mcap")


def _start_drive(log_path: Path) -> subprocess.Popen:
    """``learig drive --bus socketcan:vcan0 --lockstep``, once it has opened its bus."""
    with log_path.open("w") as log:
        drive = subprocess.Popen([sys.executable, "-m", "learig", "drive", "--bus", BUS,
                                  "--lockstep"], stdout=log, stderr=subprocess.STDOUT)
    _wait_for(log_path, "opened bus", drive, "the drive never opened its bus")
    return drive


def _wait_for(log_path: Path, text: str, proc: subprocess.Popen, why: str,
              timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while text not in log_path.read_text():
        assert proc.poll() is None, log_path.read_text()
        assert time.monotonic() < deadline, f"{why}\n{log_path.read_text()}"
        time.sleep(0.05)


def _stop(proc: subprocess.Popen, sig: int = signal.SIGTERM) -> None:
    if proc.poll() is None:
        proc.send_signal(sig)
    proc.wait(timeout=60)


def _drive_summary(log: str) -> tuple[str, dict[str, dict[str, int]]]:
    """The drive's last line (steps, state, counts) and its E2E counts per stream."""
    found = re.search(r"^.*(drive stopped after \d+ steps; .*); E2E (\{.*\})$", log, re.M)
    assert found, log[-3000:]
    return found.group(1), ast.literal_eval(found.group(2))


def _sender(frames: list[str]) -> subprocess.Popen:
    """A shell that sends ``frames`` (cansend's form) on vcan0 once told to (:func:`_go`):
    started ahead, because a fork of this process takes seconds in the guest, and the
    lockstep run over vcan0 is over in about ten."""
    return subprocess.Popen(["sh", "-c", "read go && " + " && ".join(
        f"cansend vcan0 {f}" for f in frames)], stdin=subprocess.PIPE, text=True)


def _go(sender: subprocess.Popen) -> None:
    assert sender.stdin is not None
    sender.stdin.write("go\n")
    sender.stdin.close()


def _frames(ev) -> list[tuple[str, int, bytes]]:
    return [(m["direction"], m["id"], bytes.fromhex(m["data"]))
            for _, m in ev.messages("/can/frames")]


def _fd(fid: int, data: bytes) -> tuple[int, bytes, str]:
    """(id, data, cansend's form) of a CAN FD frame with bit-rate switching."""
    return fid, data, f"{fid:03X}##1{data.hex().upper()}"


def _classic(fid: int, data: bytes) -> tuple[int, bytes, str]:
    return fid, data, f"{fid:03X}#{data.hex().upper()}"


#: A candump -L line: (time) interface id#data (classic) or id##<flags>data (FD).
_CANDUMP = re.compile(r"^\(\d+\.\d+\) vcan0 ([0-9A-F]{3}|[0-9A-F]{8})(#|##[0-9A-F])([0-9A-F]*)$")
#: Ids the plant sends (RigControl, StrutState, StrutTruth, BodyMotion) and the drive's.
PLANT_IDS, DRIVE_IDS = {0x050, 0x110, 0x111, 0x120}, {0x100, 0x180}


def test_lockstep_over_socketcan_with_bad_frames_and_a_candump_capture(reference, tmp_path):
    """The two-process lockstep run over vcan0, with frames that fail their E2E check
    or are no one's sent by ``cansend`` mid-run and the bus captured by ``candump -L``.

    The frames (policy: tests/test_lockstep_bad_frames.py's docstring): to the plant, a
    ForceDemand with a wrong CRC, one of 32 bytes (wrong length) and a classic one on
    its FD id (3 refused, each among good ones: under the supervisor's 3 in a row); to
    the drive, a BodyMotion with a wrong CRC, a classic one, and an old one replayed
    twice (REPEATED or WRONG_SEQUENCE; a WRONG_SEQUENCE one costs the next good frame
    too); ids no one receives, 0x7FF and 0x3FF. BodyMotion feeds the roll control only,
    off here, and a failed one latches nothing, so "nothing else" is exact: the plant's
    cycles are the in-process run's to the bit but for their ``e2e_failures`` column
    (+3), the drive's ForceDemand frames are the in-process drive's byte for byte, and
    DriveStatus reports the drive's refused frames in ``RxE2EErrors``. A StrutState,
    StrutTruth or RigControl that fails would latch a drive fault (see the next test).

    The capture is the evidence's ``/can/frames`` frame for frame (id, data, order),
    direction by direction: the plant records a frame it receives when its cycle reads
    it, after its own frames of that cycle, so across directions the evidence holds the
    reading order, not the bus order; and every frame's signals in the evidence are
    cantools' decoding of the captured frame with the project DBC.
    """
    import cantools

    from learig.logs.reader import EvidenceReader

    assert _vcan(), "LEARIG_REQUIRE_VCAN=1 but there is no vcan0"
    seq, a = reference
    replayed = next(d for direction, fid, d in _frames(a) if fid == 0x120)
    bad = [_fd(0x100, bytes([0x33] * 24)), _fd(0x120, bytes([0x22] * 16)),
           _fd(0x100, bytes(range(32))), _classic(0x120, bytes(8)),
           _classic(0x100, bytes(8)), _classic(0x7FF, b"\x01"), _fd(0x3FF, bytes(64)),
           _fd(0x120, replayed), _fd(0x120, replayed)]
    capture = tmp_path / "vcan0.log"
    with capture.open("w") as out:
        dump = subprocess.Popen(["candump", "-L", "-r", str(1 << 22), "vcan0"], stdout=out,
                                stderr=subprocess.PIPE)
    log_path = tmp_path / "drive.log"
    drive = _start_drive(log_path)
    sender = _sender([frame for _, _, frame in bad])
    try:
        plant = subprocess.Popen([sys.executable, "-m", "learig", "run", str(seq), "--bus", BUS,
                                  "--dut", "external", "--lockstep", "--no-progress",
                                  "--out", str(tmp_path / "b")],
                                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        _wait_for(log_path, "drive active at t=", plant, "the drive never became active")
        _go(sender)
        out, _ = plant.communicate(timeout=300)
        assert sender.wait(timeout=60) == 0
    finally:
        _stop(sender)
        _stop(drive)
        time.sleep(0.2)  # the drive's last frames into the capture
        _stop(dump, signal.SIGINT)
    drive_log = log_path.read_text()
    assert plant.returncode == 0, f"{out}\n{drive_log}"
    assert dump.returncode == 0, dump.stderr.read() if dump.stderr else ""
    b = EvidenceReader(tmp_path / "b" / "evidence.mcap")
    assert json.loads((tmp_path / "b" / "summary.json").read_text())["verdict"] == "PASS"

    # -- nothing else changed --------------------------------------------------------
    ca, cb = a.messages("/plant/cycle"), b.messages("/plant/cycle")
    assert len(ca) == len(cb) == 1300
    assert [m["e2e_failures"] for _, m in cb][-1] == 3
    assert [(t, {**m, "e2e_failures": 0}) for t, m in cb] == ca
    for topic in ("/can/signals/StrutState", "/can/signals/StrutTruth",
                  "/can/signals/RigControl"):
        assert a.messages(topic) == b.messages(topic), topic
    fa, fb = _frames(a), _frames(b)
    injected = [(fid, data) for fid, data, _ in bad]
    assert [f for f in fb if f[0] == "rx" and (f[1], f[2]) in injected] == \
        [("rx", fid, data) for fid, data in injected]  # all of them, while the plant ran
    assert [f for f in fb if f[1] == 0x100 and f[2] not in {d for _, d in injected}] == \
        [f for f in fa if f[1] == 0x100]
    line, e2e = _drive_summary(drive_log)
    assert line.startswith("drive stopped after 1300 steps; state ACTIVE, faults NONE"), line
    failed = int(re.search(r"frames failed E2E (\d+)", line).group(1))
    assert "not the drive's 5;" in line, line  # three on its own ForceDemand id, two ids
    body = e2e["BodyMotion"]
    assert body["ERROR"] == 2 and body["REPEATED"] + body["WRONG_SEQUENCE"] >= 1, body
    assert failed == body["ERROR"] + body["REPEATED"] + body["WRONG_SEQUENCE"], line
    for name in ("StrutState", "StrutTruth", "RigControl"):
        assert e2e[name]["ERROR"] == e2e[name]["REPEATED"] == e2e[name]["WRONG_SEQUENCE"] \
            == 0, (name, e2e[name])
    status = b.messages("/can/signals/DriveStatus")
    assert status[-1][1]["RxE2EErrors"] == failed

    # -- the capture is the evidence ---------------------------------------------------
    lines = capture.read_text().splitlines()
    cap = []
    for text in lines:
        m = _CANDUMP.match(text)
        assert m, text
        cap.append((int(m.group(1), 16), bytes.fromhex(m.group(3))))
    j = 0  # the injected frames, in the order sent (the replayed one was sent long before)
    cap_tx, cap_rx = [], []
    for f in cap:
        if j < len(injected) and f == injected[j]:
            j += 1
            cap_rx.append(f)
        elif f[0] in PLANT_IDS:
            cap_tx.append(f)
        else:
            cap_rx.append(f)
    assert j == len(injected)
    ev_tx = [(fid, d) for direction, fid, d in fb if direction == "tx"]
    ev_rx = [(fid, d) for direction, fid, d in fb if direction == "rx"]
    assert cap_tx == ev_tx
    # after the plant's last cycle the drive's answer to it may go unread
    assert cap_rx[:len(ev_rx)] == ev_rx and len(cap_rx) - len(ev_rx) <= 2
    assert {fid for fid, _ in cap_rx[len(ev_rx):]} <= DRIVE_IDS
    db = cantools.database.load_file(str(resources.files("learig.data") / "learig_rig.dbc"))
    lengths = {m.frame_id: m.length for m in db.messages}
    names = {m.frame_id: m.name for m in db.messages}
    signals = {fid: iter(b.messages(f"/can/signals/{name}")) for fid, name in names.items()}
    decoded = 0
    for _, fid, data in fb:  # each frame of a message has its signals, in the same order
        if lengths.get(fid) != len(data):
            continue
        want = db.decode_message(fid, data, decode_choices=False)
        got = next(signals[fid])[1]
        assert got.keys() == want.keys() and all(
            got[k] == want[k] or (got[k] != got[k] and want[k] != want[k]) for k in want), fid
        decoded += 1
    assert all(next(it, None) is None for it in signals.values())
    # StrutState, StrutTruth, ForceDemand at 1 kHz, BodyMotion at 500 Hz, RigControl and
    # DriveStatus at 100 Hz, and the 4 injected frames of a message's length
    assert decoded == 3 * 1300 + 650 + 2 * 130 + 4


def test_a_strut_state_that_fails_e2e_mid_run_faults_the_drive_at_its_cycle(reference,
                                                                            tmp_path):
    """The issue's frame, a StrutState of 48 bytes of 0x11 (CRC wrong, tick
    0x11111111), sent by ``cansend`` mid-run: the lockstep drive takes it at the plant's
    cycle, refuses it and latches FaultStrutE2E (its policy for a failed strut frame)
    there, then ramps to its safe state; its clock stays the plant's (before the fix it
    stepped at the frame's tick and latched a strut timeout at t=286331.1530 s). The
    plant in this process, the drive in its own; the plant's cycles are the in-process
    run's up to the fault."""
    import threading

    from learig.logs.reader import EvidenceReader

    assert _vcan(), "LEARIG_REQUIRE_VCAN=1 but there is no vcan0"
    seq, a = reference
    log_path = tmp_path / "drive.log"
    drive = _start_drive(log_path)
    sender = _sender(["110##1" + "11" * 48])

    def intrude() -> None:
        deadline = time.monotonic() + 120
        while "drive active at t=" not in log_path.read_text() and time.monotonic() < deadline:
            time.sleep(0.05)
        _go(sender)

    th = threading.Thread(target=intrude)
    th.start()
    try:
        _in_process_run(seq, tmp_path / "b", "--bus", BUS, "--dut", "external", "--lockstep")
    finally:
        th.join(130)
        _stop(sender)
        _stop(drive)
    drive_log = log_path.read_text()
    assert sender.returncode == 0
    faults = re.findall(r"drive fault (\w+) at t=([0-9.]+) s: (.*)$", drive_log, re.M)
    assert len(faults) == 1 and faults[0][::2] == ("STRUT_E2E", "StrutState E2E ERROR"), \
        drive_log
    t_fault = float(faults[0][1])
    assert 0.02 < t_fault < 1.3
    line, e2e = _drive_summary(drive_log)
    assert line.startswith("drive stopped after 1300 steps; state SAFE, faults STRUT_E2E"), line
    assert e2e["StrutState"]["ERROR"] == 1 and e2e["StrutState"]["WRONG_SEQUENCE"] == 0
    ca = a.messages("/plant/cycle")
    cb = EvidenceReader(tmp_path / "b" / "evidence.mcap").messages("/plant/cycle")
    k = round(t_fault * 1e3)
    assert len(cb) == 1300 and cb[:k] == ca[:k] and cb[k + 20:] != ca[k + 20:]
