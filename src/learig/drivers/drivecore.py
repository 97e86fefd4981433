"""The emulated drive's cycle compiled: receive, state machine, control, corners, frames.

:class:`learig.drivers.emulated.EmulatedDrive` keeps its whole state in the
arrays laid out here and hands them to :func:`drive_cycle`, one compiled call
per control step, which does what the drive's docstring describes: the E2E
check and decode of the frames received (:func:`learig.drivers.e2e.e2e_check`,
:func:`learig.drivers.framepack.unpack_frame`), the fault latches, timeouts
and re-enable, the ride and roll control
(:func:`learig.control.roll.chassis_law`), the four LEAs and windings
(:func:`learig.drivers.corners.step_corners`) and the ``ForceDemand`` and
``DriveStatus`` frames (:func:`learig.drivers.framepack.pack_frame`). In
Python the same step cost about 18 us a cycle, most of it the interpreter's
own work on a dozen small objects; compiled it is one call.

What cannot be done here is reported back, not done: log lines (the faults
newly latched, a re-enable, an activation, with their times and reasons) and
a NaN that stopped a frame. The caller logs them and raises.

Arrays (all owned by the drive)
-------------------------------
``ds`` (float64)
    Parameters (``P_*``) and scalar state (``D_*``).
``rx`` (float64, 4 x ``E2E_ROW``)
    The E2E receiver rows of ``StrutState``, ``StrutTruth``, ``RigControl``,
    ``BodyMotion`` (message index ``RX_*``), shared with the drive's
    :class:`learig.drivers.e2e.E2EReceiver` objects.
``vals`` (float64, 4 x signals)
    The latest usable frame's values of each received message.
``itab``, ``ftab``
    Layout tables of the six messages (four received, then ``TX_FORCE``,
    ``TX_STATUS``) stacked and zero-padded; ``meta`` gives each one's signal
    count.
``meta`` (int64)
    Frame ids, lengths, data ids, signal counts, signal positions (``M_*``).
``txidx`` (int64, 2 x signals)
    Where each signal of the two sent frames is taken from in ``work``.
``work`` (float64)
    The per-step values (``W_*``): what the frames are packed from, the
    commands, forces, limits and power of the four corners.
``frames`` (int64, 3 x capacity), ``times`` (float64), ``blob`` (bytes)
    The frames received: id, length and (out) E2E status (-1: not ours), the
    arrival times, the data of all of them joined.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from learig.control.ride import RIDE_PEAK
from learig.control.roll import chassis_law, chassis_reset, roll_set
from learig.drivers.corners import step_corners
from learig.drivers.e2e import (
    E2E_CONSECUTIVE,
    e2e_check,
    e2e_poll,
    e2e_timed_out,
)
from learig.drivers.framepack import NO_E2E, pack_frame, unpack_frame
from learig.drivers.thermal import TH_TEMP

#: Message indices: the four received, the two sent.
RX_STATE, RX_TRUTH, RX_RIG, RX_BODY, TX_FORCE, TX_STATUS = range(6)

# DriveState, RigMode and Fault values (see learig.drivers.emulated).
INIT, DISABLED, ACTIVE, RAMP_DOWN, SAFE = range(5)
MODE_OFF, MODE_PASSIVE, MODE_RIDE, MODE_FORCE_TEST = range(4)
STRUT_TIMEOUT, STRUT_E2E, RIG_TIMEOUT, RIG_E2E, ESTOP = 1, 2, 4, 8, 16
#: The faults in the order of their bits (``D_LOG_*`` entries).
FAULT_BITS = (STRUT_TIMEOUT, STRUT_E2E, RIG_TIMEOUT, RIG_E2E, ESTOP)
#: Reason codes in ``D_LOG_STATUS`` beyond the E2E status values.
WHY_TIMEOUT, WHY_ESTOP = -1, -2

# E2E status values (E2EStatus's).
_OK, _SOME_LOST, _REPEATED, _WRONG_SEQUENCE, _ERROR = 0, 1, 3, 4, 5

#: ``meta`` layout: per message (6 each) frame id, length, data id (NO_E2E: none),
#: signal count; then signal positions in ``vals``.
M_FID, M_LEN, M_DATA_ID, M_NSIG = 0, 6, 12, 18
M_VEL = 24  # StrutVel FL..RR in StrutState
M_X1, M_X2, M_X3, M_X4 = 28, 32, 36, 40  # x1, x3, x4 in StrutTruth; x2 in StrutState
M_TICK, M_MODE, M_ENABLE, M_ESTOP, M_CANCEL = 44, 45, 46, 47, 48
M_SETPOINT = 49  # ForceSetpoint FL..RR in RigControl
M_LAT = 53  # LatAccel in BodyMotion
M_FORCE_EVERY, M_STATUS_EVERY, M_CLEAN_FRAMES, M_SAFE_PASSIVE = 54, 55, 56, 57
M_SIZE = 58

#: ``ds`` layout: parameters, then state.
(P_RAMP_TIME, P_PASSIVE_DAMPING, P_PEAK, P_FORCE_CONSTANT, P_RESISTANCE, P_DERATE_END,
 P_ROLL_FRONT, P_ROLL_REAR) = range(8)
(D_STATE, D_FAULTS, D_ENABLE, D_EDGE, D_RAMP_T0, D_TICK, D_STEP, D_RX_FAILURES,
 D_CANCEL_RAW, D_CANCELLATION, D_HAS_ROLL, D_FORCE_COUNTER, D_STATUS_COUNTER,
 D_NEW_FAULTS, D_CLEARED, D_CLEARED_T, D_ACTIVATED, D_ACTIVATED_T, D_BAD) = range(8, 27)
D_RAMP_FROM = 27  # 4: the commands when the ramp started, N
D_GOT = 31  # 4: a frame of the message came since the last step
D_SEEN = 35  # 4: a usable frame of the message came once
D_HAVE = 39  # 4: vals holds a usable frame of the message
D_LOG_T, D_LOG_MSG, D_LOG_STATUS = 43, 48, 53  # 5 each, by fault bit
D_FOREIGN = 58  # frames taken whose id is none of the four received (ignored)
DS_SIZE = 59

#: ``work`` layout. ForceDemand's source: state, tick, 0, command x 4, force x 4.
W_FORCE_SRC = 0
W_CMD, W_FORCE = 3, 7
#: DriveStatus's source: state, rx errors, 0, overtemp, fault flags x 5, then per
#: corner force, current, power, temperature, limit, derate.
W_STATUS_SRC = 11
W_DEMAND, W_STATES, W_VEL, W_POWER, W_LIMIT, W_TARGET = 44, 48, 64, 68, 72, 76
W_SIZE = 80

#: Flags :func:`drive_cycle` returns: frames packed, a NaN that stopped one, and
#: events to log (``D_NEW_FAULTS``, ``D_CLEARED``, ``D_ACTIVATED`` set).
SENT_FORCE, SENT_STATUS, NAN_FORCE, NAN_STATUS, EVENTS = 1, 2, 4, 8, 16


@njit(cache=True)
def _start_ramp(ds: NDArray[np.float64], work: NDArray[np.float64], now: float) -> None:
    for i in range(4):
        ds[D_RAMP_FROM + i] = work[W_CMD + i]
    ds[D_RAMP_T0] = now


@njit(cache=True)
def _latch(ds: NDArray[np.float64], work: NDArray[np.float64], bit: int, now: float,
           msg: int, why: int) -> None:
    faults = int(ds[D_FAULTS])
    if not faults & bit:  # newly latched: the caller logs it, with its reason
        k = 0
        while FAULT_BITS[k] != bit:
            k += 1
        ds[D_NEW_FAULTS] = int(ds[D_NEW_FAULTS]) | bit
        ds[D_LOG_T + k] = now
        ds[D_LOG_MSG + k] = msg
        ds[D_LOG_STATUS + k] = why
    ds[D_FAULTS] = faults | bit
    ds[D_EDGE] = 0.0  # a re-enable must come after the last failure
    state = int(ds[D_STATE])
    if state in (ACTIVE, DISABLED, INIT):
        _start_ramp(ds, work, now)
        ds[D_STATE] = RAMP_DOWN


@njit(cache=True)
def _apply_rig(ds: NDArray[np.float64], vals: NDArray[np.float64], meta: NDArray[np.int64],
               work: NDArray[np.float64], now: float) -> None:
    v = vals[RX_RIG]
    enable = int(v[meta[M_ENABLE]])
    if enable != 0 and ds[D_ENABLE] == 0.0:
        ds[D_EDGE] = 1.0
    ds[D_ENABLE] = enable
    if v[meta[M_ESTOP]] != 0.0:
        if not int(ds[D_FAULTS]) & ESTOP:
            for i in range(4):
                work[W_CMD + i] = 0.0
        _latch(ds, work, ESTOP, now, -1, WHY_ESTOP)


@njit(cache=True)
def _receive(ds: NDArray[np.float64], rx: NDArray[np.float64], vals: NDArray[np.float64],
             itab: NDArray[np.int64], ftab: NDArray[np.float64], meta: NDArray[np.int64],
             work: NDArray[np.float64], fid: int, data: bytes, now: float) -> int:
    """One received frame; its E2E status, -1 when the frame is not the drive's."""
    m = 0
    while m < 4 and meta[M_FID + m] != fid:
        m += 1
    if m == 4:
        return -1
    n = meta[M_NSIG + m]
    if meta[M_DATA_ID + m] != NO_E2E:
        status = e2e_check(rx[m], data, now)
    else:
        status = _OK if len(data) == meta[M_LEN + m] else _ERROR
    if status in (_OK, _SOME_LOST):
        unpack_frame(data, itab[m, :n], ftab[m, :n], vals[m, :n])
        ds[D_HAVE + m] = 1.0
    ds[D_GOT + m] = 1.0
    if status in (_REPEATED, _WRONG_SEQUENCE, _ERROR):  # failure
        ds[D_RX_FAILURES] += 1.0
        if m == RX_RIG:
            _latch(ds, work, RIG_E2E, now, m, status)
        elif m != RX_BODY:  # body motion feeds no fault yet
            _latch(ds, work, STRUT_E2E, now, m, status)
    elif status in (_OK, _SOME_LOST):
        ds[D_SEEN + m] = 1.0
        if m == RX_RIG:
            _apply_rig(ds, vals, meta, work, now)
    return status


