"""The emulated LEA drive/controller: the DUT that CI runs in place of the real one.

:class:`EmulatedDrive` is I/O-free: a caller hands it the frames it received
(:meth:`EmulatedDrive.receive`) and steps it on its own clock
(:meth:`EmulatedDrive.step` every ``dt``), and it returns the frames to send.
So a lockstep virtual clock and a real-time loop drive the same code.
:class:`DriveNode` puts it on a python-can bus.

Per step and corner it

1. runs the paper's controller, as ``RigControl`` asks: ride control
   (:class:`learig.control.ride.RideController`, a delay-aware LQR gain from
   :mod:`learig.calibration.lqr`) on ``x1..x4`` from ``StrutTruth`` (``x1, x3,
   x4``, plant truth) and ``StrutState`` (``x2``), plus open-loop roll control
   on ``BodyMotion``'s lateral acceleration at ``RollCancellation``
   (:class:`learig.control.roll.ChassisController`, gains from
   :func:`learig.calibration.roll.design_roll_gain`); or it emulates a passive
   damper, or follows the rig's force-test setpoint;
2. limits the command to the thermal force limit
   (:class:`learig.drivers.thermal.WindingThermal`, derating above
   ``derate_start``) and the peak force;
3. models the LEA (:class:`learig.lea.LeaActuator`: 10 ms delay, 100 Hz lag,
   5000 N clamp), its winding temperature and its DC-link power
   (:func:`learig.lea.electrical_power`, negative when regenerating);
4. sends ``ForceDemand`` (command and actual force, 1 kHz) and
   ``DriveStatus`` (100 Hz) at the DBC's cycle times.

Faults (latched): strut state timeout or E2E failure (``StrutState`` or
``StrutTruth``), ``RigControl`` timeout or E2E failure, E-stop. On a fault the
command ramps linearly from its value at the fault to the safe target within
``ramp_time`` (E-stop: zero at once); the safe target is zero or, with
``safe_state="passive"``, passive damping on the last usable strut velocity.
So the actual force settles within ``timeout + ramp_time + delay + 5 tau``
(the timeout applies only to a lost stream). A fault clears only when, after
the last failure, the rig gave an explicit re-enable (a 0 -> 1 edge of
``RigEnable``), E-stop is released, and both strut streams have been clean
for ``clean_frames`` frames in a row (and ``RigControl`` for two).
"""

from __future__ import annotations

import enum
import json
import logging
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from operator import itemgetter
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import can
import numpy as np
import yaml
from numpy.typing import NDArray

from learig.control.ride import RIDE_PEAK, RideController
from learig.control.roll import ChassisController, RollController
from learig.drivers.bus import BusMonitor, data_frame
from learig.drivers.corners import step_corners
from learig.drivers.database import RigDatabase, load_database
from learig.drivers.e2e import E2EStatus
from learig.drivers.endpoint import RxEndpoint, TxEndpoint
from learig.drivers.thermal import ThermalParams, WindingThermal, winding_row
from learig.errors import BusError, ConfigError
from learig.lea import LeaActuator, lea_row
from learig.plant_rt.params import ParamSet, load_params

if TYPE_CHECKING:
    from learig.control.gains import RideGain, RollGain

log = logging.getLogger(__name__)

#: Corner suffixes of the DBC signals, and their axle.
CORNERS = ("FL", "FR", "RL", "RR")
AXLE: dict[str, Literal["front", "rear"]] = {"FL": "front", "FR": "front",
                                             "RL": "rear", "RR": "rear"}


class DriveState(enum.IntEnum):
    """``DriveState`` signal values (see the DBC's value table)."""

    INIT = 0
    DISABLED = 1
    ACTIVE = 2
    RAMP_DOWN = 3
    SAFE = 4


class RigMode(enum.IntEnum):
    """``RigMode`` signal values."""

    OFF = 0
    PASSIVE = 1
    RIDE = 2
    FORCE_TEST = 3


class Fault(enum.IntFlag):
    """Latched faults; names match the ``DriveStatus`` flag signals ``Fault<Name>``."""

    NONE = 0
    STRUT_TIMEOUT = 1
    STRUT_E2E = 2
    RIG_TIMEOUT = 4
    RIG_E2E = 8
    ESTOP = 16


_FAULT_SIGNALS = {Fault.STRUT_TIMEOUT: "FaultStrutTimeout", Fault.STRUT_E2E: "FaultStrutE2E",
                  Fault.RIG_TIMEOUT: "FaultRigTimeout", Fault.RIG_E2E: "FaultRigE2E",
                  Fault.ESTOP: "FaultEStop"}


