"""The fault step and the fault campaign: each fault type, injected in a sequence, gives the
expected DUT reaction and evidence events; the campaign reports every row; bad fault steps
fail on load and run nothing."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

from learig.drivers.faults import FAULT_TYPES
from learig.errors import SequenceError
from learig.logs.reader import EvidenceReader
from learig.logs.results import Verdict
from learig.test_sequences import find, load_sequence, run_sequence
from learig.test_sequences.faults import FaultStep


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    seq = find("fault_campaign")
    out = tmp_path_factory.mktemp("campaign")
    return seq, run_sequence(seq, out, progress=False)


def _rows(outcome):
    rows: dict[str, dict[str, float | None]] = {}
    for m in outcome.result.checks():
        if "." in m.name:
            row, quantity = m.name.split(".", 1)
            rows.setdefault(row, {})[quantity] = m.value
    return rows


def test_campaign_passes_and_covers_every_fault_type(campaign):
    seq, outcome = campaign
    assert outcome.report.verdict is Verdict.PASS, outcome.result.error
    faults = [s for s in seq.steps if isinstance(s, FaultStep)]
    assert {s.spec.type for s in faults} == set(FAULT_TYPES)
    rows = _rows(outcome)
    for s in faults:
        row = rows[s.spec.name]  # every row reported
        assert row["peak_force_N"] is not None and "rejected_frames" in row
        if s.expect.tolerated:
            assert row["tripped"] == 0.0
        else:
            assert row["reaction_ms"] is not None and row["safe_state_ms"] is not None
            assert row["safe_state_ms"] <= 1e3 * s.expect.safe_within
            assert row["active_before_reenable_ms"] == 0.0  # no recovery on a faulty stream
            assert row["recovery_ms"] is not None
        for flag in s.expect.fault_flag:  # the fault reported on CAN
            key = "flag_ms" if len(s.expect.fault_flag) == 1 else f"{flag}_ms"
            assert row[key] is not None


def test_campaign_reactions_match_the_contract(campaign):
    rows = _rows(campaign[1])
    # plant side: 20 ms demand timeout; 4 failed frames in a row; implausible force at once
    assert 19 <= rows["drop_ForceDemand_50ms"]["reaction_ms"] <= 21
    assert rows["corrupt_crc_ForceDemand_50ms"]["reaction_ms"] <= 4
    assert rows["stuck_ForceActual_FL_6kN"]["reaction_ms"] <= 1
    assert rows["stuck_ForceActual_FL_6kN"]["peak_force_N"] <= 5000  # never applied
    # drive side: 20 ms strut timeout, E2E failure at once, 100 ms RigControl timeout
    assert 19 <= rows["drop_StrutState_50ms"]["reaction_ms"] <= 22
    assert rows["duplicate_StrutState_50ms"]["reaction_ms"] <= 1
    assert 90 <= rows["drop_RigControl_200ms"]["reaction_ms"] <= 111
    # the drive's own bound: timeout + ramp + delay + 5 tau + dt = 59 ms
    assert rows["drop_StrutState_50ms"]["safe_state_ms"] <= 59
    # tolerated: repeats are refused and counted, never applied
    assert rows["duplicate_ForceDemand_100ms"]["rejected_frames"] >= 50


def test_campaign_evidence_has_every_fault_start_and_end(campaign):
    seq, outcome = campaign
    ev = EvidenceReader(outcome.evidence)
    assert ev.complete
    events = [m for _, m in ev.messages("/sequence/events")]
    for s in seq.steps:
        if isinstance(s, FaultStep):
            tag = f"[{s.spec.name}]"
            kinds = [e["kind"] for e in events if tag in e.get("message", "")]
            assert kinds == ["fault_start", "fault_end"], s.spec.name


def test_campaign_report_is_a_table_of_rows(campaign):
    """The report (rebuilt from the evidence alone, as ``learig report`` does) lists each row."""
    seq, outcome = campaign
    html = outcome.report.html.read_text()
    summary = json.loads((outcome.evidence.parent / "summary.json").read_text())
    assert summary["verdict"] == "PASS"
    names = {c["name"] for c in summary["checks"]}
    for s in seq.steps:
        if isinstance(s, FaultStep):
            assert f"{s.spec.name}.peak_force_N" in names and s.spec.name in html
    for name in ("drop_ForceDemand_50ms.safe_state_ms", "overtemp_FL_300ms.flag_ms",
                 "sensor_noise_all_300ms.peak_force_N"):
        assert name in html


SEQ = """\
name: one_fault
rig: {model: four_corner, speed: 22.0, road: {class: A, length: 300, seed: 1}}
steps:
  - mode: active
  - settle: 0.3
  - fault:
      type: drop
      message: StrutState
      start: 0.05
      duration: 0.05
      expect: {safe_within: SAFE, fault_flag: FaultStrutTimeout}
      recover: {within: 1.0}
  - settle: 0.2
"""


def test_a_reaction_slower_than_declared_fails(tmp_path):
    p = tmp_path / "seq.yaml"
    p.write_text(SEQ.replace("SAFE", "0.03"))  # the drive needs about 50 ms: FAIL
    out = run_sequence(load_sequence(p), tmp_path / "out", progress=False)
    assert out.report.verdict is Verdict.FAIL
    failed = [m.name for m in out.result.checks() if str(m.outcome) == "FAIL"]
    assert failed == ["drop_StrutState_50ms.safe_state_ms"]


@pytest.mark.parametrize("fault,field,line", [
    ("{type: drop, message: StrutStat, duration: 0.05}", "message", 3),
    ("{type: drop, message: StrutState}", "duration", 3),
    ("{type: smash, message: StrutState, duration: 0.05}", "type", 3),
    ("{type: drop, message: StrutState, duration: 0.05, expect: {safe_in: 1}}", "safe_in", 3),
    ("{type: drop, message: StrutState, duration: 0.05, expect: {fault_flag: FaultX}}",
     "fault_flag", 3),
    ("{type: drop, message: ForceDemand, direction: tx, duration: 0.05}", "direction", 3),
])
def test_bad_fault_steps_fail_on_load_naming_file_line_field(tmp_path, fault, field, line):
    p = tmp_path / "bad.yaml"
    p.write_text(textwrap.dedent(f"""\
        name: bad
        steps:
          - fault: {fault}
        """))
    with pytest.raises(SequenceError) as err:
        load_sequence(p)
    text = str(err.value)
    assert f"bad.yaml:{line}" in text and field in text


def test_a_bad_fault_step_runs_nothing(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text(SEQ.replace("SAFE", "0.06").replace("StrutState", "StrutStat"))
    out = subprocess.run([sys.executable, "-m", "learig", "run", str(p), "--out",
                          str(tmp_path / "out")], capture_output=True, text=True, timeout=300)
    assert out.returncode == 2 and "bad.yaml:8" in out.stderr and "StrutStat" in out.stderr
    assert not (tmp_path / "out").exists()  # no rig started, no evidence
