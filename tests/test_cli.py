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


def test_paper_json_is_consistent_with_its_own_gains(paper_json):
    """Anyone can recompute the delay-free gain from the printed parameters."""
    import numpy as np

    from learig.calibration.lqr import design_delay_free
    from learig.plant_rt.params import QuarterCarParams

    qc = paper_json["quarter_car"]
    p = qc["params"]
    g = design_delay_free(
        QuarterCarParams(p["sprung_mass"], p["unsprung_mass"], p["spring_rate"], p["damping"],
                         p["tyre_rate"]),
        qc["alpha"], qc["beta"])
    assert np.allclose(g.K, qc["gain_delay_free"], rtol=1e-6)
    assert qc["accel_ratio"] == pytest.approx(
        qc["active"]["rms_body_accel"] / qc["passive"]["rms_body_accel"])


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
    assert codec["unit"] == "us" and codec["median"] > 0 and codec["target"] == 10.0
    assert codec["ratio"] == pytest.approx(codec["target"] / codec["median"])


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
