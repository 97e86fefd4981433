"""The golden scenario: a fixed-seed lockstep run against stored reference values.

Any change to a recorded value or a raw CAN frame (plant or drive side) fails it,
on any x86-64 CPU: the numerics of the loop are CPU-independent (see
:mod:`learig.numerics`), so the comparison is exact, and CI also runs it with
numpy's AVX2/AVX-512 kernels, numba's host tuning and glibc's FMA paths switched
off (``scripts/test-cpu-variant``). The scenario covers both loop models, passive
and active struts, roll control, a step steer (full vehicle) and an E-stop with the
drive's fault ramp, on the shipped parameters, road, tyre fit and calibration
record (the emulated drive's defaults).

The reference is every cycle record and every frame, not a digest, so a failure
says where the run first left it: which cycle and signal, by how much, and for
frames by how many LSB of which DBC signal. When behaviour changes on purpose,
rewrite it with ``.venv/bin/python -m tests.test_perf_golden --write`` and say why
in the commit.

Why exact and not within a tolerance: a difference in the last bit of one value
can move a quantised CAN signal across a rounding step, and the closed loop feeds
that LSB back until the force demand differs by several LSB, as much as a 0.1 %
change of a damper rate does (measured: a 1e-8 relative change of the road moved
``ForceDemand_FR`` by 5 LSB; the damper change by 5 LSB too). No tolerance can tell
the two apart, so the loop's numerics are made to give the same bits instead.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import platform
import struct
import sys
from pathlib import Path

import numpy as np
import pytest

from learig.drivers.database import load_database
from learig.plant_rt.loop import RECORD_FIELDS
from learig.rig.api import Rig, RigConfig

MODELS = ("four_corner", "full_vehicle")
REFERENCE = Path(__file__).with_name("golden")
#: Columns that are wall-clock figures, not behaviour (zero in lockstep anyway).
_TIMING = {"wakeup_us", "compute_us"}


@dataclasses.dataclass
class GoldenRun:
    """One run of the scenario: cycle records, frames, and the road it drove."""

    records: np.ndarray
    frame_t: np.ndarray
    frame_dir: np.ndarray  # 0 = plant to drive ("tx"), 1 = drive to plant
    frame_id: np.ndarray
    frame_data: np.ndarray  # (n, 64) uint8, zero-padded
    frame_len: np.ndarray
    road: np.ndarray  # (2, n) left and right track, m

    def digest(self) -> str:
        """sha256 of records and frames (for the commit message, not the test)."""
        h = hashlib.sha256(self.records.astype("<f8").tobytes())
        for t, d, i, n, data in zip(self.frame_t, self.frame_dir, self.frame_id,
                                    self.frame_len, self.frame_data, strict=True):
            h.update(struct.pack("<dBI", t, d, i))
            h.update(bytes(data[:n]))
        return h.hexdigest()


def scripted_run(model: str, params=None) -> GoldenRun:
    """Run the fixed scenario on ``model`` (lockstep, virtual bus, emulated drive)."""
    rig = Rig(RigConfig(seed=11, rig_id=f"golden-{model}", model=model, road_length=300.0),
              params)
    rig.start(record_frames=True)
    road = rig.profile
    rig.set_mode("passive")
    rig.advance(0.3)
    rig.set_mode("active")
    rig.advance(0.6)
    rig.set_roll_cancellation(50.0)
    if model == "full_vehicle":
        rig.set_manoeuvre("step_steer", speed=22.0, steer=0.02, start=0.1)
    rig.advance(0.6)
    rig.estop()
    rig.advance(0.1)
    rec = np.array(rig.records(), dtype=float)
    frames = list(rig.frames or ())
    rig.stop()
    data = np.zeros((len(frames), 64), dtype=np.uint8)
    for k, f in enumerate(frames):
        data[k, :len(f[3])] = np.frombuffer(bytes(f[3]), dtype=np.uint8)
    return GoldenRun(
        records=rec,
        frame_t=np.array([f[0] for f in frames]),
        frame_dir=np.array([0 if f[1] == "tx" else 1 for f in frames], dtype=np.uint8),
        frame_id=np.array([f[2] for f in frames], dtype=np.uint32),
        frame_data=data,
        frame_len=np.array([len(f[3]) for f in frames], dtype=np.uint8),
        road=np.array([road.left, road.right]),
    )


def load_reference(model: str) -> GoldenRun:
    """The stored reference run of ``model``."""
    with np.load(REFERENCE / f"{model}.npz") as z:
        return GoldenRun(**{f.name: z[f.name] for f in dataclasses.fields(GoldenRun)})


def _frame_differences(db, run: GoldenRun, ref: GoldenRun, k: int) -> str:
    """The signals of frame ``k`` that differ, in LSB of each DBC signal."""
    msg = db.db.get_message_by_frame_id(int(ref.frame_id[k]))
    a = msg.decode(bytes(run.frame_data[k, :run.frame_len[k]]), decode_choices=False,
                   scaling=False)
    b = msg.decode(bytes(ref.frame_data[k, :ref.frame_len[k]]), decode_choices=False,
                   scaling=False)
    diffs = [f"{s} differs" if s.endswith("_CRC") else f"{s} {int(a[s]) - int(b[s]):+d} LSB"
             for s in a if a[s] != b[s]]
    return f"{msg.name}: " + ", ".join(diffs)


def compare(run: GoldenRun, ref: GoldenRun) -> list[str]:
    """Where ``run`` differs from ``ref``, in words; empty when they are the same."""
    problems: list[str] = []
    if not np.array_equal(run.road, ref.road):
        i = int(np.flatnonzero((run.road != ref.road).any(axis=0))[0])
        problems.append(f"the road differs from sample {i} on (road synthesis: numpy's "
                        f"generator or FFT changed?): {run.road[:, i]} vs {ref.road[:, i]}")
    if run.records.shape != ref.records.shape:
        problems.append(f"records: shape {run.records.shape} vs {ref.records.shape}")
    else:
        cols = [i for i, n in enumerate(RECORD_FIELDS) if n not in _TIMING]
        a, b = run.records[:, cols], ref.records[:, cols]
        bad = (a != b) & ~(np.isnan(a) & np.isnan(b))
        if bad.any():
            row = int(np.flatnonzero(bad.any(axis=1))[0])
            scale = np.maximum(np.nanmax(np.abs(b), axis=0), 1e-300)
            worst = np.nanmax(np.abs(a - b), axis=0) / scale
            names = [RECORD_FIELDS[cols[j]] for j in np.flatnonzero(bad[row])]
            top = np.argsort(worst)[::-1][:3]
            problems.append(
                f"records differ from cycle {row} (t = {b[row, 0]:.3f} s) in {names[:6]}; "
                f"{int(bad.sum())} values in all; largest |difference| / peak: "
                + ", ".join(f"{RECORD_FIELDS[cols[j]]} {worst[j]:.2g}" for j in top))
    if len(run.frame_id) != len(ref.frame_id):
        problems.append(f"frames: {len(run.frame_id)} vs {len(ref.frame_id)}")
        return problems
    for name in ("frame_t", "frame_dir", "frame_id", "frame_len"):
        if not np.array_equal(getattr(run, name), getattr(ref, name)):
            k = int(np.flatnonzero(getattr(run, name) != getattr(ref, name))[0])
            problems.append(f"frames: {name} differs from frame {k} on")
            return problems
    bad_frames = np.flatnonzero((run.frame_data != ref.frame_data).any(axis=1))
    if bad_frames.size:
        db = load_database()
        k = int(bad_frames[0])
        problems.append(f"{bad_frames.size} frames differ, the first at t = "
                        f"{ref.frame_t[k]:.3f} s: {_frame_differences(db, run, ref, k)}")
    return problems


@pytest.fixture(scope="module")
def runs(params):
    return {m: scripted_run(m, params) for m in MODELS}


@pytest.mark.parametrize("model", MODELS)
def test_lockstep_run_matches_the_stored_reference(runs, model):
    run = runs[model]
    assert run.records.shape == (1600, len(RECORD_FIELDS)) and len(run.frame_id) > 5000
    problems = compare(run, load_reference(model))
    assert not problems, "\n".join(problems)


def test_a_second_run_of_the_same_seed_is_bit_identical(runs, params):
    again = scripted_run("four_corner", params)
    assert not compare(again, runs["four_corner"])
    assert again.digest() == runs["four_corner"].digest()


def test_a_damper_rate_0p1_percent_off_fails_the_comparison(params):
    """The comparison catches a small behaviour change: the front damper 0.1 % off
    (it acts in the scenario's 0.3 s of passive driving)."""
    v = dataclasses.replace(params.vehicle, damping_front=params.vehicle.damping_front * 1.001)
    run = scripted_run("four_corner", dataclasses.replace(params, vehicle=v))
    problems = compare(run, load_reference("four_corner"))
    assert any(p.startswith("records differ") for p in problems), problems
    assert any("frames differ" in p and "LSB" in p for p in problems), problems


def _write() -> None:
    REFERENCE.mkdir(exist_ok=True)
    import numba

    cpu = next((line.split(":", 1)[1].strip() for line in
                Path("/proc/cpuinfo").read_text().splitlines() if line.startswith("model name")),
               platform.processor())
    meta = {"written on": cpu, "python": sys.version.split()[0], "numpy": np.__version__,
            "numba": numba.__version__}
    for m in MODELS:
        run = scripted_run(m)
        np.savez_compressed(REFERENCE / f"{m}.npz", **dataclasses.asdict(run))
        meta[m] = run.digest()
        print(m, run.records.shape, len(run.frame_id), "frames", run.digest())
    (REFERENCE / "README.json").write_text(json.dumps(meta, indent=1) + "\n")


if __name__ == "__main__":
    if "--write" not in sys.argv:
        sys.exit("usage: python -m tests.test_perf_golden --write  (rewrites tests/golden/)")
    _write()