@njit(cache=True)
def _streams_clean(rx: NDArray[np.float64], meta: NDArray[np.int64], now: float) -> bool:
    n = meta[M_CLEAN_FRAMES]
    for m in (RX_STATE, RX_TRUTH):
        if meta[M_DATA_ID + m] == NO_E2E or rx[m, E2E_CONSECUTIVE] < n \
                or e2e_timed_out(rx[m], now):
            return False
    return (meta[M_DATA_ID + RX_RIG] != NO_E2E and rx[RX_RIG, E2E_CONSECUTIVE] >= 2
            and not e2e_timed_out(rx[RX_RIG], now))


@njit(cache=True)
def _check_timeouts(ds: NDArray[np.float64], rx: NDArray[np.float64],
                    meta: NDArray[np.int64], work: NDArray[np.float64], now: float) -> None:
    for m in range(4):
        if meta[M_DATA_ID + m] == NO_E2E:
            continue
        if ds[D_GOT + m] == 0.0:
            e2e_poll(rx[m], now)
        # body motion feeds no controller yet: polled, never latched
        fault = RIG_TIMEOUT if m == RX_RIG else (0 if m == RX_BODY else STRUT_TIMEOUT)
        if ds[D_SEEN + m] != 0.0 and fault and e2e_timed_out(rx[m], now):
            _latch(ds, work, fault, now, m, WHY_TIMEOUT)
    for m in range(4):
        ds[D_GOT + m] = 0.0


