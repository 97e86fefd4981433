"""Faults of the emulated drive: timeout and E2E failure to a safe state, recovery rules."""

from __future__ import annotations

import itertools
import json
import logging
import re

import pytest

from learig.drivers.e2e import E2EStatus
from learig.drivers.emulated import (
    CORNERS,
    DriveConfig,
    DriveState,
    EmulatedDrive,
    Fault,
    RigMode,
    default_gains,
    load_gain_file,
)
from learig.drivers.harness import LockstepHarness
from learig.drivers.rigside import (
    RigSide,
    corner_map,
    rig_control_values,
    strut_state_values,
    strut_truth_values,
)
from learig.errors import ConfigError

SETPOINT = 2000.0


@pytest.fixture(scope="module")
def gains(params):
    return default_gains(params)


def force_test(enable=True, setpoint=SETPOINT, estop=False):
    return rig_control_values(RigMode.FORCE_TEST, enable, estop=estop,
                              setpoints=corner_map(setpoint))


def running(params, gains, config=None):
    """A harness with the drive active and settled at SETPOINT."""
    h = LockstepHarness(EmulatedDrive(params, gains, config))
    h.rig_values = force_test()
    h.run(150)
    assert h.drive.state == DriveState.ACTIVE
    assert h.drive.force["FL"] == pytest.approx(SETPOINT, rel=1e-3)
    return h


def reenable(h):
    h.rig_values = force_test(enable=False)
    h.run(30)
    h.rig_values = force_test(enable=True)
    return h.run(30)


def test_strut_timeout_ramps_to_zero_within_the_bound_and_reports(params, gains):
    h = running(params, gains)
    cfg, act = h.drive.config, params.actuator
    h.send_strut = False
    t_loss = h.k * cfg.dt  # the first step without a frame; the last frame came a step before
    samples = h.run(80)
    h.close()
    faulted = [s for s in samples if s.state in (DriveState.RAMP_DOWN, DriveState.SAFE)]
    assert faulted, "no fault"
    t_fault = faulted[0].t
    timeout = h.drive.rx_state.receiver.timeout
    assert t_fault - (t_loss - cfg.dt) == pytest.approx(timeout, abs=1.5 * cfg.dt)
    assert h.drive.faults == Fault.STRUT_TIMEOUT
    # the command ramps down monotonically and reaches zero after ramp_time
    cmd = [s.command["FL"] for s in faulted]
    assert all(a >= b for a, b in itertools.pairwise(cmd))
    assert all(s.command["FL"] == 0.0 for s in faulted if s.t > t_fault + cfg.ramp_time + 1e-6)
    bound = h.drive.safe_state_bound()
    assert bound == pytest.approx(timeout + cfg.ramp_time + act.delay + 5 * act.time_constant
                                  + cfg.dt)
    late = [s for s in samples if s.t >= t_loss - cfg.dt + bound]
    assert late and all(abs(s.force[c]) < 0.01 * SETPOINT for s in late for c in CORNERS)
    assert samples[-1].state == DriveState.SAFE
    status = h.rig.status
    assert status["FaultStrutTimeout"] == 1 and status["DriveStatusState"] == DriveState.SAFE


def test_recovery_needs_a_clean_stream_and_an_explicit_re_enable(params, gains):
    h = running(params, gains)
    h.send_strut = False
    h.run(80)
    assert h.drive.state == DriveState.SAFE
    # re-enable while the stream is still down: does not count
    reenable(h)
    assert h.drive.state == DriveState.SAFE
    # clean stream back, enable held: still safe, for as long as we wait
    h.send_strut = True
    samples = h.run(300)
    assert all(s.state == DriveState.SAFE and s.command["FL"] == 0.0 for s in samples)
    # explicit re-enable on a clean stream: back to active, force follows again
    samples = reenable(h) + h.run(60)
    assert h.drive.state == DriveState.ACTIVE and h.drive.faults == Fault.NONE
    assert samples[-1].force["FL"] == pytest.approx(SETPOINT, rel=1e-3)
    h.close()


def test_a_corrupted_frame_is_not_applied_and_faults_the_drive(params, gains):
    h = running(params, gains)
    # a RigControl frame with a new setpoint whose setpoint byte got hit after the CRC
    h.rig_values = force_test(setpoint=4000.0)
    while h.k % 10:
        h.step()
    h.corrupt_next("RigControl", byte=7)
    samples = h.run(50)
    assert all(s.command["FL"] != 4000.0 and abs(s.command["FL"]) <= SETPOINT for s in samples)
    assert h.drive.faults & Fault.RIG_E2E
    assert h.drive.state == DriveState.SAFE
    h.close()


