"""Speed work must not change behaviour: fixed-seed lockstep runs against golden checksums.

The checksums were computed before the closed loop was optimised (codec sequence
API, the fast virtual bus, precomputed signal orders). A change to any recorded
value or any raw CAN frame (plant or drive side) changes them. They cover both
loop models, passive and active struts, roll control, a step steer (full
vehicle) and an E-stop with the drive's fault ramp.

When behaviour changes on purpose, recompute them with
``python -m tests.test_perf_golden`` and say why in the commit.
"""

from __future__ import annotations

import hashlib
import struct

import pytest

from learig.rig.api import Rig, RigConfig

#: sha256 of (records, frames) of :func:`scripted_run` per model, before the speed work.
GOLDEN = {
    "four_corner": "d65509768de74577845d921be4993b5fa2465cbc734cd877e5f518df4e847cf2",
    "full_vehicle": "bf0053396921c37500faf3d95c6c60ad8f5358f40703e2337710e65113d5b18f",
}


def scripted_run(model: str, params=None) -> tuple[int, int, str]:
    """Run a fixed scenario; return (cycles, frames, sha256 of records and frames)."""
    rig = Rig(RigConfig(seed=11, rig_id=f"golden-{model}", model=model, road_length=300.0),
              params)
    rig.start(record_frames=True)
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
    rec = rig.records()
    frames = list(rig.frames or ())
    rig.stop()
    h = hashlib.sha256()
    h.update(rec.astype("<f8").tobytes())
    for t, direction, fid, data in frames:
        h.update(struct.pack("<d2sI", t, direction.encode(), fid))
        h.update(bytes([len(data)]))
        h.update(bytes(data))
    return rec.shape[0], len(frames), h.hexdigest()


@pytest.mark.parametrize("model", sorted(GOLDEN))
def test_lockstep_run_matches_golden_checksum(params, model):
    cycles, n_frames, digest = scripted_run(model, params)
    assert cycles == 1600 and n_frames > 5000
    assert digest == GOLDEN[model]


if __name__ == "__main__":
    for m in sorted(GOLDEN):
        print(m, scripted_run(m))
