"""Zenoh configuration: loopback-only, scouting-off defaults; explicit files; clear errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from learig.errors import ConfigError
from learig.telemetry.config import ROLES, default_config, describe, endpoints, load_config

LAB = Path(__file__).parents[1] / "src" / "learig" / "data" / "zenoh-lab.json5"


def _loopback_only(eps: list[str]) -> bool:
    return all(e.startswith("tcp/127.0.0.1:") for e in eps)


@pytest.mark.parametrize("role", ROLES)
def test_default_config_has_scouting_off_and_only_loopback_endpoints(role):
    cfg = default_config(role)  # the config Zenoh itself parsed
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False
    assert json.loads(cfg.get_json("scouting/gossip/enabled")) is False
    assert json.loads(cfg.get_json("adminspace/enabled")) is False
    eps = endpoints(cfg)
    assert _loopback_only(eps["listen"]) and _loopback_only(eps["connect"])
    mode = json.loads(cfg.get_json("mode"))
    if role == "hub":
        assert (mode, eps) == ("peer", {"listen": ["tcp/127.0.0.1:7447"], "connect": []})
    elif role == "monitor":
        assert (mode, eps) == ("peer", {"listen": [], "connect": ["tcp/127.0.0.1:7447"]})
    else:
        assert (mode, eps) == ("client", {"listen": [], "connect": ["tcp/127.0.0.1:7447"]})


def test_port_override_and_describe():
    cfg = default_config("hub", port=17999)
    assert endpoints(cfg)["listen"] == ["tcp/127.0.0.1:17999"]
    assert describe(cfg) == "zenoh peer; listen tcp/127.0.0.1:17999; connect none"


def test_unknown_role_is_a_config_error():
    with pytest.raises(ConfigError, match="role"):
        default_config("router")


def test_shipped_lab_example_loads_and_is_safe_as_shipped():
    cfg = load_config(LAB)
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False
    assert json.loads(cfg.get_json("scouting/gossip/enabled")) is False
    assert endpoints(cfg) == {"listen": [], "connect": ["tcp/127.0.0.1:7447"]}
    text = LAB.read_text()
    assert "tls/" in text and "root_ca_certificate" in text  # documents the lab setup


def test_malformed_file_is_a_config_error_naming_the_file(tmp_path):
    bad = tmp_path / "zenoh.json5"
    bad.write_text("{ mode: 'peer', listen: { endpoints: [ }")
    with pytest.raises(ConfigError) as err:
        load_config(bad)
    assert str(bad) in str(err.value) and "not a valid Zenoh config" in str(err.value)
    bad.write_text("{ mode: 'teapot' }")
    with pytest.raises(ConfigError, match="not a valid Zenoh config"):
        load_config(bad)


def test_missing_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "nope.json5")


def test_zenoh_config_env_var_is_used(tmp_path, monkeypatch):
    f = tmp_path / "z.json5"
    f.write_text('{mode: "peer", connect: {endpoints: ["tcp/127.0.0.1:17001"]},'
                 ' scouting: {multicast: {enabled: false}, gossip: {enabled: false}}}')
    monkeypatch.setenv("ZENOH_CONFIG", str(f))
    assert endpoints(load_config())["connect"] == ["tcp/127.0.0.1:17001"]
    monkeypatch.delenv("ZENOH_CONFIG")
    assert endpoints(load_config())["connect"] == ["tcp/127.0.0.1:7447"]


def test_cli_reports_a_bad_config_file_without_traceback(tmp_path):
    import subprocess
    import sys

    bad = tmp_path / "bad.json5"
    bad.write_text("{{{")
    r = subprocess.run([sys.executable, "-m", "learig", "monitor", "--once", "--zenoh-config",
                        str(bad)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and str(bad) in r.stderr and "Traceback" not in r.stderr
