"""The verdict is gated on the DUT (issue 22, item 2): a drive that leaves its enabled
state, or latches a fault, inside a measure step that no fault step asked for makes the
run an ERROR, naming the state, the fault and the step; never a PASS.

The unasked fault is one StrutState frame with a wrong CRC (the frame of
``test_lockstep_bad_frames``), sent onto the rig's virtual bus by a third bus handle,
as an intruder on the real bus would: a step registered for these tests only (as a
third party would, see ``test_runner_timeouts``), so no fault step asks for it. The
drive latches STRUT_E2E and goes to its safe state; the plant's supervisor does not
trip (the demand stream stays healthy), so only the DUT gate sees it. Everything else
is the real rig in virtual time with the emulated drive.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import can
import pytest

from learig.drivers.codec import MessageCodec
from learig.drivers.database import load_database
from learig.drivers.emulated import DriveState
from learig.drivers.faults import DutObserver
from learig.logs.results import Verdict
from learig.test_sequences import load_sequence, run_sequence
from learig.test_sequences.runner import _dut_gate
from learig.test_sequences.steps import STEPS, RunContext, Step, Where

#: A StrutState of 48 bytes of 0x11: its CRC is wrong.
BAD_STRUT_STATE = bytes([0x11] * 48)


@dataclass
class BadStrutFrameStep(Step):
    """``bad_strut_frame: 0.1``: one bad-CRC StrutState frame on the bus, that long (s)
    into the next step (so inside it), by a third bus handle."""

    delay: float
    kind: ClassVar[str] = "bad_strut_frame"

    @classmethod
    def parse(cls, params: Any, where: Where, base_dir: Path) -> BadStrutFrameStep:
        return cls(float(params))

    def run(self, ctx: RunContext) -> None:
        rig = ctx.rig
        fid = rig.database["StrutState"].frame_id
        at = rig.now + self.delay
        channel = rig.config.bus_spec().split(":", 1)[1]
        advance = rig.advance

        def advance_and_intrude(seconds: float) -> None:
            # Split the next step's advance at ``at``: the frame arrives between cycles.
            if rig.now <= at <= rig.now + seconds + 1e-12:
                first = at - rig.now
                advance(first)
                bus = can.Bus(interface="virtual", channel=channel)
                try:
                    bus.send(can.Message(arbitration_id=fid, data=BAD_STRUT_STATE,
                                         is_extended_id=False, is_fd=True,
                                         bitrate_switch=True))
                finally:
                    bus.shutdown()
                rig.advance = advance  # type: ignore[method-assign]
                advance(seconds - first)
            else:
                advance(seconds)

        rig.advance = advance_and_intrude  # type: ignore[method-assign]


@pytest.fixture(autouse=True)
def _bad_frame_step(monkeypatch):
    monkeypatch.setitem(STEPS, BadStrutFrameStep.kind, BadStrutFrameStep)


HEAD = """\
name: NAME
rig: {model: four_corner, speed: 22.0, road: {class: A, length: 300, seed: 1}}
steps:
  - mode: active
  - settle: 0.3
"""
MEASURE = """\
  - measure:
      name: active_bump
      duration: 0.6
      checks:
        - {name: active_peak_travel, signal: x2_*, stat: peak, unit: m,
           limits: {at_most: 0.065}}
"""
BAD_FRAME = """\
  - bad_strut_frame: 0.2
"""
#: The fault campaign's way: a fault step asks for the same fault (a corrupt StrutState
#: CRC) and expects the drive's flag; its safe state and flag are then expected.
FAULT = """\
  - fault: {type: corrupt_crc, message: StrutState, start: 0.05, duration: 0.02,
            expect: {fault_flag: FaultStrutE2E}}
"""
#: A bare injection: the fault acts in the measure step after it, within its window.
BARE_FAULT = """\
  - fault: {type: corrupt_crc, message: StrutState, start: 0.1, duration: 0.02}
