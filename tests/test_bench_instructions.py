"""The instruction-count bench: real valgrind runs, counting only inside operator.call."""

from __future__ import annotations

import os

import pytest

from learig.benchmarks import instructions
from learig.errors import BenchmarkError

# A child far smaller than the lockstep one: Python's start-up under valgrind is not
# counted, only what runs inside operator.call.
_SUM = "import operator, sys\noperator.call(sum, range(int(sys.argv[1])))\n"


def test_callgrind_counts_only_inside_operator_call_and_scales_with_the_work(tmp_path):
    runs = {n: instructions.start_callgrind(_SUM, [str(n)], tmp_path / f"sum{n}")
            for n in (20_000, 40_000)}
    counts = instructions.collect(runs)
    small, large = counts[20_000], counts[40_000]
    # Start-up (tens of millions of instructions) is outside the toggle; summing is not.
    assert 0 < small < 5_000_000
    per_item = (large - small) / 20_000
    assert 3 < per_item < 200
    assert large == pytest.approx(2 * small, rel=0.1)


def test_a_failed_or_empty_run_is_an_error_naming_it(tmp_path):
    bad = {"broken": instructions.start_callgrind("raise SystemExit(3)", [], tmp_path / "b")}
    with pytest.raises(BenchmarkError, match="'broken' exited"):
        instructions.collect(bad)
    with pytest.raises(BenchmarkError, match="0 instructions collected"):
        instructions.parse_collected("==1== Collected : 0\n", "x.log")
    with pytest.raises(BenchmarkError, match=r"x\.log: no 'Collected"):
        instructions.parse_collected("valgrind: not found\n", "x.log")


def test_without_valgrind_the_suite_says_what_it_needs(monkeypatch, tmp_path):
    monkeypatch.setenv("PATH", str(tmp_path))  # an empty directory: no valgrind on it
    assert "valgrind" not in os.listdir(tmp_path)
    with pytest.raises(BenchmarkError, match="needs valgrind"):
        instructions.count()