@njit(cache=True)
def _activate(ds: NDArray[np.float64], ride: NDArray[np.float64],
              models: NDArray[np.float64], roll: NDArray[np.float64], now: float) -> None:
    chassis_reset(ride, models, roll, True, ds[D_HAS_ROLL] != 0.0)
    ds[D_STATE] = ACTIVE
    ds[D_ACTIVATED] = 1.0
    ds[D_ACTIVATED_T] = now


@njit(cache=True)
def _update_state(ds: NDArray[np.float64], rx: NDArray[np.float64],
                  vals: NDArray[np.float64], meta: NDArray[np.int64],
                  ride: NDArray[np.float64], models: NDArray[np.float64],
                  roll: NDArray[np.float64], work: NDArray[np.float64], now: float) -> None:
    have_rig = ds[D_HAVE + RX_RIG] != 0.0
    mode = int(vals[RX_RIG, meta[M_MODE]]) if have_rig else MODE_OFF
    enable = ds[D_ENABLE] != 0.0
    edge = ds[D_EDGE] != 0.0
    state = int(ds[D_STATE])
    if ds[D_FAULTS] != 0.0:
        estop = vals[RX_RIG, meta[M_ESTOP]] != 0.0 if have_rig else True
        if edge and not estop and _streams_clean(rx, meta, now):
            ds[D_CLEARED] = ds[D_FAULTS]
            ds[D_CLEARED_T] = now
            ds[D_FAULTS] = 0.0
            ds[D_EDGE] = 0.0
            if enable and mode != MODE_OFF:
                _activate(ds, ride, models, roll, now)
            else:
                ds[D_STATE] = DISABLED
        elif state == RAMP_DOWN and now - ds[D_RAMP_T0] >= ds[P_RAMP_TIME]:
            ds[D_STATE] = SAFE
        return
    if state == ACTIVE:
        if not enable or mode == MODE_OFF:
            _start_ramp(ds, work, now)
            ds[D_STATE] = DISABLED
        return
    # INIT or DISABLED: wait for clean streams and an enable edge.
    clean = _streams_clean(rx, meta, now)
    if state == INIT and clean:
        ds[D_STATE] = DISABLED
    if edge and clean and enable and mode != MODE_OFF:
        ds[D_EDGE] = 0.0
        _activate(ds, ride, models, roll, now)