def test_strut_e2e_failure_faults_the_drive(params, gains):
    h = running(params, gains)
    h.corrupt_next("StrutTruth")
    h.run(40)
    assert h.drive.faults == Fault.STRUT_E2E
    assert h.drive.state == DriveState.SAFE
    # the CRC error; the next frame is two counts on, within E2EMaxDeltaCounter (3)
    assert h.drive.rx_truth.receiver.counts[E2EStatus.ERROR] == 1
    assert h.drive.rx_truth.receiver.counts[E2EStatus.OK_SOME_LOST] == 1
    assert h.rig.status["FaultStrutE2E"] == 1 and h.rig.status["RxE2EErrors"] == 1
    reenable(h)
    assert h.drive.state == DriveState.ACTIVE
    h.close()


def test_estop_zeroes_the_command_at_once_and_latches(params, gains):
    h = running(params, gains)
    h.rig_values = force_test(estop=True)
    while h.k % 10:
        h.step()
    s = h.step()  # the E-stop frame goes out and is applied in this step
    assert s.command == dict.fromkeys(CORNERS, 0.0)
    assert h.drive.faults & Fault.ESTOP
    # an enable edge while the E-stop is held does nothing
    h.rig_values = force_test(enable=False, estop=True)
    h.run(30)
    h.rig_values = force_test(enable=True, estop=True)
    h.run(30)
    assert h.drive.state == DriveState.SAFE
    h.rig_values = force_test(enable=False)
    h.run(30)
    h.rig_values = force_test(enable=True)
    h.run(30)
    assert h.drive.state == DriveState.ACTIVE
    h.close()


def test_passive_safe_state_damps_on_the_live_strut_velocity(params, gains):
    h = running(params, gains, DriveConfig(safe_state="passive"))
    x = dict.fromkeys(CORNERS, (0.0, 0.0, 0.0, 0.2))  # extending at 0.2 m/s
    h.run(5, x)
    h.corrupt_next("RigControl")
    while h.drive.state == DriveState.ACTIVE:
        h.step(x)
    samples = h.run(60, x)
    target = -h.drive.config.passive_damping * 0.2
    assert samples[-1].state == DriveState.SAFE
    assert samples[-1].command["FL"] == pytest.approx(target, rel=1e-3)
    assert samples[-1].force["FL"] == pytest.approx(target, rel=1e-2)
    h.close()


def test_disable_ramps_to_zero_without_a_fault(params, gains):
    h = running(params, gains)
    h.rig_values = force_test(enable=False)
    h.run(60)
    assert h.drive.state == DriveState.DISABLED and h.drive.faults == Fault.NONE
    assert h.drive.force["FL"] == pytest.approx(0.0, abs=1.0)
    h.close()


def test_gain_file_round_trip_and_errors(params, gains, tmp_path):
    f = tmp_path / "gains.json"
    from learig.calibration.lqr_design import gain_mapping

    f.write_text(json.dumps({axle: gain_mapping(g) for axle, g in gains.items()}))
    loaded = load_gain_file(f)
    assert loaded["front"].K.tolist() == gains["front"].K.tolist()
    assert loaded["rear"].n_delay == gains["rear"].n_delay
    EmulatedDrive(params, loaded)  # accepted as the drive's gains
    bad = tmp_path / "bad.yaml"
    bad.write_text("front:\n  K: [1, 2, 3]\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: front\.K: 3 gains"):
        load_gain_file(bad)
    wrong_dt = tmp_path / "dt.yaml"
    wrong_dt.write_text(f"K: {gains['front'].K.tolist()}\ndt: 0.002\n"
                        f"level_hz: {gains['front'].level_hz}\n")
    with pytest.raises(ConfigError, match="sample time"):
        EmulatedDrive(params, load_gain_file(wrong_dt))


def test_fault_latch_and_re_enable_are_logged_with_their_reasons(params, gains, caplog):
    """The compiled step reports what it latched; the drive logs it as a user reads it."""
    h = running(params, gains)
    with caplog.at_level(logging.INFO, logger="learig.drivers.emulated"):
        h.corrupt_next("StrutTruth")
        h.run(40)
        reenable(h)
    h.close()
    lines = [r.getMessage() for r in caplog.records]
    assert any(re.fullmatch(r"drive fault STRUT_E2E at t=\d+\.\d{4} s: StrutTruth E2E ERROR",
                            m) for m in lines), lines
    assert any(m.startswith("drive faults STRUT_E2E cleared by re-enable at t=")
               for m in lines), lines
    assert lines[-1].startswith("drive active at t=")