@dataclass(frozen=True)
class DriveConfig:
    """Behaviour of the emulated drive.

    Attributes
    ----------
    dt : float
        Control step, s (the gain's sample time).
    ramp_time : float
        Time to ramp the command to the safe target after a fault, s.
    safe_state : {"zero", "passive"}
        Safe target: zero force, or passive damping emulation.
    passive_damping : float
        Damping rate of the passive emulation (and of ``RigMode`` passive), N s/m.
    clean_frames : int
        Usable strut frames in a row needed before a re-enable clears a fault.
    strut_timeout : float or None
        Strut-state timeout, s; ``None`` takes the DBC's ``E2ETimeoutMs``.
    rig_timeout : float or None
        ``RigControl`` timeout, s; ``None`` takes the DBC's.
    thermal : ThermalParams
        Winding thermal model and derating.
    """

    dt: float = 1e-3
    ramp_time: float = 0.020
    safe_state: Literal["zero", "passive"] = "zero"
    passive_damping: float = 1500.0
    clean_frames: int = 20
    strut_timeout: float | None = None
    rig_timeout: float | None = None
    thermal: ThermalParams = field(default_factory=ThermalParams)

    def __post_init__(self) -> None:
        if self.safe_state not in ("zero", "passive"):
            raise ConfigError("drive config", "safe_state",
                              f"{self.safe_state!r}: expected 'zero' or 'passive'")
        for name in ("dt", "ramp_time"):
            if not getattr(self, name) > 0:
                raise ConfigError("drive config", name, "must be positive")
        if self.clean_frames < 1:
            raise ConfigError("drive config", "clean_frames", "must be at least 1")


def default_gains(params: ParamSet, dt: float = 1e-3, alpha: float | None = None,
                  beta: float | None = None) -> dict[str, RideGain]:
    """Delay-aware LQR gains for the front and rear corners.

    Default: the active ``lqr`` calibration record (``learig calibrate lqr``, shipped as
    ``learig/data/calibration/ride_gains.json``), see
    :func:`learig.calibration.lqr_design.ride_gains`. With ``alpha`` and ``beta``
    (1/s^4) given, the delay-aware design with those weights instead.
    """
    if alpha is None or beta is None:
        from learig.calibration.lqr_design import ride_gains

        return ride_gains(params, dt)
    from learig.calibration.lqr import design_delay_aware

    return {axle: design_delay_aware(params.quarter_car(axle, active=True), params.actuator,
                                     alpha, beta, dt=dt)
            for axle in ("front", "rear")}


def _default_roll_gain(params: ParamSet, ride: Mapping[str, RideGain]) -> RollGain:
    from learig.calibration.roll import design_roll_gain

    return design_roll_gain(params, ride)  # type: ignore[arg-type]


def load_gain_file(path: str | Path) -> dict[str, RideGain]:
    """Read ride gains from a JSON or YAML file.

    The file holds either one gain (``K``, ``alpha``, ``beta``, ``dt``,
    ``n_delay``, and for a levelled gain ``level_hz``, ``level_weight``) used on
    every corner, or a mapping ``front:``/``rear:`` (or per corner ``FL:`` ...)
    of such gains, or an ``lqr`` calibration record
    (``learig calibrate lqr``), validated and its ``payload.gains`` used.

    Raises
    ------
    ConfigError
        Naming the file and the field for a missing or bad entry.
    """
    from learig.control.gains import RideGain

    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
        data = json.loads(text) if source.endswith(".json") else yaml.safe_load(text)
    except OSError as err:
        raise ConfigError(source, "", f"cannot read: {err.strerror}") from err
    except (ValueError, yaml.YAMLError) as err:
        raise ConfigError(source, "", f"not valid JSON/YAML: {err}") from err
    from learig.calibration.records import is_record

    if is_record(data):
        from learig.calibration.lqr_design import ROUTINE
        from learig.calibration.records import parse_record

        data = parse_record(data, source, routine=ROUTINE).payload.get("gains")
    if not isinstance(data, Mapping):
        raise ConfigError(source, "", "expected a mapping")

    def one(d: object, where: str) -> RideGain:
        if not isinstance(d, Mapping) or "K" not in d:
            raise ConfigError(source, where, "expected a mapping with a K list")
        try:
            K = np.asarray(d["K"], dtype=float).ravel()
        except (TypeError, ValueError) as err:
            raise ConfigError(source, f"{where}K".lstrip("."), f"not numbers: {err}") from err
        level_hz = float(d.get("level_hz", 0.0))
        extra = 1 if level_hz > 0 else 0
        n_delay = int(d.get("n_delay", max(0, K.size - 5 - extra)))
        if K.size not in (4, 5 + n_delay + extra):
            raise ConfigError(source, f"{where}K".lstrip("."),
                              f"{K.size} gains; expected 4 or 5 + n_delay (+1 levelled) = "
                              f"{5 + n_delay + extra}")
        return RideGain(K=K, alpha=float(d.get("alpha", math.nan)),
                        beta=float(d.get("beta", math.nan)),
                        dt=None if d.get("dt") is None else float(d["dt"]), n_delay=n_delay,
                        level_hz=level_hz, level_weight=float(d.get("level_weight", 0.0)))

    if "K" in data:
        g = one(data, "")
        return {"front": g, "rear": g}
    out = {}
    for key, val in data.items():
        if key not in ("front", "rear", *CORNERS):
            raise ConfigError(source, str(key), "unknown key; expected front, rear or FL..RR")
        out[str(key)] = one(val, f"{key}.")
    return out