@njit(cache=True)
def _ramp(ds: NDArray[np.float64], work: NDArray[np.float64], now: float) -> None:
    """The demand ramping from the commands at the ramp's start to ``W_TARGET``."""
    k = max(0.0, 1.0 - (now - ds[D_RAMP_T0]) / ds[P_RAMP_TIME])
    for i in range(4):
        t = work[W_TARGET + i]
        work[W_DEMAND + i] = t + (ds[D_RAMP_FROM + i] - t) * k


@njit(cache=True)
def _commands(ds: NDArray[np.float64], rx: NDArray[np.float64], vals: NDArray[np.float64],
              meta: NDArray[np.int64], ride: NDArray[np.float64],
              models: NDArray[np.float64], roll: NDArray[np.float64],
              work: NDArray[np.float64], now: float) -> None:
    """The controller's demands for this step (before the limits) into ``W_DEMAND``, N."""
    if ds[D_HAVE + RX_STATE] != 0.0:
        for i in range(4):
            work[W_VEL + i] = vals[RX_STATE, meta[M_VEL + i]]
    state = int(ds[D_STATE])
    pd = ds[P_PASSIVE_DAMPING]
    if state == ACTIVE:  # every stream has had a usable frame
        mode = int(vals[RX_RIG, meta[M_MODE]])
        if mode == MODE_RIDE:
            cancel = vals[RX_RIG, meta[M_CANCEL]]
            if cancel != ds[D_CANCEL_RAW]:  # a new roll controller only on a change
                ds[D_CANCEL_RAW] = cancel
                c = min(max(cancel / 100.0, 0.0), 1.0)
                if c != ds[D_CANCELLATION]:
                    ds[D_CANCELLATION] = c
                    ds[D_HAS_ROLL] = 1.0 if c != 0.0 else 0.0
                    # a new roll controller, as RollController(gain, c) (no filter)
                    roll_set(roll, c, ds[P_ROLL_FRONT], ds[P_ROLL_REAR], 0.0)
            fresh = (ds[D_HAVE + RX_BODY] != 0.0 and meta[M_DATA_ID + RX_BODY] != NO_E2E
                     and not e2e_timed_out(rx[RX_BODY], now))
            ay = vals[RX_BODY, meta[M_LAT]] if fresh else 0.0  # stale roll input: none
            # the ride part clamps at the thermal limit, so its command history
            # matches what the LEA gets
            for i in range(4):
                ride[i, RIDE_PEAK] = work[W_LIMIT + i]
                s = W_STATES + 4 * i
                work[s] = vals[RX_TRUTH, meta[M_X1 + i]]
                work[s + 1] = vals[RX_STATE, meta[M_X2 + i]]
                work[s + 2] = vals[RX_TRUTH, meta[M_X3 + i]]
                work[s + 3] = vals[RX_TRUTH, meta[M_X4 + i]]
            chassis_law(ride, models, roll, True, ds[D_HAS_ROLL] != 0.0,
                        work[W_STATES:W_STATES + 16], work[W_FORCE:W_FORCE + 4], ay,
                        ds[P_PEAK], work[W_DEMAND:W_DEMAND + 4])
            return
        for i in range(4):
            if mode == MODE_PASSIVE:
                work[W_DEMAND + i] = -pd * work[W_VEL + i]
            elif mode == MODE_FORCE_TEST:
                work[W_DEMAND + i] = vals[RX_RIG, meta[M_SETPOINT + i]]
            else:
                work[W_DEMAND + i] = 0.0
    elif int(ds[D_FAULTS]) & ESTOP:
        work[W_DEMAND:W_DEMAND + 4] = 0.0
    elif state == DISABLED:
        work[W_TARGET:W_TARGET + 4] = 0.0
        _ramp(ds, work, now)
    elif state in (RAMP_DOWN, SAFE):
        # the safe target: zero, or passive damping on the last usable velocity
        fresh = (meta[M_SAFE_PASSIVE] != 0 and meta[M_DATA_ID + RX_STATE] != NO_E2E
                 and not e2e_timed_out(rx[RX_STATE], now))
        for i in range(4):
            work[W_TARGET + i] = -pd * work[W_VEL + i] if fresh else 0.0
        _ramp(ds, work, now)
    else:
        work[W_DEMAND:W_DEMAND + 4] = 0.0