"""


def _run(tmp_path: Path, name: str, *parts: str):
    p = tmp_path / f"{name}.yaml"
    p.write_text(textwrap.dedent(HEAD.replace("NAME", name) + "".join(parts)))
    return run_sequence(load_sequence(p), tmp_path / name, progress=False)


def _dut_error(outcome) -> str:
    return outcome.result.error or ""


def test_a_clean_run_passes(tmp_path):
    out = _run(tmp_path, "clean", MEASURE)
    assert out.report.verdict is Verdict.PASS, out.result.error
    assert out.result.error is None


def test_an_unasked_drive_fault_in_a_measure_step_is_an_error(tmp_path):
    """Before the fix this run PASSed: the drive latched STRUT_E2E and went SAFE at
    t = 0.501 s, inside 'active_bump', and demanded 0 N from there on, yet the travel
    check passed."""
    out = _run(tmp_path, "bad_frame", BAD_FRAME, MEASURE)
    assert out.report.verdict is Verdict.ERROR
    reason = _dut_error(out)
    assert "the drive left ACTIVE at t = " in reason
    assert "STRUT_E2E" in reason and "measure step 'active_bump'" in reason
    assert "which no fault step asked for" in reason
    (step,) = [s for s in out.result.steps if s.name == "active_bump"]
    assert step.error == reason
    # The reason reaches the files made from the evidence alone.
    assert "STRUT_E2E" in out.report.summary.read_text()
    assert "STRUT_E2E" in out.report.junit.read_text()


def test_a_drive_fault_a_fault_step_asked_for_is_not_an_error(tmp_path, caplog):
    """The campaign's way: the fault step asks for the corrupt StrutState and the
    drive's FaultStrutE2E; the measure step after it is not gated for it."""
    out = _run(tmp_path, "asked", FAULT, MEASURE)
    assert "drive fault STRUT_E2E" in caplog.text  # the drive did latch it
    assert "no fault step asked for" not in _dut_error(out), out.result.error
    assert out.report.verdict is Verdict.PASS, out.result.error
    flag = [c for c in out.result.checks() if c.name.endswith(".flag_ms")]
    assert flag and flag[0].value is not None


def test_a_bare_injection_excuses_its_window(tmp_path, caplog):
    """A fault injected without ``expect`` acts in the measure step after it: the
    drive's fault there, within the fault's window, is asked for."""
    out = _run(tmp_path, "bare", BARE_FAULT, MEASURE)
    assert "drive fault STRUT_E2E at t=0.4000 s" in caplog.text  # inside active_bump
    assert "no fault step asked for" not in _dut_error(out), out.result.error
    assert out.report.verdict is Verdict.PASS, out.result.error


def test_a_bad_frame_in_the_first_cycle_of_a_measure_step_counts(tmp_path):
    """The frame sent just before the step: the drive latches in the step's first
    cycle (stamped at the step's start), which is the step's own."""
    out = _run(tmp_path, "first_cycle", "  - bad_strut_frame: 0.0\n", MEASURE)
    assert out.report.verdict is Verdict.ERROR
    assert "the drive left ACTIVE at t = 0.300 s (fault STRUT_E2E) during measure step " \
        "'active_bump'" in _dut_error(out)


def test_an_estop_asks_for_the_drives_safe_state(tmp_path):
    """An E-stop step asks for the safe state: the drive's ramp-down and its FaultEStop
    in the measure step right after it are expected."""
    out = _run(tmp_path, "estop", "  - estop: {}\n", MEASURE)
    assert "no fault step asked for" not in _dut_error(out), out.result.error


# -- the gate itself, on what the DUT said on the bus (any DUT, emulated or external) --
def _observer(states, flags) -> DutObserver:
    db = load_database()
    obs = DutObserver(db["ForceDemand"].frame_id, MessageCodec(db["DriveStatus"].message))
    obs.states[:] = states
    obs.flags[:] = [(t, frozenset(f)) for t, f in flags]
    return obs


ACTIVE, DISABLED, SAFE = int(DriveState.ACTIVE), int(DriveState.DISABLED), int(DriveState.SAFE)


def test_the_gate_names_the_state_the_fault_and_the_step():
    obs = _observer([(0.0, ACTIVE), (1.16, SAFE)], [(0.0, ()), (1.17, ("FaultStrutE2E",))])
    assert _dut_gate(obs, "active_bump", 1.0, 2.0, []) == (
        "the drive left ACTIVE at t = 1.160 s (fault STRUT_E2E) during measure step "
        "'active_bump', which no fault step asked for")
    assert _dut_gate(obs, "active_bump", 1.0, 2.0, [(1.1, 1.3)]) is None  # asked for
    assert _dut_gate(obs, "later", 2.0, 3.0, []) is None  # already safe at the start
    # A fault flag alone, the drive still active.
    obs = _observer([(0.0, ACTIVE)], [(0.0, ()), (0.5, ("FaultOvertemp",))])
    assert _dut_gate(obs, "m", 0.2, 1.0, []) == (
        "the drive latched fault Overtemp at t = 0.500 s during measure step 'm', which "
        "no fault step asked for")


def test_the_gate_lets_a_passive_step_and_old_flags_be():
    obs = _observer([(0.0, DISABLED)], [(0.0, ("FaultEStop",)), (0.5, ("FaultEStop",
                                                                       "Derate_FL"))])
    assert _dut_gate(obs, "passive", 0.2, 1.0, []) is None  # standby, a derate, an old flag
    obs = _observer([(0.0, DISABLED), (0.5, SAFE)], [])
    assert "left DISABLED at t = 0.500 s (no fault flag reported)" in \
        _dut_gate(obs, "passive", 0.2, 1.0, [])
