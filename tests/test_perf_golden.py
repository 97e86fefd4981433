"""Speed work must not change behaviour: fixed-seed lockstep runs against golden checksums.

The checksums were computed before the closed loop was optimised (codec sequence
API, the fast virtual bus, precomputed signal orders). A change to any recorded
value or any raw CAN frame (plant or drive side) changes them. They cover both
loop models, passive and active struts, roll control, a step steer (full
vehicle) and an E-stop with the drive's fault ramp.

The drive's gains are pinned here (the delay-aware LQR at alpha 2.7e4, beta 3.3
and its roll gain, as the drive defaulted to when the checksums were taken), so
a new shipped calibration does not move them; the parameter set, road and tyre
fit are the shipped ones. When behaviour changes on purpose, recompute them with
``python -m tests.test_perf_golden`` and say why in the commit.
"""

from __future__ import annotations

import hashlib
import struct

import numpy as np
import pytest

from learig.control.gains import RideGain, RollGain
from learig.drivers import emulated
from learig.rig import api
from learig.rig.api import Rig, RigConfig

#: sha256 of (records, frames) of :func:`scripted_run` per model, before the speed work.
GOLDEN = {
    "four_corner": "d65509768de74577845d921be4993b5fa2465cbc734cd877e5f518df4e847cf2",
    "full_vehicle": "bf0053396921c37500faf3d95c6c60ad8f5358f40703e2337710e65113d5b18f",
}


_K = {
    "front": [68125.9210685784, -95999.75249903943, -1710.2626233219326, 1884.064156740746,
              0.08229763652783686, 0.8149835503126095, 0.4674758145567311,
              0.2812530912454366, 0.18092840114822395, 0.126288137374581,
              0.09588395614153497, 0.0782792208673347, 0.06737905607600042,
              0.0599389554097468, 0.0542356193709516],
    "rear": [63669.32011631838, -94553.46761076406, -1503.6108699882166, 1725.8390488130153,
             0.07441877804535546, 0.8131826647203381, 0.46421511531147003,
             0.27717296561258487, 0.17638204078588607, 0.12147563820598661,
             0.0909238021663722, 0.07324636274424122, 0.062325168381786755,
             0.0549031866855612, 0.04925027070997367],
}
GAINS = {a: RideGain(K=np.array(k), alpha=27000.0, beta=3.3, dt=0.001, n_delay=10)
         for a, k in _K.items()}
ROLL = RollGain(front=257.00071936216415, rear=180.9796918762846,
                front_share=0.5720444370751119)


class PinnedDrive(emulated.EmulatedDrive):
    """The emulated drive with the pinned gains."""

    def __init__(self, params=None, **kwargs) -> None:
        super().__init__(params, gains=GAINS, roll_gain=ROLL, **kwargs)


def scripted_run(model: str, params=None) -> tuple[int, int, str]:
    """Run a fixed scenario; return (cycles, frames, sha256 of records and frames)."""
    saved, api.EmulatedDrive = api.EmulatedDrive, PinnedDrive
    try:
        return _scripted_run(model, params)
    finally:
        api.EmulatedDrive = saved


def _scripted_run(model: str, params=None) -> tuple[int, int, str]:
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
