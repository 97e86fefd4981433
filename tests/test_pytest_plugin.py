"""The pytest plugin, run by pytest itself (``pytester``) on tiny sequence files: an item
per judged check (measure checks and fault reaction checks alike, then the rig-health
checks and the run), each passing, failing or erring with its outcome; JUnit gets the
same entries."""

from __future__ import annotations

import textwrap
import xml.etree.ElementTree as ET

import pytest

from learig.test_sequences import load_sequence, run_sequence
from learig.test_sequences.library import find

pytest_plugins = ["pytester"]

HEALTH = ("rig.overruns", "rig.dropped_samples", "rig.unexpected_can_timeouts")

MEASURE = """\
name: tiny_ride
rig: {model: four_corner, speed: 22.0, road: {class: A, length: 200, seed: 1}}
steps:
  - mode: passive
  - settle: 0.2
  - measure:
      name: ride
      duration: 0.3
      checks:
        - {name: force_peak, signal: force_*, stat: peak, unit: N, limits: {at_most: 5000}}
        - {name: accel_rms, signal: body_accel_*, stat: rms, combine: mean, unit: m/s^2,
           limits: {at_most: LIMIT}}
"""

FAULT = """\
name: tiny_fault
rig: {model: four_corner, speed: 22.0, road: {class: A, length: 300, seed: 1}}
steps:
  - mode: active
  - settle: 0.3
  - fault: {type: drop, message: ForceDemand, start: 0.05, duration: 0.05,
            expect: {react_within: REACT, safe_within: 0.03, fault_flag: FaultEStop},
            recover: {within: 1.0}}
  - settle: 0.1
"""
FAULT_CHECKS = tuple(f"drop_ForceDemand_50ms.{q}" for q in (
    "reaction_ms", "safe_state_ms", "peak_force_N", "flag_ms", "rejected_frames",
    "active_before_reenable_ms", "recovery_ms"))

ERRING = """\
name: tiny_error
rig: {model: four_corner, speed: 22.0, road: {class: A, length: 200, seed: 1}}
steps:
  - mode: passive
  - wait_until: {signal: x2_FL, above: 1.0, timeout: 0.05}
  - measure:
      name: ride
      duration: 0.1
      checks:
        - {name: force_peak, signal: force_*, stat: peak, unit: N, limits: {at_most: 5000}}
"""


def _run(pytester: pytest.Pytester, name: str, text: str):
    path = pytester.path / f"{name}.yaml"
    path.write_text(textwrap.dedent(text))
    junit = pytester.path / f"{name}.xml"
    result = pytester.runpytest(path.name, "-ra", "-p", "no:cacheprovider",
                                "--learig-out", str(pytester.path / "out"),
                                f"--junitxml={junit}")
    return result, ET.parse(junit).getroot()


def _cases(junit: ET.Element) -> dict[tuple[str, str], str]:
    """JUnit testcases, ``(step, check)`` (the sequence's name and ``run`` for the run
    item) -> ``passed``, ``failure`` or ``error``."""
    out = {}
    for tc in junit.iter("testcase"):
        kind = next((c.tag for c in tc if c.tag in ("failure", "error", "skipped")), "passed")
        out[tc.get("classname").rsplit(".", 1)[-1], tc.get("name")] = kind
    return out


def test_measure_checks_pass_as_items(pytester):
    result, junit = _run(pytester, "tiny_ride", MEASURE.replace("LIMIT", "10.0"))
    result.assert_outcomes(passed=2 + len(HEALTH) + 1)
    assert _cases(junit) == {
        **{("ride", c): "passed" for c in ("force_peak", "accel_rms")},
        **{("rig_health", c): "passed" for c in HEALTH}, ("tiny_ride", "run"): "passed"}


