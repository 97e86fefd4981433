"""CAN figures: the compiled codec, E2E protection, and one emulated-drive step.

``can_codec_frame_us`` is encode plus decode of one ``StrutState`` frame (48
bytes, the largest 1 kHz frame) with the compiled codec; the target is 10 µs.
``can_codec_cantools_frame_us`` is the same with cantools, for the ratio.
"""

from __future__ import annotations

from learig.benchmarks import Figure, median, time_per_call
from learig.drivers.codec import MessageCodec
from learig.drivers.database import load_database
from learig.drivers.e2e import E2EReceiver, E2ESender


def run() -> list[Figure]:
    """``can_codec_frame_us``, ``can_codec_cantools_frame_us``, ``can_e2e_frame_us``,
    ``drive_step_us``."""
    rdb = load_database()
    info = rdb["StrutState"]
    msg = info.message
    codec = MessageCodec(msg)
    values = {s.name: 0.37 * (s.maximum or 1.0) for s in msg.signals}

    def fast() -> None:
        codec.decode(codec.encode(values))

    def reference() -> None:
        msg.decode(msg.encode(values), decode_choices=False)

    fast_us = [t * 1e6 for t in time_per_call(fast, 20000, repeats=9)]
    ref_us = [t * 1e6 for t in time_per_call(reference, 2000, repeats=5)]

    assert info.e2e is not None
    tx = E2ESender(info.e2e.data_id, msg.length)
    rx = E2EReceiver(info.e2e.data_id, msg.length, timeout=1e9)
    raw = codec.encode(values)
    now = [0.0]

    def e2e() -> None:
        now[0] += 1e-3
        rx.check(tx.protect(raw), now[0])

    e2e_us = [t * 1e6 for t in time_per_call(e2e, 20000, repeats=9)]
    return [
        Figure("can_codec_frame_us", median(fast_us), "us", target=10.0, max=max(fast_us)),
        Figure("can_codec_cantools_frame_us", median(ref_us), "us", max=max(ref_us)),
        Figure("can_e2e_frame_us", median(e2e_us), "us", max=max(e2e_us)),
        *_drive_step(),
    ]


def _drive_step() -> list[Figure]:
    """One 1 ms step of the emulated drive in ride mode, frames in and out."""
    from learig.drivers.emulated import EmulatedDrive, RigMode
    from learig.drivers.rigside import (
        RigSide,
        corner_map,
        rig_control_values,
        strut_state_values,
        strut_truth_values,
    )

    drive = EmulatedDrive()
    rig = RigSide(drive.db)
    z = corner_map(0.001)
    k = [0]

    def one() -> None:
        i = k[0] = k[0] + 1
        now = i * 1e-3
        frames = [rig.frame("StrutState", strut_state_values(i, z, z)),
                  rig.frame("StrutTruth", strut_truth_values(i, z, z, z))]
        if i % 10 == 0:
            frames.append(rig.frame("RigControl", rig_control_values(RigMode.RIDE, True)))
        for fid, data in frames:
            drive.receive(fid, data, now)
        drive.step(now)

    for _ in range(100):  # reach ACTIVE before timing
        one()
    us = [t * 1e6 for t in time_per_call(one, 2000, repeats=7)]
    return [Figure("drive_step_us", median(us), "us", target=1000.0, max=max(us))]
