"""The CAN decoders fuzzed: random ids, lengths and payloads never raise past the boundary.

The boundary is what a received frame meets first: the plant's
:meth:`~learig.drivers.rigside.RigSide.receive`, the drive's
:meth:`~learig.drivers.emulated.EmulatedDrive.receive` (then its step, which acts on
whatever passed), and the log decoder's :meth:`~learig.drivers.logdecode.FrameDecoder.decode`.
Each returns a status and never raises; every rejected frame is counted (the E2E
receivers' ``ERROR``/``REPEATED``/``WRONG_SEQUENCE`` counts, the drive's ``rx_failures``,
the log decoder's unknown ids). Frames come in three kinds: anything (random id, length,
bytes), a known id with random bytes of the right length, and a known id with a valid
Profile 5 CRC over random bytes (so the decode and apply paths are reached too).
"""

from __future__ import annotations

import random
import subprocess
import sys
import textwrap
import time

import can
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from learig.drivers.database import load_database
from learig.drivers.e2e import E2EStatus, profile5_crc
from learig.drivers.emulated import EmulatedDrive
from learig.drivers.logdecode import FrameDecoder
from learig.drivers.rigside import RigSide

DB = load_database()
IDS = sorted(DB.by_id)
LENGTH = {fid: info.message.length for fid, info in DB.by_id.items()}
DATA_ID = {fid: info.e2e.data_id for fid, info in DB.by_id.items() if info.e2e is not None}
FAILURES = (E2EStatus.ERROR, E2EStatus.REPEATED, E2EStatus.WRONG_SEQUENCE)
FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)


def protect(fid: int, data: bytearray) -> bytes:
    """``data`` with a valid Profile 5 CRC for ``fid``."""
    crc = profile5_crc(data, DATA_ID[fid])
    data[0], data[1] = crc & 0xFF, crc >> 8
    return bytes(data)


class Boundary:
    """The three decoders, fed the same frames, with the expected rejection counts."""

    def __init__(self, drive: EmulatedDrive) -> None:
        self.rig = RigSide(DB)
        self.drive = drive
        self.log = FrameDecoder(DB)
        self.bad_frames = 0  # known protected id, wrong length or CRC: must be ERROR
        self.unknown = 0
        self.n = 0
        self.t = 0.0

    def feed(self, fid: int, data: bytes) -> None:
        self.n += 1
        self.t += 2.5e-4
        if fid in LENGTH:
            if len(data) != LENGTH[fid] or profile5_crc(data, DATA_ID[fid]) != \
                    (data[0] | data[1] << 8):
                self.bad_frames += 1
        else:
            self.unknown += 1
        s1 = self.rig.receive(fid, data, self.t)
        s2 = self.drive.receive(fid, data, self.t)
        for s in (s1, s2):
            assert s is None or isinstance(s, E2EStatus)
        if fid not in LENGTH:
            assert s1 is None and s2 is None
        d = self.log.decode(can.Message(arbitration_id=fid, data=data, is_fd=True,
                                        timestamp=self.t))
        assert d.frame_id == fid
        if self.n % 4 == 0:  # the drive acts on what it accepted, every simulated ms
            for fid_out, out in self.drive.step(self.t):
                assert len(out) == LENGTH[fid_out]

    def check_counts(self) -> None:
        """Every frame a receiver refused is counted, and only those."""
        rx = self.drive._rx
        errors = sum(ep.receiver.counts[E2EStatus.ERROR] for ep in rx.values())
        errors += sum(ep.receiver.counts[E2EStatus.ERROR]
                      for ep in (self.rig.rx_force, self.rig.rx_status))
        assert errors == self.bad_frames
        refused = sum(ep.receiver.counts[s] for ep in rx.values() for s in FAILURES)
        assert self.drive.rx_failures == refused
        logged = sum(r.counts[E2EStatus.ERROR] for r in self.log.receivers.values())
        assert logged == self.bad_frames and self.log.unknown == self.unknown


def random_frame(rng: random.Random) -> tuple[int, bytes]:
    """One frame of the three kinds (see the module docstring)."""
    kind = rng.random()
    if kind < 0.3:
        fid = rng.choice(IDS) if rng.random() < 0.5 else rng.randrange(0x800)
        return fid, rng.randbytes(rng.choice(FD_LENGTHS))
    fid = rng.choice(IDS)
    data = bytearray(rng.randbytes(LENGTH[fid]))
    if kind < 0.5:
        return fid, bytes(data)
    return fid, protect(fid, data)


