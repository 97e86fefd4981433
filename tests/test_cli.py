"""The command line as a user runs it (subprocesses of the installed entry point)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


def learig(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "learig", *args], capture_output=True,
                          text=True, check=check, timeout=300)


@pytest.fixture(scope="module")
def paper_json():
    return json.loads(learig("paper", "--json").stdout)


def test_paper_json_has_the_documented_keys(paper_json):
    qc = paper_json["quarter_car"]
    for key in ("sprung_mass", "unsprung_mass", "spring_rate", "tyre_rate"):
        assert qc["params"][key] > 0
    assert qc["params"]["spring_rate"] == 30000.0 and qc["params"]["tyre_rate"] == 180000.0
    assert qc["alpha"] > 0 and qc["beta"] > 0
    assert len(qc["gain_delay_free"]) == 4
    design = qc["delay_aware_design"]
    assert len(qc["gain_delay_aware"]) == 4 + 1 + design["n_delay"] + (design["level_hz"] > 0)
    # Levelled: the corner keeps at least the production spring's static stiffness.
    assert qc["params"]["spring_rate"] + design["static_stiffness"][1] >= \
        0.99 * qc["passive_params"]["spring_rate"]
    for mode in ("passive", "active"):
        for key in ("rms_x1", "rms_x2", "rms_body_accel"):
            assert qc[mode][key] > 0
    assert qc["active"]["peak_force"] > qc["active"]["rms_force"] > 0
    assert paper_json["spring"]["optimal_rate"] > 0
    assert [r["name"] for r in paper_json["spring"]["table3"]] == [
        "passive", "optimal spring", "selected spring"]


def test_paper_json_gain_is_the_lqr_of_its_parameters(paper_json):
    """Anyone can recompute the delay-free gain from the printed parameters: the paper's
    LQR (eq 8, 9) on the quarter car, both written out here from their equations and
    solved with SciPy's Riccati solver, not with learig's design code."""
    import numpy as np
    from scipy.linalg import solve_continuous_are

    qc = paper_json["quarter_car"]
    p = qc["params"]
    mb, mw, ks, bs, kt = (p["sprung_mass"], p["unsprung_mass"], p["spring_rate"],
                          p["damping"], p["tyre_rate"])
    # x1 = z_w - z_r, x2 = z_b - z_w, x3 = dz_w/dt, x4 = dz_b/dt; F extends the strut;
    # the tyre has no damping (Table 1)
    A = np.array([[0.0, 0.0, 1.0, 0.0],
                  [0.0, 0.0, -1.0, 1.0],
                  [-kt / mw, ks / mw, -bs / mw, bs / mw],
                  [0.0, -ks / mb, bs / mb, -bs / mb]])
    B = np.array([[0.0], [0.0], [-1.0 / mw], [1.0 / mb]])
    # J = int alpha x1^2 + beta x2^2 + (dx4/dt)^2 dt with dx4/dt = c x + F / mb
    c, d = A[3], 1.0 / mb
    Q = np.diag([qc["alpha"], qc["beta"], 0.0, 0.0]) + np.outer(c, c)
    N = (c * d)[:, None]
    R = np.array([[d * d]])
    P = solve_continuous_are(A, B, Q, R, s=N)
    K = np.linalg.solve(R, B.T @ P + N.T).ravel()
    assert np.allclose(qc["gain_delay_free"], K, rtol=1e-6)
    # the paper's k2 (section 5.2), which works against the 30 N/mm spring
    assert qc["gain_delay_free"][1] == pytest.approx(-29700.0, rel=0.01)


def test_paper_json_active_improves_on_passive(paper_json):
    """The paper's claims for the quarter car (section 5.2): the active system lowers the
    RMS body acceleration, with RMS x1 kept at the passive level (alpha's tuning) and x2
    not above it."""
    qc = paper_json["quarter_car"]
    passive, active = qc["passive"], qc["active"]
    assert active["rms_body_accel"] < 0.8 * passive["rms_body_accel"]
    assert 0.0 < qc["accel_ratio"] < 0.8
    assert active["rms_x1"] == pytest.approx(passive["rms_x1"], rel=0.01)
    assert active["rms_x2"] <= 1.01 * passive["rms_x2"]


def test_paper_table_prints_paper_beside_ours(paper_json):
    # The text table of `learig paper` is format_table of the same object (one run).
    from learig.rig.paper import format_table

    out = format_table(paper_json)
    assert "paper" in out.splitlines()[0] and "learig" in out.splitlines()[0]
    assert "full vehicle" in out and "step steer 2 deg at 40 m/s: passive roll" in out
    assert "-29700 N/m" in out  # the paper's k2 printed beside ours
    assert "optimal spring rate" in out


def test_bad_parameter_file_is_a_clear_error(tmp_path):
    bad = tmp_path / "car.yaml"
    bad.write_text("vehicle: {}\n")
    r = learig("paper", "--params", str(bad), check=False)
    assert r.returncode == 2
    assert str(bad) in r.stderr and "vehicle.total_mass" in r.stderr and "missing" in r.stderr
    assert "Traceback" not in r.stderr


def test_bench_json_interface():
    r = learig("bench", "--json", "--suite", "can", "--repeat", "1")
    figures = json.loads(r.stdout)
    codec = figures["can_codec_frame_us"]
    assert codec["unit"] == "us" and codec["target"] == 10.0 and "ratio" in codec
    assert 0 < codec["median"] <= codec["max"]


def test_rig_options_reach_the_rig_config():
    import argparse

    from learig.rig.api import RigConfig
    from learig.rig.commands.run import add_rig_options, rig_config

    p = argparse.ArgumentParser()
    add_rig_options(p)
    cfg = rig_config(p.parse_args(["--clock", "realtime", "--cpu", "3", "--spin-us", "1000",
                                   "--seed", "7", "--no-warm-up"]))
    assert (cfg.clock, cfg.cpu, cfg.spin_us, cfg.seed, cfg.warm_up) == (
        "realtime", 3, 1000.0, 7, False)
    cfg = rig_config(p.parse_args([]))
    assert (cfg.clock, cfg.cpu, cfg.spin_us, cfg.warm_up) == ("virtual", None, 300.0, True)
    assert cfg == RigConfig()  # the command line's defaults are the API's
