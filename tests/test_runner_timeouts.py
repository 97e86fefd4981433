"""Demand timeouts in a sequence run: a fault step excuses the timeouts of its own fault
(its step and its reaction window), never those of a later step that no fault asked for.

The later timeout comes from a hung DUT: a step (registered for these tests only, as a
third party would) that stops the emulated drive answering for a while, as
``test_lost_demand_stream_drives_plant_to_safe_state`` does in the loop's own tests.
Everything else is the real rig in virtual time with the emulated drive.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import pytest

from learig.logs.reader import EvidenceReader
from learig.logs.results import Outcome, Verdict
from learig.test_sequences import load_sequence, run_sequence
from learig.test_sequences.steps import STEPS, RunContext, Step, Where


@dataclass
class DutHangStep(Step):
    """``dut_hang: 0.05``: the DUT stops answering for that long (s), then resumes."""

    seconds: float
    kind: ClassVar[str] = "dut_hang"

    @classmethod
    def parse(cls, params: Any, where: Where, base_dir: Path) -> DutHangStep:
        return cls(float(params))

    @property
    def duration(self) -> float:
        return self.seconds

    def run(self, ctx: RunContext) -> None:
        loop = ctx.rig.loop
        dut, loop.dut = loop.dut, None
        try:
            ctx.advance(self.seconds, chunk=0.01)
        finally:
            loop.dut = dut


@pytest.fixture(autouse=True)
def _dut_hang_step(monkeypatch):
    monkeypatch.setitem(STEPS, DutHangStep.kind, DutHangStep)


HEAD = """\
name: NAME
rig: {model: four_corner, speed: 22.0, road: {class: A, length: 300, seed: 1}}
steps:
  - mode: active
  - settle: 0.3
"""
FAULT = """\
  - fault: {type: drop, message: ForceDemand, start: 0.05, duration: 0.05,
            expect: {safe_within: 0.03, fault_flag: FaultEStop}, recover: {within: 1.0}}
  - settle: 0.2
"""
BARE_FAULT = """\
  - fault: {type: drop, message: ForceDemand, start: 0.05, duration: 0.05}
  - settle: 0.3
  - rearm: {}
  - settle: 0.1
"""
HANG = """\
  - dut_hang: 0.05
  - settle: 0.1
"""


def _run(tmp_path: Path, name: str, *parts: str):
    p = tmp_path / f"{name}.yaml"
    p.write_text(textwrap.dedent(HEAD.replace("NAME", name) + "".join(parts)))
    return run_sequence(load_sequence(p), tmp_path / name, progress=False)


def _health_check(outcome):
    (c,) = [c for c in outcome.result.checks() if c.name == "rig.unexpected_can_timeouts"]
    return c


def _timeouts(outcome) -> list[float]:
    """The plant's trips on a demand timeout, from the evidence's events (stamped at the
    end of the rig's advance that met them), s."""
    events = EvidenceReader(outcome.evidence).messages("/sequence/events")
    return [t * 1e-9 for t, e in events
            if e["kind"] == "safe_state" and "demand_timeout" in e.get("message", "")]


def test_a_fault_steps_own_timeout_is_expected(tmp_path):
    out = _run(tmp_path, "fault_only", FAULT)
    assert out.report.verdict is Verdict.PASS, out.result.error
    assert len(_timeouts(out)) == 1  # the drop did time the demand stream out
    assert out.result.rig_health.unexpected_can_timeouts == 0
    assert _health_check(out).outcome is Outcome.PASS


def test_a_hung_dut_without_any_fault_counts(tmp_path):
    out = _run(tmp_path, "hang_only", HANG)
    assert out.report.verdict is Verdict.ERROR
    assert out.result.rig_health.unexpected_can_timeouts == 1
    assert _health_check(out).outcome is Outcome.ERROR


def test_a_timeout_after_a_fault_step_counts_against_the_run(tmp_path):
    """The fault step's drop is excused (its reaction passes); the hung DUT two steps
    later is not: the rig-health check fails and the run is an ERROR."""
    out = _run(tmp_path, "fault_then_hang", FAULT, HANG)
    assert out.report.verdict is Verdict.ERROR
    fault_checks = [c for c in out.result.checks() if c.name.startswith("drop_ForceDemand")]
    assert fault_checks and all(c.outcome is Outcome.PASS for c in fault_checks)
    assert "demand_timeout" in (out.result.error or "")
    assert out.result.rig_health.unexpected_can_timeouts == 1
    assert _health_check(out).outcome is Outcome.ERROR


def test_a_bare_injection_excuses_its_window_only(tmp_path):
    """A fault injected without ``expect`` acts in the steps after it: its timeout there
    (within the fault and its reaction window) is expected; a hang after the re-arm is
    not."""
    out = _run(tmp_path, "bare_fault", BARE_FAULT)
    assert out.result.error is None and out.result.rig_health.unexpected_can_timeouts == 0
    assert len(_timeouts(out)) == 1  # the drop timed out, in the settle step after it
    out = _run(tmp_path, "bare_fault_then_hang", BARE_FAULT, HANG)
    assert out.report.verdict is Verdict.ERROR
    assert out.result.rig_health.unexpected_can_timeouts == 1
    assert _health_check(out).outcome is Outcome.ERROR
