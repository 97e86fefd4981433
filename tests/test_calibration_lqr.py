"""``learig calibrate lqr``: the record reproduces, and its gains are the ones the drive runs."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from learig.calibration import lqr_design, records
from learig.calibration import paper_full_vehicle as pfv
from learig.drivers.emulated import EmulatedDrive, default_gains, load_gain_file
from learig.errors import CalibrationError, ConfigError
from learig.plant_rt.params import load_params
from learig.rig import cli
from learig.rig.commands import drive as drive_cmd

SHIPPED = records.shipped_record(lqr_design.RECORD_NAME)


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    """One fresh ``learig calibrate lqr --out X`` (design_ride front and rear, ~7 s)."""
    out = tmp_path_factory.mktemp("lqr") / "gains.json"
    assert cli.main(["calibrate", "lqr", "--out", str(out)]) == 0
    return out


def _gains(path):
    return lqr_design.gains_from_payload(records.load_record(path).payload, str(path))


def test_fresh_design_reproduces_the_shipped_record(fresh):
    new, old = records.load_record(fresh), records.load_record(SHIPPED, routine="lqr")
    assert new.data_sha256 == old.data_sha256  # same parameters and road
    assert new.payload["params_sha256"] == old.payload["params_sha256"]
    assert new.settings == old.settings
    for axle in ("front", "rear"):
        a, b = new.payload["gains"][axle], old.payload["gains"][axle]
        assert a["n_delay"] == b["n_delay"] and a["dt"] == b["dt"]
        np.testing.assert_allclose(a["K"], b["K"], rtol=1e-6, atol=1e-9)
        assert a["alpha"] == pytest.approx(b["alpha"], rel=1e-6)
        assert a["beta"] == pytest.approx(b["beta"], rel=1e-6)
    for k in ("front", "rear", "front_share"):
        assert new.payload["roll"][k] == pytest.approx(old.payload["roll"][k], rel=1e-6)
    assert fresh.with_suffix(".html").read_text().count("<svg") >= 1


def test_weights_are_tuned_to_passive_rms(fresh):
    p = records.load_record(fresh).payload
    for axle in ("front", "rear"):
        pas, act = p["predicted"][axle]["passive"], p["predicted"][axle]["delay_aware"]
        # the paper's tuning: active RMS x1, x2 at passive (or below, where slack)
        assert act["rms_x1"] == pytest.approx(pas["rms_x1"], rel=0.006)
        assert act["rms_x2"] <= pas["rms_x2"] * 1.006
        assert act["rms_body_accel"] < pas["rms_body_accel"]


def test_drive_started_with_the_record_runs_exactly_its_gains(fresh):
    parser = cli.build_parser()
    args = parser.parse_args(["drive", "--gains", str(fresh)])
    params = load_params(args.params)
    drive = EmulatedDrive(params, drive_cmd._gains(args.gains, params))
    want = _gains(fresh)
    for c, ctl in drive.controllers.items():
        g = want["front" if c.startswith("F") else "rear"]
        assert np.array_equal(ctl.gain.K, g.K)
        assert (ctl.gain.alpha, ctl.gain.beta, ctl.gain.n_delay) == (g.alpha, g.beta, g.n_delay)


def test_default_drive_and_paper_run_the_shipped_record():
    want = _gains(SHIPPED)
    params = load_params()
    drive = EmulatedDrive(params)
    for c, ctl in drive.controllers.items():
        assert np.array_equal(ctl.gain.K, want["front" if c.startswith("F") else "rear"].K)
    for axle, g in pfv.ride_gains(params).items():
        assert np.array_equal(g.K, want[axle].K)
    # the roll gains the drive derives equal the record's (eq 11 from those ride gains)
    roll = records.load_record(SHIPPED).payload["roll"]
    assert drive.roll_gain.front == pytest.approx(roll["front"], rel=1e-9)
    assert drive.roll_gain.rear == pytest.approx(roll["rear"], rel=1e-9)


def test_other_parameters_get_the_records_weights_redesigned():
    params = load_params()
    slow = dataclasses.replace(params, actuator=dataclasses.replace(params.actuator,
                                                                    delay=0.015))
    g = default_gains(slow)
    stored = _gains(SHIPPED)
    for axle in ("front", "rear"):
        assert g[axle].n_delay == 15 and g[axle].alpha == stored[axle].alpha
        assert g[axle].beta == stored[axle].beta


def test_a_hand_edited_gain_record_is_refused_by_the_drive(tmp_path):
    d = json.loads(SHIPPED.read_text())
    d["payload"]["gains"]["front"]["K"][0] *= 1.1
    bad = tmp_path / "edited.json"
    bad.write_text(json.dumps(d))
    with pytest.raises(CalibrationError, match=r"edited\.json: content_sha256"):
        load_gain_file(bad)
    with pytest.raises(ConfigError):  # CalibrationError is a ConfigError for old callers
        lqr_design.active_record(bad)
