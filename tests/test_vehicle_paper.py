"""The paper's full-vehicle figures (section 5.3): fitted passive roll, active predictions."""

from __future__ import annotations

import pytest

from learig.calibration import paper_full_vehicle as pfv
from learig.calibration.tyre_fit import FRICTION_BOUNDS, load_fit, parse_fit


@pytest.fixture(scope="module")
def table():
    return pfv.run(seed=1)


def _case(table, speed):
    return next(c for c in table["step_steer"] if c["speed"] == speed)


def test_the_stored_fit_is_plausible():
    fit = load_fit()
    assert FRICTION_BOUNDS[0] <= fit.peak_friction <= FRICTION_BOUNDS[1]
    assert 0.5 < fit.lambda_ky_front < 1.2 and fit.lambda_ky_rear == 1.0
    with pytest.raises(ValueError, match="peak_friction"):
        parse_fit({**fit.__dict__, "peak_friction": 0.5}, "bad.yaml")


@pytest.mark.parametrize(("speed", "paper"), [(20.0, 3.03), (40.0, 4.58)])
def test_passive_step_steer_roll_within_10_percent(table, speed, paper):
    c = _case(table, speed)
    assert c["steer_deg"] == 2.0
    assert c["passive_roll_deg"] == pytest.approx(paper, rel=0.10)
    assert c["paper_passive_roll_deg"] == paper


def test_full_cancellation_removes_the_step_steer_roll_at_20_m_s(table):
    c = _case(table, 20.0)
    assert abs(c["active_roll_deg_100pct"]) < 0.1
    c40 = _case(table, 40.0)
    assert abs(c40["active_roll_deg_100pct"]) < 0.1


def test_peak_force_at_20_m_s_full_cancellation_within_25_percent(table):
    c = _case(table, 20.0)
    assert c["peak_force_100pct"] == pytest.approx(1688.0, rel=0.25)
    assert c["peak_force_100pct"] < 5000.0


def test_peak_force_at_40_m_s_full_cancellation_within_25_percent(table):
    c = _case(table, 40.0)
    assert c["peak_force_100pct"] == pytest.approx(3080.0, rel=0.25)


def test_levelled_ride_gain_leaves_the_static_load_to_the_spring(table):
    """The shipped ride gain is levelled (calibration.ride): in a steady turn the
    actuators hold no heave force (the jacking lift is the spring's), and the
    roll control gives the design force of eq 11."""
    for speed in (20.0, 40.0):
        c = _case(table, speed)
        assert abs(c["steady_heave_force_100pct"]) < 0.1 * c["steady_force_100pct"]
    c20 = _case(table, 20.0)
    assert c20["design_roll_force_front_100pct"] == pytest.approx(
        pfv.design_roll_gain(pfv.load_params(), pfv.ride_gains(pfv.load_params())).front
        * c20["lateral_accel_100pct"])
    # Half the cancellation: less roll than the passive car, about half the force.
    assert 0.0 < c20["active_roll_deg_50pct"] < c20["passive_roll_deg"]
    assert c20["peak_force_50pct"] < 0.6 * c20["peak_force_100pct"]


def test_full_vehicle_ride_improves_by_at_least_25_percent(table):
    r = table["ride"]
    assert r["reduction_pct"] >= 25.0
    assert r["hardest_rms_force"] < r["rms_rating"]
    assert r["hardest_peak_force"] < 5000.0
    assert 0.0 <= r["fraction_above_2kN"] <= r["fraction_above_rms_rating"] <= 1.0
    assert r["paper_reduction_pct"] == 32.0


def test_drive_roll_reduction_with_full_cancellation(table):
    d = table["drive"]
    assert d["mean_speed"] == pytest.approx(22.0, rel=0.05)
    assert d["rms_roll_passive_deg"] > 0.8
    assert d["rms_roll_active_deg"] < 0.3 * d["rms_roll_passive_deg"]
    assert d["reduction_pct"] > 70.0


def test_table_keys(table):
    """The table's entries (how long it takes to make: ``paper_full_vehicle_s``, bench)."""
    for key in ("reduction_pct", "hardest_rms_force", "hardest_peak_force",
                "fraction_above_2kN", "fraction_above_rms_rating"):
        assert key in table["ride"]
    for c in table["step_steer"]:
        for key in ("speed", "steer_deg", "passive_roll_deg", "peak_force_100pct",
                    "peak_force_50pct", "active_roll_deg_100pct"):
            assert key in c
    for key in ("rms_roll_passive_deg", "rms_roll_active_deg", "reduction_pct"):
        assert key in table["drive"]
    assert table["runtime_s"] > 0.0  # reported with the table
