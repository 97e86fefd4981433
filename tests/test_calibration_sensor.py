"""``learig calibrate sensor`` recovers an injected displacement-sensor offset and gain."""

from __future__ import annotations

import numpy as np
import pytest

from learig.calibration import records, sensor
from learig.errors import DesignError
from learig.rig import cli

OFFSETS = (0.002, -0.0015, 0.0, 0.0004)  # m
GAINS = (1.01, 0.98, 1.0, 1.003)


def test_injected_offset_and_gain_are_recovered(tmp_path, capsys):
    out = tmp_path / "sensor.json"
    rc = cli.main(["calibrate", "sensor", "--duration", "1.5", "--out", str(out),
                   "--inject-sensor-offset", ",".join(map(str, OFFSETS)),
                   "--inject-sensor-gain", ",".join(map(str, GAINS))])
    assert rc == 0
    rec = records.load_record(out, rig_id="rig0", routine="sensor")
    for c, o, g in zip(sensor.CORNERS, OFFSETS, GAINS, strict=True):
        f = rec.payload["corners"][c]
        assert f["offset"] == pytest.approx(o, abs=sensor.TOLERANCE["offset"])
        assert f["gain"] == pytest.approx(g, abs=sensor.TOLERANCE["gain"])
        assert f["reference_max"] - f["reference_min"] > 0.01  # swept > 10 mm
    assert rec.valid_until is not None and rec.settings["injected"]
    data = np.load(out.with_suffix(".npz"))
    assert rec.data_sha256 == records.arrays_sha256({k: data[k] for k in data.files})
    assert "<svg" in out.with_suffix(".html").read_text()
    assert "FL: offset +" in capsys.readouterr().out


def test_fit_sensor_is_least_squares_and_refuses_no_range():
    r = np.linspace(-0.03, 0.03, 200)
    f = sensor.fit_sensor(r, 0.99 * r + 1e-4)
    assert (f.gain, f.offset) == (pytest.approx(0.99), pytest.approx(1e-4))
    with pytest.raises(DesignError, match="over >= 1 mm"):
        sensor.fit_sensor(np.zeros(50), np.zeros(50))


def test_pairing_by_tick():
    r, m = sensor.pair_by_tick([3, 4, 5], [30.0, 40.0, 50.0], [1, 2, 3, 4], [1.0, 2.0, 3.0, 4.0])
    assert list(r) == [3.0, 4.0] and list(m) == [30.0, 40.0]


def test_injections_need_the_emulated_drive(capsys):
    rc = cli.main(["calibrate", "sensor", "--dut", "external", "--inject-sensor-offset",
                   "0.001"])
    assert rc == 2
    assert "injections need --dut emulated" in capsys.readouterr().err