def _rig_frames(rig, k, values):
    """The rig's frames of step ``k`` as python-can messages (strut frames every step)."""
    import can

    out = []
    for name, v in (("StrutState", strut_state_values(k, corner_map(0.001 * (k % 7)),
                                                      corner_map(0.01))),
                    ("StrutTruth", strut_truth_values(k, corner_map(0.002), corner_map(0.03),
                                                      corner_map(0.04)))):
        fid, data = rig.frame(name, v)
        out.append(can.Message(arbitration_id=fid, data=data, is_fd=True))
    if k % 10 == 0:
        fid, data = rig.frame("RigControl", values)
        out.append(can.Message(arbitration_id=fid, data=data, is_fd=True))
    return out


def test_one_call_cycle_is_receive_then_step(params, gains):
    """DriveNode's one compiled call per step (EmulatedDrive.cycle) does what receive()
    for each frame then step() do, frame for frame; a burst longer than one call takes
    (a backlog) is split, not cut; frames not the drive's are ignored."""
    import can

    a, b = EmulatedDrive(params, gains), EmulatedDrive(params, gains)
    rig_a, rig_b = RigSide(a.db), RigSide(b.db)
    values = rig_control_values(RigMode.RIDE, True, roll_cancellation=50.0)
    stranger = can.Message(arbitration_id=0x7FF, data=bytes(8), is_fd=True)
    for k in range(300):
        now = k * a.config.dt
        msgs_a, msgs_b = _rig_frames(rig_a, k, values), _rig_frames(rig_b, k, values)
        if k == 200:  # a backlog: the frames of 20 more steps at once
            for j in range(1, 21):
                msgs_a += _rig_frames(rig_a, k + j, values)
                msgs_b += _rig_frames(rig_b, k + j, values)
            msgs_b.append(stranger)
        statuses = [a.receive(m.arbitration_id, m.data, now) for m in msgs_a]
        out_a = a.step(now)
        out_b = b.cycle(msgs_b, now)
        assert out_a == out_b, k
        assert statuses[:2] != [None, None]
    assert a.state == b.state == DriveState.ACTIVE
    assert a.force == b.force and a.rx_failures == b.rx_failures
    assert a.rx_state.receiver.counts == b.rx_state.receiver.counts
    assert a.roll_cancellation == b.roll_cancellation == 0.5
    assert b.received("RigControl")["RollCancellation"] == 50.0
    assert b.received("BodyMotion") is None  # none sent
    with pytest.raises(KeyError, match="ForceDemand"):
        b.received("ForceDemand")  # sent, not received
    assert b.receive(0x7FF, bytes(8), 0.3) is None


def test_frames_are_checked_at_their_arrival_times(params, gains):
    """With arrival times (the real-time node) each frame is judged when it came, not
    when the step runs; without, at the step's time (lockstep)."""
    d = EmulatedDrive(params, gains)
    rig = RigSide(d.db)
    values = force_test()
    for k in range(50):
        d.cycle(_rig_frames(rig, k, values), k * 1e-3)
    assert d.rx_state.receiver.last_usable == 49e-3
    d.cycle(_rig_frames(rig, 50, values), 52e-3, times=[50.5e-3, 50.25e-3])
    assert d.rx_state.receiver.last_usable == 50.5e-3
    assert d.rx_truth.receiver.last_usable == 50.25e-3
    assert d.state == DriveState.ACTIVE and d.faults == Fault.NONE


def test_a_nan_force_is_an_error_naming_the_signal_and_sends_nothing(params, gains):
    """A NaN reaching a sent frame (a broken model state) stops the step with an error
    naming the message and signal; no frame goes out, the E2E counter stays."""
    import math

    from learig.errors import DbcError
    from learig.lea import LEA_FORCE

    d = EmulatedDrive(params, gains)
    first = d.step(0.0)
    d.lea["RL"].row[LEA_FORCE] = math.nan
    with pytest.raises(DbcError, match=r"ForceDemand.*ForceActual_RL.*NaN"):
        d.step(1e-3)
    assert d.step_count == 1
    d.lea["RL"].row[LEA_FORCE] = 0.0
    (fid, data), = d.step(2e-3)
    assert fid == first[0][0] and data[2] == 1  # the counter after the first frame's 0