def test_a_failing_limit_is_a_failed_item(pytester):
    result, junit = _run(pytester, "tiny_ride", MEASURE.replace("LIMIT", "0.000001"))
    result.assert_outcomes(passed=1 + len(HEALTH) + 1, failed=1)
    result.stdout.fnmatch_lines(["accel_rms = * m/s^2: FAIL (limits: x <= 1e-06 m/s^2)",
                                 "FAILED tiny_ride.yaml::tiny_ride::ride::accel_rms - *"])
    cases = _cases(junit)
    assert cases["ride", "accel_rms"] == "failure"
    assert cases["ride", "force_peak"] == cases["tiny_ride", "run"] == "passed"


def test_fault_reaction_checks_are_items(pytester):
    result, junit = _run(pytester, "tiny_fault", FAULT.replace("REACT", "0.03"))
    result.assert_outcomes(passed=len(FAULT_CHECKS) + len(HEALTH) + 1)
    assert _cases(junit) == {
        **{("drop_ForceDemand_50ms", c): "passed" for c in FAULT_CHECKS},
        **{("rig_health", c): "passed" for c in HEALTH}, ("tiny_fault", "run"): "passed"}


def test_a_slow_fault_reaction_is_a_failed_item(pytester):
    """The plant reacts to the lost demand stream after its 20 ms timeout: a declared
    5 ms bound fails that one item, and only it."""
    result, junit = _run(pytester, "tiny_fault", FAULT.replace("REACT", "0.005"))
    result.assert_outcomes(passed=len(FAULT_CHECKS) - 1 + len(HEALTH) + 1, failed=1)
    result.stdout.fnmatch_lines(
        ["drop_ForceDemand_50ms.reaction_ms = * ms: FAIL (limits: x <= 5 ms)",
         "FAILED tiny_fault.yaml::tiny_fault::drop_ForceDemand_50ms::"
         "drop_ForceDemand_50ms.reaction_ms*"])
    cases = _cases(junit)
    assert [k for k, v in cases.items() if v != "passed"] == [
        ("drop_ForceDemand_50ms", "drop_ForceDemand_50ms.reaction_ms")]


def test_a_run_that_errs_is_reported_as_errors(pytester):
    """The step errs before the measure step runs: its check was never measured and the
    run erred, both errors (not failures, not passes)."""
    result, junit = _run(pytester, "tiny_error", ERRING)
    result.assert_outcomes(passed=len(HEALTH), errors=2)
    result.stdout.fnmatch_lines([
        "*ERROR at setup of tiny_error::ride::force_peak*",
        "ERROR: check force_peak was not measured (x2_FL > 1.0 not reached in 0.05 s)",
        "*ERROR at setup of tiny_error::run*",
        "ERROR: the run erred: x2_FL > 1.0 not reached in 0.05 s"])
    cases = _cases(junit)
    assert cases["ride", "force_peak"] == cases["tiny_error", "run"] == "error"


def test_collection_names_every_check_the_library_judges():
    """Collection lists, for the fault campaign, each check its fault steps judge (rows and
    quantities), so none is left out of pytest or JUnit."""
    from learig.test_sequences.pytest_plugin import declared_checks

    names = [name for _, name in declared_checks(find("fault_campaign"))]
    for row in ("drop_ForceDemand_50ms", "stuck_ForceActual_FL_6kN", "overtemp_FL_300ms"):
        assert f"{row}.peak_force_N" in names
    assert "drop_ForceDemand_50ms.recovery_ms" in names
    assert "duplicate_ForceDemand_100ms.tripped" in names
    assert tuple(names[-len(HEALTH):]) == HEALTH


def test_collected_checks_are_those_a_run_judges(tmp_path):
    """The (step, check) pairs collected before the run are those its result holds, in
    order."""
    from learig.test_sequences.pytest_plugin import declared_checks

    p = tmp_path / "tiny_fault.yaml"
    p.write_text(textwrap.dedent(FAULT.replace("REACT", "0.03")))
    seq = load_sequence(p)
    out = run_sequence(seq, tmp_path / "out", progress=False)
    assert declared_checks(seq) == [(c.step, c.name) for c in out.result.checks()]
