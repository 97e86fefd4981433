"""Calibration records: provenance, content hash, validation on load, the active set."""

from __future__ import annotations

import datetime as dt
import json

import pytest

from learig.calibration import records as rec_mod
from learig.errors import CalibrationError, ConfigError


def _record(rig_id="rig0", valid_days=30.0, now=None):
    return rec_mod.make_record(
        "sensor", {"corners": {"FL": {"offset": 1e-3, "gain": 1.01}}},
        settings={"duration": 2.0}, data_sha256=rec_mod.arrays_sha256({"x": [1.0]}),
        data="test data", rig_id=rig_id, valid_days=valid_days, now=now)


def _write(tmp_path, rec, name="sensor.json"):
    return rec_mod.write_record(rec, tmp_path / name)


def test_round_trip_json_and_yaml(tmp_path):
    rec = _record()
    for name in ("a.json", "b.yaml"):
        back = rec_mod.load_record(_write(tmp_path, rec, name), rig_id="rig0")
        assert back == rec
        assert back.payload["corners"]["FL"]["offset"] == 1e-3
    m = rec.to_mapping()
    assert list(m) == list(rec_mod.FIELDS)
    assert m["software_version"] and m["created"].endswith("Z")
    assert len(m["data_sha256"]) == 64 and m["content_sha256"] == rec_mod.content_hash(m)


@pytest.mark.parametrize("edit", [
    lambda d: d["payload"]["corners"]["FL"].__setitem__("offset", 0.0),
    lambda d: d.__setitem__("valid_until", "2999-01-01T00:00:00Z"),
    lambda d: d.__setitem__("rig_id", "*"),
    lambda d: d["settings"].__setitem__("duration", 3.0),
])
def test_hand_edited_record_is_refused(tmp_path, edit):
    p = _write(tmp_path, _record())
    d = json.loads(p.read_text())
    edit(d)
    p.write_text(json.dumps(d))
    with pytest.raises(CalibrationError, match=r"content_sha256.*edited by hand") as e:
        rec_mod.load_record(p)
    assert str(p) in str(e.value) and e.value.field == "content_sha256"
    assert isinstance(e.value, ConfigError)


def test_expired_record_is_refused(tmp_path):
    old = dt.datetime(2020, 1, 1, tzinfo=dt.UTC)
    p = _write(tmp_path, _record(valid_days=10, now=old))
    with pytest.raises(CalibrationError, match=r"valid_until: expired on 2020-01-11") as e:
        rec_mod.load_record(p)
    assert str(p) in str(e.value) and "learig calibrate sensor" in str(e.value)
    # valid when judged at a time inside its validity
    assert rec_mod.load_record(p, now=old + dt.timedelta(days=5)).routine == "sensor"


def test_other_rig_is_refused_any_rig_is_accepted(tmp_path):
    p = _write(tmp_path, _record(rig_id="rig0"))
    with pytest.raises(CalibrationError, match=r"rig_id: made on rig 'rig0', not on this rig "
                       r"'rig7'"):
        rec_mod.load_record(p, rig_id="rig7")
    q = _write(tmp_path, _record(rig_id=rec_mod.ANY_RIG), "any.json")
    assert rec_mod.load_record(q, rig_id="rig7").rig_id == "*"


@pytest.mark.parametrize(("edit", "field", "reason"), [
    (lambda d: d.pop("data_sha256"), "data_sha256", "missing"),
    (lambda d: d.__setitem__("payload", [1, 2]), "payload", "expected a mapping"),
    (lambda d: d.__setitem__("format_version", "1"), "format_version", "expected an integer"),
    (lambda d: d.__setitem__("format_version", True), "format_version", "expected an integer"),
    (lambda d: d.__setitem__("format_version", 2), "format_version", "reads version 1"),
    (lambda d: d.__setitem__("format", "other"), "format", "expected 'learig-calibration'"),
    (lambda d: d.__setitem__("created", "yesterday"), "created", "not an ISO 8601"),
    (lambda d: d.__setitem__("data_sha256", "xyz"), "data_sha256", "64 lower-case hex"),
    (lambda d: d.__setitem__("extra", 1), "extra", "unknown field"),
])
def test_missing_or_ill_typed_field_names_file_and_field(tmp_path, edit, field, reason):
    p = _write(tmp_path, _record())
    d = json.loads(p.read_text())
    edit(d)
    p.write_text(json.dumps(d))
    with pytest.raises(CalibrationError) as e:
        rec_mod.load_record(p)
    assert e.value.source == str(p) and e.value.field == field
    assert reason in e.value.reason


def test_unreadable_and_not_json(tmp_path):
    with pytest.raises(CalibrationError, match="cannot read"):
        rec_mod.load_record(tmp_path / "none.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(CalibrationError, match=r"bad\.json: not valid JSON/YAML"):
        rec_mod.load_record(bad)
    lst = tmp_path / "list.yaml"
    lst.write_text("- 1\n- 2\n")
    with pytest.raises(CalibrationError, match="expected a mapping"):
        rec_mod.load_record(lst)


def test_wrong_routine_is_refused(tmp_path):
    p = _write(tmp_path, _record())
    with pytest.raises(CalibrationError, match="routine: 'sensor': expected a 'lqr' record"):
        rec_mod.load_record(p, routine="lqr")


def test_active_set_folder_list_and_attachments(tmp_path):
    rec = _record()
    p = _write(tmp_path, rec)
    (tmp_path / "notes.html").write_text("<p>not a record</p>")
    s = rec_mod.load_active_set(tmp_path, rig_id="rig0")
    assert set(s.records) == {"sensor"} and s.get("sensor") == rec
    (name, data), = s.attachments()
    assert name == "calibration/sensor.json" and data == p.read_bytes()
    assert rec_mod.load_active_set([p]).get("sensor") == rec
    _write(tmp_path, rec, "sensor2.json")
    with pytest.raises(CalibrationError, match="a second 'sensor' record"):
        rec_mod.load_active_set(tmp_path)
    with pytest.raises(CalibrationError, match="rig_id"):
        rec_mod.load_active_set([p], rig_id="rig9")


def test_shipped_set_is_valid_on_any_rig():
    s = rec_mod.load_active_set(rig_id="any-rig-name")
    lqr = s.get("lqr")
    assert lqr is not None and lqr.rig_id == rec_mod.ANY_RIG and lqr.valid_until is None
    names = [n for n, _ in s.attachments()]
    assert "calibration/ride_gains.json" in names
    assert rec_mod.calibration_attachments() == s.attachments()


def test_arrays_hash_depends_on_values_and_names():
    a = rec_mod.arrays_sha256({"x": [1.0, 2.0], "y": [3.0]})
    assert a == rec_mod.arrays_sha256({"y": [3.0], "x": [1.0, 2.0]})
    assert a != rec_mod.arrays_sha256({"x": [1.0, 2.0], "y": [3.0000001]})
    assert a != rec_mod.arrays_sha256({"x": [1.0, 2.0], "z": [3.0]})
