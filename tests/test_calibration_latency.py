"""``learig calibrate latency``: the lockstep loop is 0 cycles; an injected delay is recovered."""

from __future__ import annotations

import pytest

from learig.calibration import latency, records
from learig.rig import cli


@pytest.mark.parametrize("cycles", [0, 3])
def test_round_trip_is_the_known_number_of_cycles(tmp_path, cycles):
    out = tmp_path / "latency.json"
    argv = ["calibrate", "latency", "--duration", "0.5", "--out", str(out)]
    if cycles:
        argv += ["--inject-delay-cycles", str(cycles)]
    assert cli.main(argv) == 0
    f = records.load_record(out, rig_id="rig0").payload["round_trip"]
    for k in ("min_cycles", "p50_cycles", "p99_cycles", "max_cycles"):
        assert f[k] == pytest.approx(cycles, abs=latency.TOLERANCE_CYCLES + 1e-9)
    assert f["p50"] == pytest.approx(cycles * 1e-3, abs=1e-12)
    assert f["histogram"] == {str(cycles): f["count"]} and f["count"] >= 490


def test_round_trips_first_echo_only():
    rtt = latency.round_trips([0.0, 0.001, 0.002], [0, 1, 2],
                              [0.002, 0.003, 0.003, 0.005], [0, 0, 1, 2])
    assert list(rtt) == pytest.approx([0.002, 0.002, 0.003])
    fig = latency.latency_figures(rtt, 1e-3)
    assert fig.max_cycles == pytest.approx(3) and fig.histogram == {"2": 2, "3": 1}
