"""The result record: validators, judging and verdict precedence."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from learig.errors import EvidenceError
from learig.logs.results import (
    EXIT_STATUS,
    Measurement,
    Outcome,
    RigHealth,
    RunResult,
    Validator,
    Verdict,
    at_least,
    at_most,
    in_range,
    judge,
    record_only,
    step_from,
    within_pct,
)


def test_judge_each_kind_with_marginal_bands():
    v = in_range(0.5, 0.7, marginal_high=0.65)
    assert judge(v, 0.6) is Outcome.PASS
    assert judge(v, 0.68) is Outcome.MARGINAL
    assert judge(v, 0.71) is Outcome.FAIL
    assert judge(v, 0.5) is Outcome.PASS  # limits are inclusive
    assert judge(at_most(10.0, marginal=8.0), 9.0) is Outcome.MARGINAL
    assert judge(at_most(10.0), 10.5) is Outcome.FAIL
    assert judge(at_least(1.0, marginal=2.0), 1.5) is Outcome.MARGINAL
    assert judge(at_least(1.0), 0.5) is Outcome.FAIL
    w = within_pct(-2.0, 10.0, marginal_pct=5.0)  # negative reference: |ref| sets the band
    assert judge(w, -2.05) is Outcome.PASS
    assert judge(w, -2.15) is Outcome.MARGINAL
    assert judge(w, -2.25) is Outcome.FAIL
    assert judge(record_only(), 1e9) is Outcome.PASS


def test_not_measured_or_erred_is_error_never_pass():
    for v in (None, math.nan, math.inf):
        assert judge(at_most(1.0), v) is Outcome.ERROR
    assert judge(record_only(), 1.0, error="sensor missing") is Outcome.ERROR


def test_validators_are_data():
    for v in (in_range(1, 2, marginal_low=1.1), at_most(3), at_least(0, marginal=0.5),
              within_pct(2.0, 5.0, marginal_pct=2.0), record_only()):
        assert Validator.from_dict(v.as_dict()) == v
        assert isinstance(v.describe("N"), str)
    with pytest.raises(ValueError, match="needs high"):
        Validator("at_most")
    with pytest.raises(ValueError, match="not one of"):
        Validator("roughly")


@given(lo=st.floats(-1e6, 1e6), width=st.floats(0, 1e6), x=st.floats(-3e6, 3e6))
def test_judge_agrees_with_the_bounds(lo, width, x):
    v = in_range(lo, lo + width)
    out = judge(v, x)
    assert (out is Outcome.FAIL) == (not lo <= x <= lo + width)


def _run(*values_limits, **kw):
    ms = [Measurement(f"m{i}", "N", lim, val) for i, (val, lim) in enumerate(values_limits)]
    return RunResult("seq", (step_from("s", ms),), **kw)


def test_verdict_precedence():
    assert _run((1.0, at_most(2.0))).verdict is Verdict.PASS
    assert _run((1.9, at_most(2.0, marginal=1.5))).verdict is Verdict.PASS  # marginal passes
    assert _run((3.0, at_most(2.0))).verdict is Verdict.FAIL
    assert _run((3.0, at_most(2.0)), (None, at_most(1.0))).verdict is Verdict.ERROR
    assert _run((1.0, at_most(2.0)), error="DUT missing").verdict is Verdict.ERROR
    assert _run((1.0, at_most(2.0)), finished=False).verdict is Verdict.INCOMPLETE
    assert _run((3.0, at_most(2.0)), finished=False).verdict is Verdict.INCOMPLETE
    assert _run((1.0, at_most(2.0))).verdict_for(complete=False) is Verdict.INCOMPLETE
    assert EXIT_STATUS[Verdict.PASS] == 0 and EXIT_STATUS[Verdict.FAIL] == 1
    assert EXIT_STATUS[Verdict.ERROR] == EXIT_STATUS[Verdict.INCOMPLETE] == 2


@pytest.mark.parametrize("health", [RigHealth(overruns=3, overrun_budget=2),
                                    RigHealth(dropped_samples=1),
                                    RigHealth(unexpected_can_timeouts=1)])
def test_broken_rig_health_cannot_pass(health):
    r = _run((1.0, at_most(2.0)), rig_health=health)
    assert not health.ok
    assert r.verdict is Verdict.ERROR
    broken = [c for c in r.checks() if c.outcome is Outcome.ERROR]
    assert len(broken) == 1 and broken[0].name.startswith("rig.")


def test_overruns_within_budget_pass():
    assert _run((1.0, at_most(2.0)), rig_health=RigHealth(overruns=2, overrun_budget=2)).verdict \
        is Verdict.PASS


def test_result_round_trip_rejudges():
    r = _run((1.0, at_most(2.0)), (2.5, in_range(0, 2)), rig_health=RigHealth(cycles=10))
    back = RunResult.from_dict(r.as_dict())
    assert back.verdict is r.verdict is Verdict.FAIL
    assert [(c.name, c.outcome) for c in back.checks()] == [(c.name, c.outcome)
                                                            for c in r.checks()]
    d = r.as_dict()
    d["steps"][0]["measurements"][1]["outcome"] = "PASS"  # a tampered outcome is not trusted
    assert RunResult.from_dict(d).verdict is Verdict.FAIL


def test_malformed_result_names_the_source():
    with pytest.raises(EvidenceError, match=r"run.mcap: /run/result: malformed"):
        RunResult.from_dict({"steps": []}, source="run.mcap")
