"""Manoeuvres: step steer, sine, registry, synthetic B-road drive, CSV drives."""

from __future__ import annotations

import math

import numpy as np
import pytest

from learig.calibration.tyre_fit import load_fit
from learig.errors import ParameterError
from learig.plant_rt.manoeuvre_io import format_drive_csv, load_drive_csv, parse_drive_csv
from learig.plant_rt.params import load_params
from learig.plant_rt.physics import vehicle as vh
from learig.plant_rt.physics.manoeuvres import (
    RecordedDrive,
    SineSteer,
    StepSteer,
    make_manoeuvre,
    synthetic_b_road_drive,
)
from learig.plant_rt.vehicle_sim import simulate


@pytest.fixture(scope="module")
def car():
    t = load_fit().tyres()
    return vh.FullVehicle(load_params(), t[0], tyre_rear=t[1])


def test_step_steer_ramps_and_holds():
    m = StepSteer(20.0, 0.03, start=0.5, ramp_time=0.1)
    assert m.steering(0.5) == 0.0
    assert m.steering(0.55) == pytest.approx(0.015)
    assert m.steering(3.0) == 0.03


def test_step_steer_holds_the_speed(car):
    run = simulate(car, StepSteer(30.0, math.radians(2.0), duration=5.0))
    assert run.state[-1, vh.IU] == pytest.approx(30.0, abs=0.1)


def test_sine_steer_swings_the_car_both_ways(car):
    run = simulate(car, SineSteer(20.0, math.radians(1.0), 0.5, cycles=2))
    assert run.roll.max() > 0.005 and run.roll.min() < -0.005


def test_registry_names_the_known_manoeuvres():
    assert isinstance(make_manoeuvre("step_steer", speed=20.0, steer=0.01), StepSteer)
    with pytest.raises(ParameterError, match="known"):
        make_manoeuvre("slalom")


def test_synthetic_b_road_drive_has_corners_at_22_m_s():
    d = synthetic_b_road_drive(120.0, 22.0, seed=3)
    assert d.mean_speed == pytest.approx(22.0, rel=0.03)
    assert d.duration == pytest.approx(120.0, rel=0.02)
    ay = d.speed**2 * np.abs(d.curvature)
    assert 3.0 < ay.max() <= 4.0 + 1e-9
    assert np.any(d.curvature > 1 / 300) and np.any(d.curvature < -1 / 300)
    again = synthetic_b_road_drive(120.0, 22.0, seed=3)
    np.testing.assert_array_equal(d.curvature, again.curvature)


def test_csv_round_trip_and_replay(tmp_path, car):
    t = np.linspace(0.0, 4.0, 81)
    steer = np.radians(1.5) * (t > 1.0)
    ws = np.full((t.size, 4), 20.0)
    drive = RecordedDrive(t, steer, ws)
    path = tmp_path / "drive.csv"
    path.write_text("# logged drive\n" + format_drive_csv(drive), encoding="utf-8")
    back = load_drive_csv(path)
    np.testing.assert_allclose(back.steer, steer, atol=1e-8)
    np.testing.assert_allclose(back.wheel_speeds, ws)
    run = simulate(car, back)
    assert run.state.shape[0] == 4000
    assert math.degrees(run.roll[-1]) > 0.5


def test_csv_hand_wheel_column_uses_the_steering_ratio():
    text = ("time_s,handwheel_deg,wheel_fl_mps,wheel_fr_mps,wheel_rl_mps,wheel_rr_mps\n"
            "0,32,20,20,20,20\n1,32,20,20,20,20\n")
    d = parse_drive_csv(text, steering_ratio=16.0)
    assert d.steer[0] == pytest.approx(math.radians(2.0))


@pytest.mark.parametrize(("text", "field"), [
    ("time_s,steer_deg,wheel_fl_mps\n0,1,2\n", "wheel_fr_mps"),
    ("time_s,wheel_fl_mps,wheel_fr_mps,wheel_rl_mps,wheel_rr_mps\n0,1,1,1,1\n", "steer"),
    ("time_s,steer_deg,wheel_fl_mps,wheel_fr_mps,wheel_rl_mps,wheel_rr_mps\n"
     "0,1,1,1,1,x\n1,1,1,1,1,1\n", "wheel_rr_mps"),
    ("time_s,steer_deg,wheel_fl_mps,wheel_fr_mps,wheel_rl_mps,wheel_rr_mps\n"
     "1,1,1,1,1,1\n0,1,1,1,1,1\n", "time_s"),
])
def test_csv_errors_name_the_field(text, field):
    with pytest.raises(ParameterError, match=field):
        parse_drive_csv(text, "log.csv")


@pytest.mark.parametrize("module", ["tyre", "vehicle", "manoeuvres"])
def test_physics_modules_are_io_free(module):
    import ast
    import importlib

    mod = importlib.import_module(f"learig.plant_rt.physics.{module}")
    with open(mod.__file__, encoding="utf-8") as fh:
        tree = ast.parse(fh.read())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module.split(".")[0])
        elif isinstance(node, ast.Call) and getattr(node.func, "id", "") == "open":
            names.add("open()")
    assert not names & {"can", "cantools", "zenoh", "mcap", "csv", "io", "pathlib", "open()",
                        "yaml", "socket"}
