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


def test_the_same_command_runs_against_an_external_dut_in_real_time(tmp_path):
    """The rig's path (``--dut external --clock realtime``), with the emulated drive as a
    separate DUT on its own wall clock (a thread on the rig's virtual channel)."""
    import threading

    from learig.drivers.bus import open_bus
    from learig.drivers.emulated import DriveNode, EmulatedDrive

    bus = open_bus("virtual:learig-rigext")
    node = DriveNode(bus, EmulatedDrive())
    stop = threading.Event()
    th = threading.Thread(target=node.run, kwargs={"stop": stop.is_set}, daemon=True)
    th.start()
    out = tmp_path / "latency.json"
    try:
        rc = cli.main(["calibrate", "latency", "--dut", "external", "--clock", "realtime",
                       "--rig-id", "rigext", "--duration", "0.5", "--out", str(out)])
    finally:
        stop.set()
        th.join(5.0)
        bus.shutdown()
    assert rc == 0
    rec = records.load_record(out, rig_id="rigext")
    f = rec.payload["round_trip"]
    # a DUT on its own clock answers in a later plant cycle: at least one cycle, typically
    assert f["count"] >= 100 and 0 <= f["p50_cycles"] <= 5
    assert rec.settings["dut"] == "external" and rec.settings["clock"] == "realtime"
