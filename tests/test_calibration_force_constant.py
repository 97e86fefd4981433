"""``learig calibrate force-constant`` recovers an injected force constant (Figure 2 fit)."""

from __future__ import annotations

import numpy as np
import pytest

from learig.calibration import force_constant as fc
from learig.calibration import records
from learig.rig import cli


def test_injected_force_constant_is_recovered(tmp_path, capsys):
    out = tmp_path / "fc"
    rc = cli.main(["calibrate", "force-constant", "--step", "500", "--hold", "0.1",
                   "--inject-force-constant", "87.5", "--out", str(out)])
    assert rc == 0
    rec = records.load_record(out / "force_constant.json", rig_id="rig0")
    assert rec.payload["force_constant"] == pytest.approx(87.5, rel=fc.TOLERANCE)
    for f in rec.payload["corners"].values():
        assert f["force_constant"] == pytest.approx(87.5, rel=fc.TOLERANCE)
        assert abs(f["intercept"]) < 2.0  # N
        # the emulated thrust is exactly linear: no onset within the sweep
        assert f["onset_current"] is None
        assert f["max_current"] == pytest.approx(5000 / 87.5, rel=0.01)
    assert "<svg" in (out / "force_constant.html").read_text()
    assert "onset of non-linearity none in sweep" in capsys.readouterr().out


def test_onset_of_saturation_is_found_and_excluded():
    i = np.repeat(np.linspace(-60, 60, 49), 5)
    f = fc.saturating_thrust(i, 100.0, 40.0, 0.5)
    fit = fc.fit_force_constant(i, f)
    assert fit.force_constant == pytest.approx(100.0, rel=1e-6)
    # 2 % departure from the line comes at 40 / (1 - 0.02 / 0.5) = 41.7 A; the sweep's
    # 2.5 A steps put the first level past it at 42.5 A
    assert fit.onset_current == pytest.approx(42.5)
    assert fit.fit_current < fit.onset_current


def test_sweep_levels():
    assert fc.sweep_levels(1000, 500) == [0.0, 500.0, 1000.0, -500.0, -1000.0, 0.0]