class EmulatedDrive:
    """The drive/controller of four LEA struts, I/O-free, stepped every ``config.dt``.

    Parameters
    ----------
    params : ParamSet, optional
        Vehicle and actuator parameters (default the shipped Table 1 set).
    gains : mapping, optional
        Ride gains by axle (``front``, ``rear``) or corner (``FL`` ...);
        default :func:`default_gains`.
    config : DriveConfig, optional
        Behaviour (ramp, safe state, timeouts, thermal).
    database : RigDatabase, optional
        The DBC (default the shipped one).
    roll_gain : RollGain, optional
        Roll-control gains for full cancellation; default
        :func:`learig.calibration.roll.design_roll_gain` with the ride gains.
    """

    def __init__(self, params: ParamSet | None = None,
                 gains: Mapping[str, RideGain] | None = None,
                 config: DriveConfig | None = None,
                 database: RigDatabase | None = None,
                 roll_gain: RollGain | None = None) -> None:
        self.params = params or load_params()
        self.config = cfg = config or DriveConfig()
        self.db = rdb = database or load_database()
        act = self.params.actuator
        self.actuator = act
        gains = dict(gains) if gains is not None else default_gains(self.params, cfg.dt)
        self.controllers = {}
        for c in CORNERS:
            g = gains.get(c, gains.get(AXLE[c]))
            if g is None:
                raise ConfigError("gains", c, f"no gain for corner {c} or axle {AXLE[c]}")
            if g.dt is not None and abs(g.dt - cfg.dt) > 1e-12:
                raise ConfigError("gains", c, f"gain sample time {g.dt} s != drive step {cfg.dt} s")
            self.controllers[c] = RideController(g, act.peak_force)
        self.roll_gain = roll_gain if roll_gain is not None else _default_roll_gain(
            self.params, {a: self.controllers[c].gain for a, c in (("front", "FL"),
                                                                   ("rear", "RL"))})
        self.chassis = ChassisController([self.controllers[c] for c in CORNERS], None, act,
                                         cfg.dt)
        self._cancellation = 0.0
        self._cancel_raw = 0.0  # the RollCancellation value last applied, %
        # The four LEAs and windings keep their state in the rows of two arrays, which
        # the compiled step (step_corners) advances in one call.
        self._lea_rows = np.zeros((4, lea_row(act, cfg.dt).size))
        self._th_rows = np.zeros((4, winding_row(act, cfg.thermal, cfg.dt).size))
        self.lea = {c: LeaActuator(act, cfg.dt, row=self._lea_rows[i])
                    for i, c in enumerate(CORNERS)}
        self.thermal = {c: WindingThermal(act, cfg.thermal, cfg.dt, row=self._th_rows[i])
                        for i, c in enumerate(CORNERS)}
        self._th = list(self.thermal.values())  # in corner order, for DriveStatus

        self.rx_state = RxEndpoint(rdb, "StrutState", cfg.strut_timeout)
        self.rx_truth = RxEndpoint(rdb, "StrutTruth", cfg.strut_timeout)
        self.rx_rig = RxEndpoint(rdb, "RigControl", cfg.rig_timeout)
        self.rx_body = RxEndpoint(rdb, "BodyMotion")
        self._rx = {e.frame_id: e for e in (self.rx_state, self.rx_truth, self.rx_rig,
                                            self.rx_body)}
        # What each protected stream's timeout latches (body motion feeds no controller
        # yet: polled, never latched), looked up once.
        self._watch = tuple(
            (ep.frame_id, ep.receiver,
             Fault.RIG_TIMEOUT if ep is self.rx_rig else
             Fault.NONE if ep is self.rx_body else Fault.STRUT_TIMEOUT,
             "RigControl timeout" if ep is self.rx_rig else f"{ep.name} timeout")
            for ep in (self.rx_state, self.rx_truth, self.rx_rig, self.rx_body)
            if ep.receiver is not None)
        self.tx_force = TxEndpoint(rdb, "ForceDemand")
        self.tx_status = TxEndpoint(rdb, "DriveStatus")
        self._force_every = rdb["ForceDemand"].every(cfg.dt)
        self._status_every = rdb["DriveStatus"].every(cfg.dt)
        # Signal positions in the decoded tuples (RxEndpoint.last), looked up once.
        st, tr, rg = self.rx_state.index, self.rx_truth.index, self.rx_rig.index
        self._get_vel = itemgetter(*(st(f"StrutVel_{c}") for c in CORNERS))
        self._i_state = tuple((tr(f"TyreDefl_{c}"), st(f"StrutDisp_{c}"), tr(f"WheelVel_{c}"),
                               tr(f"BodyVel_{c}")) for c in CORNERS)
        self._i_plant_tick = st("StrutState_PlantTick")
        self._i_mode, self._i_enable = rg("RigMode"), rg("RigEnable")
        self._i_estop, self._i_cancel = rg("RigEStop"), rg("RollCancellation")
        self._get_setpoints = itemgetter(*(rg(f"ForceSetpoint_{c}") for c in CORNERS))
        self._i_lat = self.rx_body.index("LatAccel")
        # ForceDemand in codec order from [state, tick, 0, command x 4, force x 4].
        src = {"DriveState": 0, "ForceDemand_StateTick": 1,
               **{f"ForceDemand_{c}": 3 + i for i, c in enumerate(CORNERS)},
               **{f"ForceActual_{c}": 7 + i for i, c in enumerate(CORNERS)}}
        self._force_index = np.array([src.get(n, 2) for n in self.tx_force.codec.signal_names])
        # DriveStatus in codec order from [state, rx errors, 0, overtemp, fault flags x 5,
        # then per corner: force, current, power, temperature, limit, derate].
        src = {"DriveStatusState": 0, "RxE2EErrors": 1, "FaultOvertemp": 3,
               **{name: 4 + i for i, name in enumerate(_FAULT_SIGNALS.values())}}
        for i, c in enumerate(CORNERS):
            for j, n in enumerate(("StatusForce", "PhaseCurrent", "DcLinkPower", "WindingTemp",
                                   "ForceLimit", "Derate")):
                src[f"{n}_{c}"] = 9 + 6 * i + j
        self._status_index = np.array([src.get(n, 2)
                                       for n in self.tx_status.codec.signal_names])
        self._fault_bits = tuple(int(flag) for flag in _FAULT_SIGNALS)

        self.state = DriveState.INIT
        self.faults = Fault.NONE
        # Per corner (FL, FR, RL, RR); the dict views are the properties below.
        # [state, tick, 0, command x 4, force x 4]: ForceDemand's source, which the
        # compiled corner step writes into through the two views.
        self._force_src = np.zeros(11)
        self._cmd = self._force_src[3:7]
        self._force = self._force_src[7:11]
        self._power = np.zeros(4)
        self._limit = np.full(4, act.peak_force)
        self._demand = np.zeros(4)  # the controller's demand before the limits, N
        self._states = np.zeros(16)  # x1..x4 per corner, the ride controllers' input
        self._vel = np.zeros(4)  # strut velocities, m/s
        # x1..x4 per corner from StrutTruth's values followed by StrutState's.
        nt = len(self.rx_truth.codec.signal_names)
        self._get_states = itemgetter(*(j if k != 1 else nt + j
                                        for quad in self._i_state
                                        for k, j in enumerate(quad)))
        self.step_count = 0
        self.rx_failures = 0
        self._seen: set[int] = set()
        self._got: set[int] = set()
        self._enable = 0  # last applied RigEnable (power-up: 0, so a first 1 is an edge)
        self._edge = False  # a 0 -> 1 edge of RigEnable not yet used
        self._ramp_from = [0.0] * 4
        self._ramp_t0 = 0.0
        self._tick = 0
        self._warm_up()

    def _warm_up(self) -> None:
        """Call the compiled step once on scratch state: the first call of a process loads
        the code (tenths of a second), which must not land in a real-time step."""
        scratch = ChassisController(None, None, self.actuator, self.config.dt)
        z = np.zeros(16)
        scratch.step(z, z[:4], 0.0, z[4:8])
        step_corners(z[:4], self._lea_rows.copy(), self._th_rows.copy(), z[:4], 0.0, 1.0,
                     z[4:8], z[8:12], z[12:16], z[:4].copy())

    # -- per-corner views -----------------------------------------------------------------
    @property
    def command(self) -> dict[str, float]:
        """Force command sent to each LEA in the last step (after the limits), N."""
        return dict(zip(CORNERS, self._cmd.tolist(), strict=True))

    @property
    def force(self) -> dict[str, float]:
        """Actual force of each LEA after the last step, N."""
        return dict(zip(CORNERS, self._force.tolist(), strict=True))

    @property
    def power(self) -> dict[str, float]:
        """DC-link power of each LEA in the last step, W (negative: regenerating)."""
        return dict(zip(CORNERS, self._power.tolist(), strict=True))

    @property
    def limit(self) -> dict[str, float]:
        """Force limit of each LEA now (thermal derating), N."""
        return dict(zip(CORNERS, self._limit.tolist(), strict=True))

    # -- receive ------------------------------------------------------------------------
    def receive(self, frame_id: int, data: bytes | bytearray, now: float) -> E2EStatus | None:
        """Take one received frame at ``now`` (s); returns its E2E status (None: not ours)."""
        ep = self._rx.get(frame_id)
        if ep is None:
            return None
        status = ep.check(data, now)
        self._got.add(frame_id)
        if status is _REPEATED or status is _WRONG_SEQUENCE or status is _ERROR:  # failure
            self.rx_failures += 1
            if ep is self.rx_rig:
                self._latch(Fault.RIG_E2E, now, f"RigControl E2E {status.name}")
            elif ep is not self.rx_body:  # body motion feeds no controller yet
                self._latch(Fault.STRUT_E2E, now, f"{ep.name} E2E {status.name}")
        elif status is _OK or status is _OK_SOME_LOST:  # usable
            self._seen.add(frame_id)
            if ep is self.rx_rig:
                self._apply_rig(now)
        return status

    def _apply_rig(self, now: float) -> None:
        v = self.rx_rig.last
        assert v is not None
        enable = int(v[self._i_enable])
        if enable and not self._enable:
            self._edge = True
        self._enable = enable
        if v[self._i_estop]:
            if not self.faults & Fault.ESTOP:
                self._cmd[:] = 0.0
            self._latch(Fault.ESTOP, now, "E-stop")

    def _latch(self, fault: Fault, now: float, why: str) -> None:
        if not self.faults & fault:
            log.warning("drive fault %s at t=%.4f s: %s", fault.name, now, why)
        self.faults |= fault
        self._edge = False  # a re-enable must come after the last failure
        if self.state in (DriveState.ACTIVE, DriveState.DISABLED, DriveState.INIT):
            self._start_ramp(now)
            self.state = DriveState.RAMP_DOWN

    def _start_ramp(self, now: float) -> None:
        self._ramp_from = self._cmd.tolist()
        self._ramp_t0 = now

    # -- step ---------------------------------------------------------------------------
    def _streams_clean(self, now: float) -> bool:
        n = self.config.clean_frames
        for ep in (self.rx_state, self.rx_truth):
            rec = ep.receiver
            if rec is None or rec.consecutive_ok < n or rec.timed_out(now):
                return False
        r = self.rx_rig.receiver
        return r is not None and r.consecutive_ok >= 2 and not r.timed_out(now)

    def _check_timeouts(self, now: float) -> None:
        got, seen = self._got, self._seen
        for fid, rec, fault, why in self._watch:
            if fid not in got:
                rec.poll(now)
            if fid in seen and fault and rec.timed_out(now):
                self._latch(fault, now, why)
        got.clear()

    def _update_state(self, now: float) -> None:
        rig = self.rx_rig.last
        mode = int(rig[self._i_mode]) if rig is not None else RigMode.OFF
        if self.faults:
            estop = bool(rig[self._i_estop]) if rig is not None else True
            if self._edge and not estop and self._streams_clean(now):
                log.warning("drive faults %s cleared by re-enable at t=%.4f s",
                            self.faults.name, now)
                self.faults = Fault.NONE
                self._edge = False
                if self._enable and mode != RigMode.OFF:
                    self._activate(now)
                else:
                    self.state = DriveState.DISABLED
            elif self.state == DriveState.RAMP_DOWN \
                    and now - self._ramp_t0 >= self.config.ramp_time:
                self.state = DriveState.SAFE
            return
        if self.state == DriveState.ACTIVE:
            if not self._enable or mode == RigMode.OFF:
                self._start_ramp(now)
                self.state = DriveState.DISABLED
            return
        # INIT or DISABLED: wait for clean streams and an enable edge.
        clean = self._streams_clean(now)
        if self.state == DriveState.INIT and clean:
            self.state = DriveState.DISABLED
        if self._edge and clean and self._enable and mode != RigMode.OFF:
            self._edge = False
            self._activate(now)

    def safe_state_bound(self, lost_stream: bool = True) -> float:
        """Upper bound from the last good frame to a settled safe force, s.

        ``strut timeout + ramp_time + delay + 5 tau + dt`` (the timeout only
        for a lost stream, not for a failed frame); after it the actual
        force is within 1 % of its value at the fault of the safe target.
        """
        rec = self.rx_state.receiver
        timeout = rec.timeout if (lost_stream and rec is not None) else 0.0
        act = self.actuator
        return (timeout + self.config.ramp_time + act.delay + 5 * act.time_constant
                + self.config.dt)

    def _set_roll(self, cancellation: float) -> None:
        c = min(max(cancellation, 0.0), 1.0)
        if c != self._cancellation:
            self._cancellation = c
            self.chassis.roll = RollController(self.roll_gain, c, dt=self.config.dt) if c else None

    def _activate(self, now: float) -> None:
        self.chassis.reset()
        self.state = DriveState.ACTIVE
        log.info("drive active at t=%.4f s", now)

    def _ramp(self, now: float, target: list[float]) -> list[float]:
        k = max(0.0, 1.0 - (now - self._ramp_t0) / self.config.ramp_time)
        return [t + (f - t) * k for t, f in zip(target, self._ramp_from, strict=True)]

    def _commands(self, now: float) -> NDArray[np.float64]:
        """The controller's demands for this step (before the limits), N."""
        st, tr, rig = self.rx_state.last, self.rx_truth.last, self.rx_rig.last
        out = self._demand
        if st is not None:
            v = self._vel
            v[0], v[1], v[2], v[3] = self._get_vel(st)
        if self.state == _ACTIVE:
            assert st is not None and tr is not None and rig is not None
            mode = int(rig[self._i_mode])
            if mode == _RIDE:
                cancel = rig[self._i_cancel]
                if cancel != self._cancel_raw:  # a new roll controller only on a change
                    self._cancel_raw = cancel
                    self._set_roll(cancel / 100.0)
                body, rec = self.rx_body.last, self.rx_body.receiver
                fresh = body is not None and rec is not None and not rec.timed_out(now)
                ay = body[self._i_lat] if fresh else 0.0  # stale roll input: no roll force
                chassis = self.chassis
                # the ride part clamps at the thermal limit, so its command history
                # matches what the LEA gets
                chassis.ride_rows[:, RIDE_PEAK] = self._limit
                self._states[:] = self._get_states(tr + st)
                chassis.step(self._states, self._force, ay, out)
                return out
            if mode == RigMode.PASSIVE:
                pd = self.config.passive_damping
                out[:] = [-pd * v for v in self._vel.tolist()]
            elif mode == RigMode.FORCE_TEST:
                out[:] = self._get_setpoints(rig)
            else:
                out[:] = 0.0
        elif self.faults & Fault.ESTOP:
            out[:] = 0.0
        elif self.state == DriveState.DISABLED:
            out[:] = self._ramp(now, [0.0] * 4)
        elif self.state in (DriveState.RAMP_DOWN, DriveState.SAFE):
            out[:] = self._ramp(now, self._safe_target(now))
        else:
            out[:] = 0.0
        return out

    def _safe_target(self, now: float) -> list[float]:
        if self.config.safe_state == "zero":
            return [0.0] * 4
        rec = self.rx_state.receiver
        fresh = rec is not None and not rec.timed_out(now)
        pd = self.config.passive_damping
        return [(-pd * v if fresh else 0.0) for v in self._vel.tolist()]

    def step(self, now: float) -> list[tuple[int, bytes]]:
        """Advance one control step at time ``now`` (s); return ``(frame id, bytes)`` to send.

        Call it every ``config.dt`` after handing over the frames received
        since the last step (:meth:`receive`).
        """
        self._check_timeouts(now)
        self._update_state(now)
        act = self.actuator
        step_corners(self._commands(now), self._lea_rows, self._th_rows, self._vel,
                     act.winding_resistance, act.force_constant, self._cmd, self._force,
                     self._limit, self._power)
        st = self.rx_state.last
        if st is not None:
            self._tick = int(st[self._i_plant_tick])
        out = []
        if self.step_count % self._force_every == 0:
            src = self._force_src
            src[0], src[1] = int(self.state), self._tick
            out.append((self.tx_force.frame_id,
                        self.tx_force.frame_from(src, self._force_index)))
        if self.step_count % self._status_every == 0:
            out.append((self.tx_status.frame_id,
                        self.tx_status.frame_from(np.array(self._status_source(), np.float64),
                                                  self._status_index)))
        self.step_count += 1
        return out

    def _status_source(self) -> list[float]:
        """:meth:`_status_values` as the list ``_status_index`` reads (the same values)."""
        act = self.actuator
        faults = int(self.faults)
        end = self.config.thermal.derate_end
        out = [int(self.state), min(self.rx_failures, 0xFFFF), 0,
               int(any(t.temperature >= end for t in self._th)),
               *(1 if faults & bit else 0 for bit in self._fault_bits)]
        kf, peak = act.force_constant, act.peak_force
        for f, p, th, lim in zip(self._force.tolist(), self._power.tolist(), self._th,
                                 self._limit.tolist(), strict=True):
            out += (f, f / kf, p, th.temperature, lim, int(lim < peak))
        return out

    def _status_values(self) -> dict[str, float]:
        act, th = self.actuator, self.config.thermal
        v: dict[str, float] = {"DriveStatusState": int(self.state),
                               "RxE2EErrors": min(self.rx_failures, 0xFFFF)}
        for flag, name in _FAULT_SIGNALS.items():
            v[name] = 1 if self.faults & flag else 0
        v["FaultOvertemp"] = int(any(t.temperature >= th.derate_end for t in self._th))
        force, power, limit = self._force.tolist(), self._power.tolist(), self._limit.tolist()
        for i, c in enumerate(CORNERS):
            f = force[i]
            v[f"StatusForce_{c}"] = f
            v[f"PhaseCurrent_{c}"] = f / act.force_constant
            v[f"DcLinkPower_{c}"] = power[i]
            v[f"WindingTemp_{c}"] = self._th[i].temperature
            v[f"ForceLimit_{c}"] = limit[i]
            v[f"Derate_{c}"] = int(limit[i] < act.peak_force)
        return v