@njit(cache=True)
def _status_source(ds: NDArray[np.float64], th: NDArray[np.float64],
                   work: NDArray[np.float64]) -> None:
    s = W_STATUS_SRC
    faults = int(ds[D_FAULTS])
    work[s] = ds[D_STATE]
    work[s + 1] = min(ds[D_RX_FAILURES], 65535.0)
    work[s + 2] = 0.0
    hot = 0.0
    for i in range(4):
        if th[i, TH_TEMP] >= ds[P_DERATE_END]:
            hot = 1.0
    work[s + 3] = hot
    for k in range(5):
        work[s + 4 + k] = 1.0 if faults & FAULT_BITS[k] else 0.0
    kf, peak = ds[P_FORCE_CONSTANT], ds[P_PEAK]
    for i in range(4):
        c = s + 9 + 6 * i
        f = work[W_FORCE + i]
        lim = work[W_LIMIT + i]
        work[c] = f
        work[c + 1] = f / kf
        work[c + 2] = work[W_POWER + i]
        work[c + 3] = th[i, TH_TEMP]
        work[c + 4] = lim
        work[c + 5] = 1.0 if lim < peak else 0.0


@njit(cache=True)
def _pack(ds: NDArray[np.float64], itab: NDArray[np.int64], ftab: NDArray[np.float64],
          meta: NDArray[np.int64], txidx: NDArray[np.int64], work: NDArray[np.float64],
          m: int, counter_at: int, out: NDArray[np.uint8]) -> int:
    """Pack sent message ``m`` into ``out``; -1, or the signal that was NaN (then the
    E2E counter stays)."""
    n = meta[M_NSIG + m]
    data_id = meta[M_DATA_ID + m]
    counter = int(ds[counter_at])
    bad = pack_frame(work, txidx[m - TX_FORCE, :n], itab[m, :n], ftab[m, :n], counter,
                     data_id, out)
    if bad < 0 and data_id != NO_E2E:
        ds[counter_at] = (counter + 1) & 0xFF
    return bad