@pytest.fixture(scope="module")
def drive(params):
    return EmulatedDrive(params, database=DB)


def test_100k_random_frames_never_escape_and_rejections_are_counted(drive):
    rng = random.Random(20261212)
    b = Boundary(drive)
    t0 = time.perf_counter()
    for _ in range(100_000):
        b.feed(*random_frame(rng))
    wall = time.perf_counter() - t0
    b.check_counts()
    assert b.bad_frames > 30_000 and b.unknown > 5_000
    print(f"fuzz: {b.n} frames in {wall:.2f} s ({b.n / wall:.0f} frames/s), "
          f"{b.bad_frames} refused (CRC/length), {b.unknown} unknown ids")


frames = st.one_of(
    st.tuples(st.integers(0, 0x7FF), st.binary(max_size=64)),
    st.sampled_from(IDS).flatmap(
        lambda fid: st.tuples(st.just(fid), st.binary(min_size=LENGTH[fid],
                                                      max_size=LENGTH[fid]))),
    st.sampled_from(IDS).flatmap(
        lambda fid: st.binary(min_size=LENGTH[fid], max_size=LENGTH[fid]).map(
            lambda d, fid=fid: (fid, protect(fid, bytearray(d))))),
)


@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                 HealthCheck.function_scoped_fixture])
@given(st.lists(frames, min_size=1, max_size=60))
def test_hypothesis_frame_sequences(params, batch):
    """Hypothesis explores (and shrinks) short sequences, each on a fresh drive."""
    b = Boundary(EmulatedDrive(params, database=DB, gains=_GAINS.get("g")))
    for fid, data in batch:
        b.feed(fid, data)
    b.check_counts()


_GAINS: dict[str, object] = {}


@pytest.fixture(autouse=True, scope="module")
def _share_gains(drive):
    # The drive's gains take a while to build; the hypothesis drives reuse them.
    _GAINS["g"] = {c: drive.controllers[c].gain for c in ("FL", "FR", "RL", "RR")}
    yield


ATHERIS = textwrap.dedent("""
    import sys, atheris
    # numba compiles bytecode, which instrumented bytecode is not: the compiled kernels
    # (the frame codec, the E2E check, the drive's step) are imported first,
    # uninstrumented; the Python decoders and the receive paths stay instrumented.
    import learig.control.roll, learig.drivers.corners, learig.drivers.framepack
    import learig.drivers.e2e, learig.drivers.drivecore
    with atheris.instrument_imports(include=["learig.drivers"]):
        import can
        from learig.drivers.database import load_database
        from learig.drivers.emulated import EmulatedDrive
        from learig.drivers.logdecode import FrameDecoder
        from learig.drivers.rigside import RigSide
    db = load_database()
    ids = sorted(db.by_id)
    rig, drive, log = RigSide(db), EmulatedDrive(database=db), FrameDecoder(db)
    t = [0.0]

    def one(raw):
        fdp = atheris.FuzzedDataProvider(raw)
        fid = ids[fdp.ConsumeIntInRange(0, len(ids) - 1)] if fdp.ConsumeBool() \\
            else fdp.ConsumeIntInRange(0, 0x7FF)
        data = fdp.ConsumeBytes(fdp.ConsumeIntInRange(0, 64))
        t[0] += 2.5e-4
        rig.receive(fid, data, t[0])
        drive.receive(fid, data, t[0])
        log.decode(can.Message(arbitration_id=fid, data=data, is_fd=True))
        drive.step(t[0])

    atheris.Setup(sys.argv, one)
    atheris.Fuzz()
""")


def test_atheris_coverage_guided(tmp_path):
    """libFuzzer-guided inputs through the same boundary (skipped without atheris)."""
    pytest.importorskip("atheris")
    # libFuzzer's default 2 GB RSS limit counts the instrumented interpreter with NumPy
    # and SciPy loaded; the decoders themselves allocate per frame only.
    out = subprocess.run([sys.executable, "-c", ATHERIS, "-runs=20000", "-seed=1",
                          "-rss_limit_mb=8192", f"-artifact_prefix={tmp_path}/"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "Done 20000 runs" in out.stderr
