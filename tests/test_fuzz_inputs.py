"""Bad input everywhere: mutated sequence, parameter, DBC, calibration, gain and telemetry
config files give a learig error naming the file (never another exception), and a run
given a bad file runs nothing.

Each shipped file is mutated by hypothesis (a line deleted, a value replaced by garbage,
the text cut short, a line duplicated) and handed to its loader; the loader either
accepts it (some mutations leave a valid file) or raises :class:`~learig.errors.LearigError`
whose message names the file.
"""

from __future__ import annotations

import subprocess
import sys
from importlib import resources
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from learig.errors import LearigError

DATA = resources.files("learig.data")
LIBRARY = resources.files("learig.test_sequences") / "library"

GARBAGE = st.sampled_from(["", "-", "nan", "inf", "-1e400", "1e999", "[", "]", "{", "}",
                           ":", "\"", "'", "null", "true", "0x", "\x00", "é", "1 2", "-0",
                           "999999999999999999999", "[1, 2", "{a: }", "!!python/object"])


@st.composite
def mutated(draw: st.DrawFn, text: str) -> str:
    """``text`` with one or two mutations."""
    lines = text.splitlines(keepends=True)
    for _ in range(draw(st.integers(1, 2))):
        if not lines:
            break
        i = draw(st.integers(0, len(lines) - 1))
        kind = draw(st.sampled_from(["delete", "garbage", "cut", "duplicate", "swap"]))
        if kind == "delete":
            del lines[i]
        elif kind == "duplicate":
            lines.insert(i, lines[i])
        elif kind == "swap" and i + 1 < len(lines):
            lines[i], lines[i + 1] = lines[i + 1], lines[i]
        elif kind == "cut":
            line = lines[i]
            lines = [*lines[:i], line[:draw(st.integers(0, len(line)))]]
        else:
            tokens = lines[i].split(" ")
            j = draw(st.integers(0, len(tokens) - 1))
            tokens[j] = draw(GARBAGE)
            lines[i] = " ".join(tokens)
    return "".join(lines)


def _loader(kind: str):
    if kind == "params":
        from learig.plant_rt.params import load_params
        return load_params
    if kind == "dbc":
        from learig.drivers.database import load_database
        return load_database
    if kind == "sequence":
        from learig.test_sequences import load_sequence
        return load_sequence
    if kind == "calibration":
        from learig.calibration.records import load_record
        return load_record
    if kind == "gains":
        from learig.drivers.emulated import load_gain_file
        return load_gain_file
    from learig.telemetry.config import load_config
    return load_config


FILES = {
    "params": (DATA / "vehicle_jaguar_xj.yaml", "params.yaml"),
    "dbc": (DATA / "learig_rig.dbc", "rig.dbc"),
    "sequence": (LIBRARY / "fault_campaign.yaml", "seq.yaml"),
    "calibration": (DATA / "calibration" / "ride_gains.json", "ride_gains.json"),
    "gains": (DATA / "calibration" / "ride_gains.json", "gains.json"),
    "telemetry": (DATA / "zenoh-lab.json5", "zenoh.json5"),
}
# A few examples each keep the file short; derandomized, so CI runs the same inputs.
EXAMPLES = {"dbc": 25, "calibration": 40}


@pytest.mark.parametrize("kind", sorted(FILES))
def test_mutated_files_raise_only_learig_errors_naming_the_file(kind, tmp_path_factory):
    src, name = FILES[kind]
    text = src.read_text(encoding="utf-8")
    load = _loader(kind)
    folder = tmp_path_factory.mktemp(kind)

    @settings(max_examples=EXAMPLES.get(kind, 60), deadline=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(mutated(text))
    def check(bad: str) -> None:
        p = folder / name
        p.write_text(bad, encoding="utf-8")
        try:
            load(p)
        except LearigError as err:
            assert str(p) in str(err) or name in str(err), str(err)

    check()


@pytest.mark.parametrize("content", ["missing", "empty", "not utf-8"])
@pytest.mark.parametrize("kind", sorted(FILES))
def test_missing_empty_and_binary_files_are_clear(tmp_path, kind, content):
    name = FILES[kind][1]
    p = tmp_path / name
    if content != "missing":
        p.write_bytes(b"" if content == "empty" else b"\x00\xff name: x")
    with pytest.raises(LearigError) as err:
        _loader(kind)(p)
    assert name in str(err.value), str(err.value)


def test_a_run_with_a_bad_parameter_file_runs_nothing(tmp_path):
    bad = tmp_path / "params.yaml"
    text = (DATA / "vehicle_jaguar_xj.yaml").read_text()
    bad.write_text(text.replace("body_mass: 1665.0", "body_mass: -1665.0", 1))
    out = subprocess.run([sys.executable, "-m", "learig", "run", "bump", "--params", str(bad),
                          "--out", str(tmp_path / "out")], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 2, out.stderr
    assert "params.yaml" in out.stderr and "Traceback" not in out.stderr
    assert not (tmp_path / "out" / "evidence.mcap").exists()


def test_the_drive_with_a_bad_dbc_runs_nothing(tmp_path):
    bad = tmp_path / "rig.dbc"
    bad.write_text((DATA / "learig_rig.dbc").read_text()[:2000])
    out = subprocess.run([sys.executable, "-m", "learig", "drive", "--dbc", str(bad), "--bus",
                          "virtual:bad-dbc", "--duration", "1"], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 2 and "rig.dbc" in out.stderr, out.stderr
    assert "Traceback" not in out.stderr


def test_sequence_errors_point_at_the_line(tmp_path):
    p = Path(tmp_path / "s.yaml")
    p.write_text("name: s\nsteps:\n  - settle: 1.0\n  - fault: {type: drop, message: 7, "
                 "duration: 0.1}\n")
    from learig.test_sequences import load_sequence

    with pytest.raises(LearigError, match=r"s\.yaml:4: steps\[1\]\.fault\.message"):
        load_sequence(p)
