"""The bus factory, the bus monitor, and log decoding, on real python-can buses and files."""

from __future__ import annotations

import json
import logging
import os
import re
import subprocess
import sys
import time

import can
import pytest

from learig.drivers.bus import (
    DEFAULT_UDP_GROUP,
    BusMonitor,
    bus_config,
    data_frame,
    describe_error_frame,
    open_bus,
    parse_bus_spec,
    python_can_config,
)
from learig.drivers.database import load_database
from learig.drivers.logdecode import decode_messages, read_log
from learig.drivers.rigside import RigSide, corner_map, strut_state_values
from learig.errors import BusError

RDB = load_database()


def test_specs_parse_to_python_can_arguments():
    assert parse_bus_spec("virtual") == {"interface": "virtual", "channel": "learig"}
    assert parse_bus_spec("socketcan:vcan0") == {"interface": "socketcan", "channel": "vcan0"}
    assert bus_config("udp_multicast") == {"interface": "udp_multicast",
                                           "channel": DEFAULT_UDP_GROUP, "fd": True,
                                           "hop_limit": 1}
    cfg = bus_config({"interface": "socketcan", "channel": "can0", "bitrate": 1_000_000,
                      "data_bitrate": 5_000_000})
    assert cfg == {"interface": "socketcan", "channel": "can0", "fd": True}
    with pytest.raises(BusError, match="unknown interface 'pcan'"):
        parse_bus_spec("pcan:1")
    with pytest.raises(BusError, match="socketcan needs an interface"):
        parse_bus_spec("socketcan")


def test_python_can_configuration_from_the_environment(monkeypatch, tmp_path):
    monkeypatch.setattr(can, "rc", {})
    monkeypatch.setenv("HOME", str(tmp_path))  # no ~/.canrc
    for var in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_CONFIG", "CAN_BITRATE"):
        monkeypatch.delenv(var, raising=False)
    assert python_can_config(str(tmp_path / "none.conf")) == {"interface": "virtual",
                                                               "channel": "learig"}
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", "from-env")
    cfg = python_can_config(str(tmp_path / "none.conf"))
    assert cfg["interface"] == "virtual" and cfg["channel"] == "from-env"
    conf = tmp_path / "can.conf"
    conf.write_text("[default]\ninterface = virtual\nchannel = from-file\n")
    monkeypatch.delenv("CAN_INTERFACE")
    monkeypatch.delenv("CAN_CHANNEL")
    assert python_can_config(str(conf))["channel"] == "from-file"


def test_virtual_buses_carry_fd_frames_between_endpoints():
    with open_bus("virtual:t-carry") as a, open_bus("virtual:t-carry") as b:
        rig = RigSide(RDB)
        fid, data = rig.frame("StrutState", strut_state_values(7, corner_map(0.01),
                                                               corner_map(-0.2)))
        a.send(can.Message(arbitration_id=fid, data=data, is_fd=True, is_extended_id=False))
        msg = b.recv(1.0)
        assert msg is not None and msg.is_fd and bytes(msg.data) == data
        assert RDB["StrutState"].message.decode(msg.data)["StrutDisp_FL"] == pytest.approx(0.01)


@pytest.mark.parametrize("fd", [True, False])
def test_data_frame_is_the_keyword_built_message(fd):
    # data_frame passes python-can's Message arguments by position: a reordered
    # signature in a python-can release must fail here, not mislabel frames.
    data = bytes(range(24 if fd else 8))
    got = data_frame(0x123, data, fd)
    want = can.Message(arbitration_id=0x123, data=data, is_extended_id=False, is_fd=fd,
                       bitrate_switch=fd)
    fields = ("timestamp", "arbitration_id", "is_extended_id", "is_remote_frame",
              "is_error_frame", "channel", "dlc", "data", "is_fd", "is_rx", "bitrate_switch",
              "error_state_indicator")
    assert {f: getattr(got, f) for f in fields} == {f: getattr(want, f) for f in fields}
    assert got.equals(want) and got.dlc == len(data) and isinstance(got.data, bytearray)


