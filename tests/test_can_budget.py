"""The DBC's contract (conventions, resolution, truth marking) and the rate plan's bus load."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from learig.drivers.budget import (
    LOAD_LIMIT_PCT,
    classic_frame_bits,
    classic_load,
    fd_frame_bits,
    fd_load,
)
from learig.drivers.database import default_dbc_path, load_database
from learig.errors import DbcError

RDB = load_database()


def test_every_message_is_cyclic_fd_and_e2e_protected_with_distinct_data_ids():
    ids = set()
    for info in RDB.messages.values():
        assert info.cycle_time > 0
        assert info.message.is_fd
        assert info.e2e is not None and info.e2e.profile == "P05"
        ids.add(info.e2e.data_id)
    assert len(ids) == len(RDB.messages)


def test_hot_streams_run_at_1_khz():
    for name in ("StrutState", "StrutTruth", "ForceDemand"):
        assert RDB[name].cycle_time == pytest.approx(1e-3)


def test_resolution_meets_the_controllers_needs():
    for info in RDB.messages.values():
        for s in info.message.signals:
            if s.unit == "m":
                assert s.scale <= 10e-6, s.name
            elif s.unit == "m/s" and s.name.startswith(("Strut", "Wheel", "Body")):
                assert s.scale <= 1e-3, s.name
            elif s.unit == "N" and not s.name.startswith("ForceLimit"):
                assert s.scale <= 0.5, s.name


def test_virtual_sensors_are_marked_plant_truth():
    truth = RDB["StrutTruth"].message
    for s in truth.signals:
        if s.name.startswith(("TyreDefl", "WheelVel", "BodyVel")):
            assert s.dbc.attributes["PlantTruth"].value == 1
            assert "PLANT TRUTH" in s.comment
    for s in RDB["StrutState"].message.signals:
        assert "PlantTruth" not in s.dbc.attributes


def test_classic_worst_case_formula():
    # Davis et al. 2007, eq. (1): 8s + 47 + floor((34 + 8s - 1) / 4) for an 11-bit id.
    assert {s: classic_frame_bits(s) for s in (0, 1, 2, 4, 8)} == {
        0: 55, 1: 65, 2: 75, 4: 95, 8: 135}
    assert classic_frame_bits(8, extended=True) == 64 + 67 + (54 + 64 - 1) // 4


def test_fd_frame_bits_count_stuff_count_crc_and_fixed_stuff_bits():
    nominal, data = fd_frame_bits(64)
    # 17 arb + 4 stuff + CRC delimiter + ACK 2 + EOF 7 + IFS 3 at the nominal rate
    assert nominal == 34
    # ESI+DLC+512 data, 130 dynamic stuff, SBC 4, CRC-21, 7 fixed stuff
    assert data == 517 + 130 + 4 + 21 + 7
    assert fd_frame_bits(16)[1] == 133 + 34 + 4 + 17 + 6
    with pytest.raises(ValueError, match="not a CAN FD frame length"):
        fd_frame_bits(10)


def test_plan_fits_can_fd_but_not_classic_can():
    fd = fd_load(RDB)
    assert fd.nominal_bitrate == 1_000_000 and fd.data_bitrate == 5_000_000
    assert fd.worst_case_load_pct <= LOAD_LIMIT_PCT
    assert fd.worst_case_load_pct == pytest.approx(sum(m.load_pct for m in fd.messages))
    assert classic_load(RDB).worst_case_load_pct > 100.0
    # at a slower data phase the same plan no longer fits
    assert not fd_load(RDB, data_bitrate=2_000_000).fits


def test_budget_cli_json(tmp_path):
    out = subprocess.run([sys.executable, "-m", "learig", "can", "budget", "--json"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert doc["worst_case_load_pct"] <= 50.0
    assert doc["nominal_bitrate"] == 1_000_000 and doc["data_bitrate"] == 5_000_000
    rows = {r["name"]: r for r in doc["messages"]}
    assert set(rows) == set(RDB.messages)
    for r in rows.values():
        assert {"id", "name", "cycle_time_ms", "bits"} <= set(r)
    assert rows["StrutState"]["id"] == 0x110 and rows["StrutState"]["cycle_time_ms"] == 1.0
    assert doc["classic"]["worst_case_load_pct"] > 100.0


def test_budget_cli_fails_an_overloaded_plan():
    out = subprocess.run([sys.executable, "-m", "learig", "can", "budget",
                          "--data-bitrate", "1000000"], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 1
    assert "DOES NOT FIT" in out.stdout


def test_a_dbc_that_breaks_the_conventions_is_refused_with_file_and_message(tmp_path):
    text = default_dbc_path().read_text()
    bad = tmp_path / "bad.dbc"
    bad.write_text(text.replace('BA_ "E2EDataId" BO_ 272 4368;', 'BA_ "E2EDataId" BO_ 272 70000;'))
    with pytest.raises(DbcError, match=r"bad\.dbc: BO_ StrutState \(0x110\)\.E2EDataId"):
        load_database(bad)
    with pytest.raises(DbcError, match="cannot read"):
        load_database(tmp_path / "missing.dbc")