@njit(cache=True)
def drive_cycle(ds: NDArray[np.float64], rx: NDArray[np.float64], vals: NDArray[np.float64],
                itab: NDArray[np.int64], ftab: NDArray[np.float64], meta: NDArray[np.int64],
                txidx: NDArray[np.int64], lea: NDArray[np.float64], th: NDArray[np.float64],
                ride: NDArray[np.float64], models: NDArray[np.float64],
                roll: NDArray[np.float64], work: NDArray[np.float64],
                frames: NDArray[np.int64], times: NDArray[np.float64], blob: bytes,
                n_frames: int, arrival: bool, step: bool, now: float,
                force_out: NDArray[np.uint8], status_out: NDArray[np.uint8]) -> int:
    """Take ``n_frames`` received frames (at ``times`` with ``arrival``, else at ``now``),
    then, with ``step``, advance one control step at ``now`` (s).

    Returns the ``SENT_*`` flags of the frames packed into ``force_out`` and
    ``status_out``, or a ``NAN_*`` flag (the NaN signal's row in ``ds[D_BAD]``),
    with ``EVENTS`` when there is something to log.
    """
    flags = _step(ds, rx, vals, itab, ftab, meta, txidx, lea, th, ride, models, roll, work,
                  frames, times, blob, n_frames, arrival, step, now, force_out, status_out)
    if ds[D_NEW_FAULTS] != 0.0 or ds[D_CLEARED] != 0.0 or ds[D_ACTIVATED] != 0.0:
        flags |= EVENTS
    return flags


@njit(cache=True)
def _step(ds: NDArray[np.float64], rx: NDArray[np.float64], vals: NDArray[np.float64],
          itab: NDArray[np.int64], ftab: NDArray[np.float64], meta: NDArray[np.int64],
          txidx: NDArray[np.int64], lea: NDArray[np.float64], th: NDArray[np.float64],
          ride: NDArray[np.float64], models: NDArray[np.float64], roll: NDArray[np.float64],
          work: NDArray[np.float64], frames: NDArray[np.int64], times: NDArray[np.float64],
          blob: bytes, n_frames: int, arrival: bool, step: bool, now: float,
          force_out: NDArray[np.uint8], status_out: NDArray[np.uint8]) -> int:
    off = 0
    for i in range(n_frames):
        size = frames[1, i]
        status = _receive(ds, rx, vals, itab, ftab, meta, work, frames[0, i],
                          blob[off:off + size], times[i] if arrival else now)
        if status < 0:
            ds[D_FOREIGN] += 1.0
        frames[2, i] = status
        off += size
    if not step:
        return 0
    _check_timeouts(ds, rx, meta, work, now)
    _update_state(ds, rx, vals, meta, ride, models, roll, work, now)
    _commands(ds, rx, vals, meta, ride, models, roll, work, now)
    step_corners(work[W_DEMAND:W_DEMAND + 4], lea, th, work[W_VEL:W_VEL + 4],
                 ds[P_RESISTANCE], ds[P_FORCE_CONSTANT], work[W_CMD:W_CMD + 4],
                 work[W_FORCE:W_FORCE + 4], work[W_LIMIT:W_LIMIT + 4],
                 work[W_POWER:W_POWER + 4])
    if ds[D_HAVE + RX_STATE] != 0.0:
        ds[D_TICK] = int(vals[RX_STATE, meta[M_TICK]])
    k = int(ds[D_STEP])
    flags = 0
    if k % meta[M_FORCE_EVERY] == 0:
        work[W_FORCE_SRC] = ds[D_STATE]
        work[W_FORCE_SRC + 1] = ds[D_TICK]
        bad = _pack(ds, itab, ftab, meta, txidx, work, TX_FORCE, D_FORCE_COUNTER, force_out)
        if bad >= 0:
            ds[D_BAD] = bad
            return NAN_FORCE
        flags |= SENT_FORCE
    if k % meta[M_STATUS_EVERY] == 0:
        _status_source(ds, th, work)
        bad = _pack(ds, itab, ftab, meta, txidx, work, TX_STATUS, D_STATUS_COUNTER,
                    status_out)
        if bad >= 0:
            ds[D_BAD] = bad
            return flags | NAN_STATUS
        flags |= SENT_STATUS
    ds[D_STEP] = k + 1
    return flags
