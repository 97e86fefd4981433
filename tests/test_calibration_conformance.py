"""``learig calibrate conformance``: delay and bandwidth of a recorded drive are recovered."""

from __future__ import annotations

import math

import numpy as np
import pytest

from learig.calibration import canlog, conformance, records
from learig.logs.writer import EvidenceWriter
from learig.rig import cli


@pytest.fixture(scope="module")
def slow_drive_log(tmp_path_factory):
    """The CI's "recorded real drive": an emulated drive with 15 ms and 60 Hz, logged."""
    out = tmp_path_factory.mktemp("conf") / "made.json"
    rc = cli.main(["calibrate", "conformance", "--duration", "1.5", "--out", str(out),
                   "--inject-actuator-delay", "0.015", "--inject-bandwidth", "60"])
    assert rc == 1  # not conformant with the default emulator (10 ms, 100 Hz)
    return out.with_name("made_drive.log"), out


def _check(record):
    for r in record.payload["corners"].values():
        assert r["fit"]["delay"] == pytest.approx(0.015, abs=conformance.FIT_TOLERANCE["delay"])
        assert r["fit"]["bandwidth"] == pytest.approx(
            60.0, rel=conformance.FIT_TOLERANCE["bandwidth"])
        assert r["fit"]["gain"] == pytest.approx(1.0, abs=0.01)
        assert r["force_error_relative"] > conformance.TOLERANCE["force_error"]
    assert record.payload["conformant"] is False


def test_delay_and_bandwidth_of_the_recorded_drive_are_recovered(slow_drive_log, tmp_path):
    log, made = slow_drive_log
    _check(records.load_record(made))
    # the same log analysed on its own (the rig's real-drive workflow: --log FILE)
    out = tmp_path / "c.json"
    assert cli.main(["calibrate", "conformance", "--log", str(log), "--out", str(out)]) == 1
    rec = records.load_record(out)
    _check(rec)
    assert rec.data_sha256 == records.sha256_hex(log.read_bytes())
    assert "NOT CONFORMANT" in out.with_suffix(".html").read_text()


def test_an_mcap_evidence_file_is_read_too(slow_drive_log, tmp_path):
    frames = canlog.read_frames(slow_drive_log[0])
    mcap = tmp_path / "run.mcap"
    with EvidenceWriter(mcap) as ev:
        for t, d, i, data in frames:
            ev.write_can(round(t * 1e9), i, data, direction=d, is_fd=True)
    out = tmp_path / "m.json"
    assert cli.main(["calibrate", "conformance", "--log", str(mcap), "--out", str(out)]) == 1
    _check(records.load_record(out))


def test_the_default_emulated_drive_is_conformant(tmp_path):
    out = tmp_path / "ok.json"
    assert cli.main(["calibrate", "conformance", "--duration", "1.0", "--out", str(out)]) == 0
    rec = records.load_record(out)
    assert rec.payload["conformant"] is True
    for r in rec.payload["corners"].values():
        assert r["fit"]["delay"] == pytest.approx(0.010, abs=1e-4)
        assert r["force_error_relative"] < 1e-3


def test_fit_recovers_a_fractional_continuous_delay():
    # continuous first-order lag with a 12.4 ms dead time, sampled at 1 kHz (ZOH input)
    dt, tau, delay = 1e-3, 1 / (2 * math.pi * 80.0), 0.0124
    steps = conformance.stimulus(2.0, 2000.0, 0.02, 0.08, seed=3)
    t = np.arange(0.0, 2.0, dt)
    idx = np.searchsorted([s for s, _ in steps], t, side="right") - 1
    u = np.array([steps[j][1][0] for j in idx])
    fine = 100
    tf = np.arange(0.0, 2.0, dt / fine)
    # the emulator's convention: command k acts over [k dt, (k+1) dt) after the delay,
    # the force reported in step k is the one at (k+1) dt
    uf = u[np.clip(np.floor((tf - delay) / dt).astype(int), 0, None)]
    uf[tf < delay] = 0.0
    a = math.exp(-dt / fine / tau)
    y = np.empty_like(tf)
    acc = 0.0
    for k, v in enumerate(uf):
        acc = a * acc + (1 - a) * v
        y[k] = acc
    fit = conformance.fit_fopdt(u, y[fine - 1::fine], dt)
    assert fit.delay == pytest.approx(delay, abs=0.25e-3)
    assert fit.bandwidth == pytest.approx(80.0, rel=0.03)