def test_error_frames_and_bus_off_are_logged_not_swallowed(caplog):
    with open_bus("virtual:t-err") as a, open_bus("virtual:t-err") as b:
        mon = BusMonitor(b)
        a.send(can.Message(arbitration_id=0x004, is_error_frame=True,
                           data=bytes([0, 0x10, 0, 0, 0, 0, 0, 0])))
        a.send(can.Message(arbitration_id=0x040, is_error_frame=True, data=bytes(8)))
        a.send(can.Message(arbitration_id=0x100, data=bytes(8), is_extended_id=False))
        with caplog.at_level(logging.WARNING, logger="learig.drivers.bus"):
            data = []
            for _ in range(50):
                data += mon.drain()
                if mon.error_frames == 2 and data:
                    break
    assert [m.arbitration_id for m in data] == [0x100]  # error frames are not data
    assert mon.error_frames == 2
    text = caplog.text
    assert "controller problem, RX passive" in text
    assert "bus off" in text
    assert mon.state_changes == [(can.BusState.ACTIVE, can.BusState.PASSIVE),
                                 (can.BusState.PASSIVE, can.BusState.ERROR)]
    assert "PASSIVE -> ERROR" in text


def test_describe_error_frame():
    msg = can.Message(arbitration_id=0x020 | 0x080, is_error_frame=True, data=bytes(8))
    assert describe_error_frame(msg) == "no ACK on transmission, bus error"


def _traffic(n=30):
    """Protected StrutState frames, one corrupted, plus an unknown id."""
    rig = RigSide(RDB)
    out = []
    for k in range(n):
        fid, data = rig.frame("StrutState", strut_state_values(k, corner_map(k * 1e-4),
                                                               corner_map(0.0)))
        if k == 20:
            data = bytes([data[0] ^ 1]) + data[1:]
        out.append(can.Message(timestamp=1.0 + k * 1e-3, arbitration_id=fid, data=data,
                               is_fd=True, bitrate_switch=True, is_extended_id=False,
                               channel=0))
    out.append(can.Message(timestamp=2.0, arbitration_id=0x7FF, data=bytes(8),
                           is_extended_id=False, channel=0))
    return out


@pytest.mark.parametrize("suffix", [".asc", ".blf", ".log"])
def test_log_files_decode_into_signals_with_e2e_status(tmp_path, suffix):
    path = tmp_path / f"run{suffix}"
    with can.Logger(str(path)) as log:
        for msg in _traffic():
            log.on_message_received(msg)
    frames = list(decode_messages(RDB, read_log(path)))
    strut = [f for f in frames if f.name == "StrutState"]
    assert len(strut) == 30
    assert strut[10].signals["StrutDisp_FL"] == pytest.approx(10e-4)
    assert strut[0].e2e == "INITIAL" and strut[1].e2e == "OK"
    assert strut[20].e2e == "ERROR" and strut[21].e2e == "OK_SOME_LOST"  # max delta 3
    assert frames[-1].name == "" and "not in DBC" in frames[-1].as_text()