_OK, _OK_SOME_LOST = E2EStatus.OK, E2EStatus.OK_SOME_LOST
_REPEATED, _WRONG_SEQUENCE, _ERROR = (E2EStatus.REPEATED, E2EStatus.WRONG_SEQUENCE,
                                      E2EStatus.ERROR)
# Enum members as module constants: a class attribute lookup per use costs in the step.
_ACTIVE, _RIDE = DriveState.ACTIVE, RigMode.RIDE


class DriveNode:
    """An :class:`EmulatedDrive` on a python-can bus.

    Parameters
    ----------
    bus : can.BusABC
        The rig bus (CAN FD).
    drive : EmulatedDrive
        The drive.

    Attributes
    ----------
    arrival_time : bool
        Check frames at their receive timestamps (real time) instead of the step time.
    max_step_gap : float
        Longest wall-clock gap between two steps of :meth:`run`, s.
    tx_errors : int
        Frames the bus refused to send (logged).
    """

    def __init__(self, bus: can.BusABC, drive: EmulatedDrive) -> None:
        self.bus = bus
        self.drive = drive
        self.monitor = BusMonitor(bus)
        self.arrival_time = False
        self.tx_errors = 0
        self.max_step_gap = 0.0
        self.max_step_gap_at = 0.0
        self._fd = {ep.frame_id: ep.is_fd for ep in (drive.tx_force, drive.tx_status)}

    def step(self, now: float, msgs: Sequence[can.Message] | None = None) -> None:
        """Receive what is waiting (or take ``msgs``), step the drive at ``now`` (s), send
        its frames.

        With :attr:`arrival_time` (set by :meth:`run`) each frame is checked
        at its arrival time, from the bus's receive timestamp (wall clock),
        so a late step of this process is not mistaken for a late sender;
        otherwise (lockstep) at ``now``.
        """
        if msgs is None:
            msgs = self.monitor.drain()
        receive = self.drive.receive
        if self.arrival_time:
            wall = time.time()
            for msg in msgs:
                t = now
                if msg.timestamp:
                    t = now - min(max(wall - msg.timestamp, 0.0), 1.0)
                receive(msg.arbitration_id, msg.data, t)
        else:
            for msg in msgs:
                receive(msg.arbitration_id, msg.data, now)
        for fid, data in self.drive.step(now):
            fd = self._fd[fid]
            try:
                self.bus.send(data_frame(fid, data, fd))
            except can.CanError as err:
                # A real drive keeps controlling when a frame cannot go out; the plant
                # sees the gap through E2E. Logged, counted, never silent.
                self.tx_errors += 1
                if self.tx_errors == 1 or self.tx_errors % 1000 == 0:
                    log.error("send of 0x%03X failed (%d so far): %s", fid, self.tx_errors,
                              err)

    def run_lockstep(self, duration: float | None = None,
                     stop: Callable[[], bool] | None = None, poll: float = 0.05) -> int:
        """Step once per plant cycle, at the plant's time; return the steps run.

        The lockstep DUT for ``learig plant --lockstep`` over a real bus: the plant
        sends a cycle's frames and waits for the answer. A cycle starts with its
        ``StrutState`` (whose ``StrutState_PlantTick`` is the cycle ``k``) and holds
        the frames due in it by the DBC's cycle times; once they are all in (or
        the next cycle starts: a frame was lost) the drive steps at ``k * dt``,
        checking every frame at that time, and answers. Time is the plant's, so
        the run is what the in-process lockstep gives, whatever the bus's latency.

        Parameters
        ----------
        duration : float, optional
            Wall-clock seconds to run (default: until ``stop()`` is true).
        stop : callable, optional
            Polled between frames.
        poll : float
            Longest wait for a frame before polling ``stop`` and the duration, s.
        """
        drive, bus = self.drive, self.bus
        dt = drive.config.dt
        state = drive.rx_state
        i_tick = state.index("StrutState_PlantTick")
        # Cycles between the plant's frames of each message, as the plant sends them.
        every = {ep.frame_id: drive.db[ep.name].every(dt)
                 for ep in (drive.rx_state, drive.rx_truth, drive.rx_body, drive.rx_rig)}
        self.arrival_time = False
        t0 = time.monotonic()
        pending: list[can.Message] = []
        expected: set[int] = set()
        cycle: int | None = None
        steps = 0

        def answer(k: int) -> None:
            nonlocal steps, pending
            self.step(k * dt, pending)
            if steps % 100 == 0:
                self.monitor.poll_state()  # a bus-state change is logged, as in run()
            steps += 1
            pending = []

        while not ((duration is not None and time.monotonic() - t0 >= duration)
                   or (stop is not None and stop())):
            try:
                msg = bus.recv(poll)
            except can.CanError as err:
                raise BusError(f"receive failed on {bus.channel_info}: {err}") from err
            if msg is None or (msg.is_error_frame and not self.monitor.accept(msg)):
                continue
            fid = msg.arbitration_id
            if fid == state.frame_id and len(msg.data) == state.codec.length:
                if cycle is not None:  # the last cycle's frames did not all come
                    answer(cycle)
                cycle = int(state.codec.decode_values(msg.data)[i_tick])
                expected = {f for f, n in every.items() if cycle % n == 0}
            pending.append(msg)
            expected.discard(fid)
            if cycle is not None and not expected:
                answer(cycle)
                cycle = None
        return steps

    def run(self, duration: float | None = None,
            stop: Callable[[], bool] | None = None) -> int:
        """Step in real time at ``config.dt`` with absolute deadlines; return the steps run.

        Parameters
        ----------
        duration : float, optional
            Seconds to run (default: until ``stop()`` is true).
        stop : callable, optional
            Polled every step.
        """
        dt = self.drive.config.dt
        self.arrival_time = True
        t0 = time.monotonic()
        k = 0
        overruns = 0
        last = 0.0
        self.max_step_gap = 0.0
        self.max_step_gap_at = 0.0
        while True:
            now = time.monotonic() - t0
            if (duration is not None and now >= duration) or (stop is not None and stop()):
                break
            if k and now - last > self.max_step_gap:
                self.max_step_gap = now - last
                self.max_step_gap_at = now
            last = now
            self.step(now)
            if k % 100 == 0:
                self.monitor.poll_state()
            k += 1
            deadline = k * dt
            slack = deadline - (time.monotonic() - t0)
            if slack > 0:
                time.sleep(slack)
            elif slack < -dt:
                overruns += 1
        if overruns:
            log.warning("drive loop overran its deadline by more than a step %d times in %d "
                        "steps; longest gap between steps %.1f ms at t=%.3f s", overruns, k,
                        1e3 * self.max_step_gap, self.max_step_gap_at)
        return k