def test_decode_cli(tmp_path):
    path = tmp_path / "run.asc"
    with can.Logger(str(path)) as log:
        for msg in _traffic(5):
            log.on_message_received(msg)
    out = subprocess.run([sys.executable, "-m", "learig", "can", "decode", str(path),
                          "--json", "--message", "StrutState"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    rows = [json.loads(line) for line in out.stdout.splitlines()]
    assert len(rows) == 5 and {r["name"] for r in rows} == {"StrutState"}
    assert rows[3]["signals"]["StrutDisp_FL"] == pytest.approx(3e-4)
    text = subprocess.run([sys.executable, "-m", "learig", "can", "decode", str(path)],
                          capture_output=True, text=True, timeout=120)
    assert "StrutState [OK]" in text.stdout and "StrutDisp_FL=0.0003" in text.stdout
    (tmp_path / "run.xyz").write_text("?")
    bad = subprocess.run([sys.executable, "-m", "learig", "can", "decode",
                          str(tmp_path / "run.xyz")], capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 2 and "unknown log format" in bad.stderr


def _vcan() -> bool:
    from pathlib import Path

    return Path("/sys/class/net/vcan0").exists()


# Without vcan0 the socketcan case skips, unless LEARIG_REQUIRE_VCAN=1 (what
# scripts/test-socketcan sets in its UML guest): then it runs, and fails.
_REQUIRE_VCAN = os.environ.get("LEARIG_REQUIRE_VCAN") == "1"


@pytest.mark.parametrize("spec", [
    "virtual:t-suite",
    pytest.param("socketcan:vcan0", marks=[pytest.mark.elsewhere_in_ci, pytest.mark.skipif(
        not (_vcan() or _REQUIRE_VCAN),
        reason="no vcan0 (ip link add dev vcan0 type vcan; mtu 72; up; or "
        "scripts/test-socketcan)")]),
])
def test_bus_suite_fd_frames_round_trip_with_e2e(spec):
    """The same exchange on every interface there is (udp_multicast: see test_can_netns)."""
    from learig.drivers.endpoint import RxEndpoint, TxEndpoint

    if spec.startswith("socketcan:"):
        assert _vcan(), "LEARIG_REQUIRE_VCAN=1 but there is no vcan0"
    tx, rx = TxEndpoint(RDB, "StrutState"), RxEndpoint(RDB, "StrutState")
    with open_bus(spec) as a, open_bus(spec) as b:
        statuses = []
        for k in range(10):
            data = tx.frame(strut_state_values(k, corner_map(k * 1e-3), corner_map(0.1)))
            a.send(can.Message(arbitration_id=tx.frame_id, data=data, is_fd=True,
                               bitrate_switch=True, is_extended_id=False))
            msg = b.recv(1.0)
            assert msg is not None and msg.is_fd and len(msg.data) == 48
            statuses.append(rx.check(msg.data, k * 1e-3).name)
    assert statuses == ["INITIAL"] + ["OK"] * 9
    assert rx.values["StrutDisp_FL"] == pytest.approx(9e-3)


def test_socketcan_bring_up_refuses_a_missing_or_non_can_interface():
    """Checked before python-can opens anything (here: this machine's own interfaces)."""
    with pytest.raises(BusError, match=r"^bus socketcan:vcan7: no interface 'vcan7' \(have: "
                       r".*lo.*\): no CAN adapter, or its driver not loaded; a virtual one: "
                       r"ip link add dev vcan7 type vcan"):
        open_bus("socketcan:vcan7")
    with pytest.raises(BusError, match=r"^bus socketcan:lo: lo is not a CAN interface "
                       r"\(type 772, CAN is 280\)$"):
        open_bus("socketcan:lo")


def _ip(*args: str) -> None:
    subprocess.run(["ip", "link", "set", "vcan0", *args], check=True, capture_output=True)


_VCAN = [pytest.mark.elsewhere_in_ci, pytest.mark.skipif(
    not (_vcan() or _REQUIRE_VCAN),
    reason="no vcan0 (ip link add dev vcan0 type vcan; mtu 72; up; or scripts/test-socketcan)")]


@pytest.mark.parametrize("state", [
    pytest.param("down", marks=_VCAN), pytest.param("mtu16", marks=_VCAN)])
def test_socketcan_bring_up_refuses_a_down_or_classic_interface(state, tmp_path):
    """vcan0 down, or up with the classic MTU (16): a BusError naming it and the fix, and
    ``learig run bump`` on it an ERROR report saying so (before the check, the MTU-16
    case crashed at the first frame sent, with can.CanOperationError: Invalid argument,
    exit 1 and no report). vcan0 is restored (up, MTU 72) after."""
    from learig.rig.cli import main

    assert _vcan(), "LEARIG_REQUIRE_VCAN=1 but there is no vcan0"
    why = {"down": r"interface vcan0 is down \(ip link set vcan0 up\)",
           "mtu16": r"interface vcan0 is not CAN FD capable \(MTU 16, CAN FD needs 72\)"}
    try:
        _ip("down")
        if state == "mtu16":
            _ip("mtu", "16")
            _ip("up")
        with pytest.raises(BusError, match=f"^bus socketcan:vcan0: {why[state]}"):
            open_bus("socketcan:vcan0")
        assert main(["run", "bump", "--bus", "socketcan:vcan0", "--out", str(tmp_path),
                     "--no-progress"]) == 2
        summary = json.loads((tmp_path / "summary.json").read_text())
        assert summary["verdict"] == "ERROR"
        assert re.search(f"BusError: bus socketcan:vcan0: {why[state]}", summary["error"])
        assert (tmp_path / "report.html").is_file()
    finally:
        _ip("down")
        _ip("mtu", "72")
        _ip("up")
    with open_bus("socketcan:vcan0"):
        pass


@pytest.mark.elsewhere_in_ci
@pytest.mark.skipif(not (_vcan() or _REQUIRE_VCAN), reason="no vcan0")
def test_socketcan_error_frames_report_error_passive_bus_off_and_restart(caplog):
    """SocketCAN error frames (sent with cansend: vcan passes them to every socket that
    asks for them, as python-can's socketcan bus does) are counted, logged with their
    classes, and move the bus state ACTIVE -> PASSIVE -> ERROR (bus off) -> ACTIVE
    (restarted), as a real controller's would."""
    assert _vcan(), "LEARIG_REQUIRE_VCAN=1 but there is no vcan0"
    with open_bus("socketcan:vcan0") as bus:
        mon = BusMonitor(bus)
        for frame in ("20000004#0010000000000000", "20000040#0000000000000000",
                      "20000100#0000000000000000", "123#01"):
            subprocess.run(["cansend", "vcan0", frame], check=True, timeout=30)
        with caplog.at_level(logging.INFO, logger="learig.drivers.bus"):
            data = []
            for _ in range(200):
                data += mon.drain()
                if data:
                    break
                time.sleep(0.01)
    assert [(m.arbitration_id, bytes(m.data)) for m in data] == [(0x123, b"\x01")]
    assert mon.error_frames == 3
    text = caplog.text
    assert "CAN error frame on" in text and "controller problem, RX passive" in text
    assert "bus off" in text and "controller restarted" in text
    assert mon.state_changes == [(can.BusState.ACTIVE, can.BusState.PASSIVE),
                                 (can.BusState.PASSIVE, can.BusState.ERROR),
                                 (can.BusState.ERROR, can.BusState.ACTIVE)]


_ECHO = """
import can, json
from learig.drivers.bus import open_bus
a, b = open_bus("udp_multicast"), open_bus("udp_multicast")
msg = can.Message(arbitration_id=0x123, data=bytes(range(12)), is_extended_id=False,
                  is_fd=True, bitrate_switch=True)
a.send(msg)
got = b.recv(2.0)
echo = a.recv(0.3)  # multicast loopback hands it to a's socket too: dropped
b.send(can.Message(arbitration_id=0x124, data=b"\\x01", is_extended_id=False))
back = a.recv(2.0)  # a frame of another bus still comes through after the echo
print(json.dumps({"got": [got.arbitration_id, got.data.hex()], "echo": echo is None,
                  "back": back.arbitration_id, "channel": msg.channel,
                  "b_echo": b.recv(0.3) is None}))
a.shutdown(); b.shutdown()
"""


def test_udp_multicast_bus_does_not_read_its_own_frames(tmp_path):
    """python-can's udp_multicast gives a bus its own frames back (multicast loopback);
    the rig's bus drops them, so a process never takes its own frames as received."""
    from . import netns

    assert netns.available(), "unshare -n is needed for the udp_multicast tests"
    script = tmp_path / "echo.py"
    script.write_text(_ECHO)
    r = netns.run_in_namespace(f"{sys.executable} {script}", timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
    out = json.loads(r.stdout.splitlines()[-1])
    assert out == {"got": [0x123, bytes(range(12)).hex()], "echo": True, "back": 0x124,
                   "channel": None, "b_echo": True}
