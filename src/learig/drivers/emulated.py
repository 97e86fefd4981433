"""The emulated LEA drive/controller: the DUT that CI runs in place of the real one.

:class:`EmulatedDrive` is I/O-free: a caller hands it the frames it received
(:meth:`EmulatedDrive.receive`) and steps it on its own clock
(:meth:`EmulatedDrive.step` every ``dt``), or both at once
(:meth:`EmulatedDrive.cycle`), and it returns the frames to send. So a
lockstep virtual clock and a real-time loop drive the same code.
:class:`DriveNode` puts it on a python-can bus. The step itself is compiled
(:mod:`learig.drivers.drivecore`, one call per step on the drive's arrays);
this class builds those arrays, gives the views a caller reads (state,
faults, forces, the E2E receivers), and logs what the step reports.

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
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import can
import numpy as np
import yaml

from learig.control.ride import RideController
from learig.control.roll import ROLL_LAST, ChassisController
from learig.drivers import drivecore as dc
from learig.drivers import framepack as fp
from learig.drivers.bus import BusMonitor, data_frame
from learig.drivers.database import RigDatabase, load_database
from learig.drivers.e2e import E2E_ROW, E2EStatus, e2e_check
from learig.drivers.endpoint import RxEndpoint, TxEndpoint
from learig.drivers.thermal import ThermalParams, WindingThermal, winding_row
from learig.errors import BusError, ConfigError, DbcError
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
        #: Where the drive's events (faults latched and cleared, activation) go.
        self.log = log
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
        # The chassis controller owns the ride and roll-model rows; the compiled step
        # (drivecore.drive_cycle) advances them, with the roll row below.
        self.chassis = ChassisController([self.controllers[c] for c in CORNERS], None, act,
                                         cfg.dt)
        self._roll_row = np.zeros(ROLL_LAST + 4)
        # The four LEAs and windings keep their state in the rows of two arrays.
        self._lea_rows = np.zeros((4, lea_row(act, cfg.dt).size))
        self._th_rows = np.zeros((4, winding_row(act, cfg.thermal, cfg.dt).size))
        self.lea = {c: LeaActuator(act, cfg.dt, row=self._lea_rows[i])
                    for i, c in enumerate(CORNERS)}
        self.thermal = {c: WindingThermal(act, cfg.thermal, cfg.dt, row=self._th_rows[i])
                        for i, c in enumerate(CORNERS)}

        # The receivers' E2E state: rows of one array, which the compiled step checks on.
        # The endpoints give the codecs and receivers; the step decodes into its own
        # array (read it with received()), so their ``last`` stays None, and it keeps the
        # sent frames' E2E counters itself (the tx endpoints' senders are not used).
        self._rx_rows = np.zeros((4, E2E_ROW))
        self.rx_state = RxEndpoint(rdb, "StrutState", cfg.strut_timeout, row=self._rx_rows[0])
        self.rx_truth = RxEndpoint(rdb, "StrutTruth", cfg.strut_timeout, row=self._rx_rows[1])
        self.rx_rig = RxEndpoint(rdb, "RigControl", cfg.rig_timeout, row=self._rx_rows[2])
        self.rx_body = RxEndpoint(rdb, "BodyMotion", row=self._rx_rows[3])
        rxs = (self.rx_state, self.rx_truth, self.rx_rig, self.rx_body)
        self._rx = {e.frame_id: e for e in rxs}
        self.tx_force = TxEndpoint(rdb, "ForceDemand")
        self.tx_status = TxEndpoint(rdb, "DriveStatus")
        txs = (self.tx_force, self.tx_status)
        self._names = tuple(e.name for e in (*rxs, *txs))
        self._build_core(rxs, txs)
        self._warm_up()

    def _build_core(self, rxs: Sequence[RxEndpoint], txs: Sequence[TxEndpoint]) -> None:
        """The arrays of :func:`learig.drivers.drivecore.drive_cycle` (see its module)."""
        cfg, act, rdb = self.config, self.actuator, self.db
        codecs = [e.codec for e in (*rxs, *txs)]
        width = max(len(c.signal_names) for c in codecs)
        self._itab = np.zeros((6, width, 7), np.int64)
        self._ftab = np.zeros((6, width, 2))
        meta = np.zeros(dc.M_SIZE, np.int64)
        for m, (codec, ep) in enumerate(zip(codecs, (*rxs, *txs), strict=True)):
            n = len(codec.signal_names)
            e2e = rdb[ep.name].e2e
            # received: every signal decoded; sent: the E2E header packed as zero
            zero = () if m < 4 or e2e is None else (e2e.crc_signal, e2e.counter_signal)
            self._itab[m, :n], self._ftab[m, :n] = codec.pack_tables(zero)
            meta[dc.M_FID + m], meta[dc.M_LEN + m] = codec.frame_id, codec.length
            meta[dc.M_DATA_ID + m] = e2e.data_id if e2e is not None else fp.NO_E2E
            meta[dc.M_NSIG + m] = n
        st, tr, rg = self.rx_state.index, self.rx_truth.index, self.rx_rig.index
        for i, c in enumerate(CORNERS):
            meta[dc.M_VEL + i] = st(f"StrutVel_{c}")
            meta[dc.M_X1 + i], meta[dc.M_X2 + i] = tr(f"TyreDefl_{c}"), st(f"StrutDisp_{c}")
            meta[dc.M_X3 + i], meta[dc.M_X4 + i] = tr(f"WheelVel_{c}"), tr(f"BodyVel_{c}")
            meta[dc.M_SETPOINT + i] = rg(f"ForceSetpoint_{c}")
        meta[dc.M_TICK] = st("StrutState_PlantTick")
        meta[dc.M_MODE], meta[dc.M_ENABLE] = rg("RigMode"), rg("RigEnable")
        meta[dc.M_ESTOP], meta[dc.M_CANCEL] = rg("RigEStop"), rg("RollCancellation")
        meta[dc.M_LAT] = self.rx_body.index("LatAccel")
        meta[dc.M_FORCE_EVERY] = rdb["ForceDemand"].every(cfg.dt)
        meta[dc.M_STATUS_EVERY] = rdb["DriveStatus"].every(cfg.dt)
        meta[dc.M_CLEAN_FRAMES] = cfg.clean_frames
        meta[dc.M_SAFE_PASSIVE] = cfg.safe_state == "passive"
        self._meta = meta
        # Where the sent signals come from in the work array: ForceDemand from
        # [state, tick, 0, command x 4, force x 4], DriveStatus from [state, rx errors,
        # 0, overtemp, fault flags x 5, then per corner: force, current, power,
        # temperature, limit, derate].
        src = {"DriveState": 0, "ForceDemand_StateTick": 1,
               **{f"ForceDemand_{c}": 3 + i for i, c in enumerate(CORNERS)},
               **{f"ForceActual_{c}": 7 + i for i, c in enumerate(CORNERS)}}
        self._txidx = np.zeros((2, width), np.int64)
        names = self.tx_force.codec.signal_names
        self._txidx[0, :len(names)] = [dc.W_FORCE_SRC + src.get(n, 2) for n in names]
        src = {"DriveStatusState": 0, "RxE2EErrors": 1, "FaultOvertemp": 3,
               **{name: 4 + i for i, name in enumerate(_FAULT_SIGNALS.values())}}
        for i, c in enumerate(CORNERS):
            for j, n in enumerate(("StatusForce", "PhaseCurrent", "DcLinkPower", "WindingTemp",
                                   "ForceLimit", "Derate")):
                src[f"{n}_{c}"] = 9 + 6 * i + j
        names = self.tx_status.codec.signal_names
        self._txidx[1, :len(names)] = [dc.W_STATUS_SRC + src.get(n, 2) for n in names]

        ds = self._ds = np.zeros(dc.DS_SIZE)
        ds[dc.P_RAMP_TIME], ds[dc.P_PASSIVE_DAMPING] = cfg.ramp_time, cfg.passive_damping
        ds[dc.P_PEAK], ds[dc.P_FORCE_CONSTANT] = act.peak_force, act.force_constant
        ds[dc.P_RESISTANCE], ds[dc.P_DERATE_END] = act.winding_resistance, cfg.thermal.derate_end
        ds[dc.P_ROLL_FRONT], ds[dc.P_ROLL_REAR] = self.roll_gain.front, self.roll_gain.rear
        ds[dc.D_STATE] = DriveState.INIT
        self._vals = np.zeros((4, width))
        self._work = w = np.zeros(dc.W_SIZE)
        w[dc.W_LIMIT:dc.W_LIMIT + 4] = act.peak_force
        self._cmd = w[dc.W_CMD:dc.W_CMD + 4]
        self._force = w[dc.W_FORCE:dc.W_FORCE + 4]
        self._power = w[dc.W_POWER:dc.W_POWER + 4]
        self._limit = w[dc.W_LIMIT:dc.W_LIMIT + 4]
        self._frames = np.zeros((3, _CAPACITY), np.int64)
        self._times = np.zeros(_CAPACITY)
        self._force_out = np.zeros(self.tx_force.codec.length, np.uint8)
        self._status_out = np.zeros(self.tx_status.codec.length, np.uint8)
        self._ids = (self.tx_force.frame_id, self.tx_status.frame_id)
        # drive_cycle's arguments before the frames, and after ``now``
        self._state_args = (ds, self._rx_rows, self._vals, self._itab, self._ftab, meta,
                            self._txidx, self._lea_rows, self._th_rows, self.chassis.ride_rows,
                            self.chassis.model_rows, self._roll_row, w, self._frames,
                            self._times)
        self._out_args = (self._force_out, self._status_out)

    def _warm_up(self) -> None:
        """Run the compiled step once on scratch copies: the first call of a process loads
        the code (tenths of a second), which must not land in a real-time step."""
        scratch = tuple(a.copy() for a in self._state_args)
        dc.drive_cycle(*scratch, b"", 0, False, True, 0.0, *(a.copy() for a in self._out_args))

    # -- state ----------------------------------------------------------------------------
    @property
    def state(self) -> DriveState:
        """The drive's state (``DriveState``)."""
        return _STATES[int(self._ds[dc.D_STATE])]

    @property
    def faults(self) -> Fault:
        """The latched faults."""
        return Fault(int(self._ds[dc.D_FAULTS]))

    @property
    def rx_failures(self) -> int:
        """Frames received that failed their E2E check (repeated, wrong sequence, CRC)."""
        return int(self._ds[dc.D_RX_FAILURES])

    @property
    def foreign_frames(self) -> int:
        """Frames received whose id the drive does not receive (ignored, only counted)."""
        return int(self._ds[dc.D_FOREIGN])

    @property
    def step_count(self) -> int:
        """Control steps run."""
        return int(self._ds[dc.D_STEP])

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

    @property
    def roll_cancellation(self) -> float:
        """Share of the roll the drive cancels now, 0..1 (from ``RollCancellation``)."""
        return float(self._ds[dc.D_CANCELLATION])

    def received(self, name: str) -> dict[str, float] | None:
        """The latest usable frame of received message ``name`` by signal (None: none yet).

        Raises
        ------
        KeyError
            For a message the drive does not receive.
        """
        received = self._names[:4]
        if name not in received:
            raise KeyError(f"the drive does not receive {name!r}")
        m = received.index(name)
        if not self._ds[dc.D_HAVE + m]:
            return None
        names = self._rx[int(self._meta[dc.M_FID + m])].codec.signal_names
        return dict(zip(names, self._vals[m, :len(names)].tolist(), strict=True))

    # -- receive and step -----------------------------------------------------------------
    def receive(self, frame_id: int, data: bytes | bytearray, now: float) -> E2EStatus | None:
        """Take one received frame at ``now`` (s); returns its E2E status (None: not ours)."""
        self._frames[0, 0], self._frames[1, 0] = frame_id, len(data)
        self._run(bytes(data), 1, False, False, now)
        s = int(self._frames[2, 0])
        return None if s < 0 else _E2E_STATUS[s]

    def step(self, now: float) -> list[tuple[int, bytes]]:
        """Advance one control step at time ``now`` (s); return ``(frame id, bytes)`` to send.

        Call it every ``config.dt`` after handing over the frames received
        since the last step (:meth:`receive`).
        """
        return self._run(b"", 0, False, True, now)

    def cycle(self, msgs: Sequence[can.Message], now: float,
              times: Sequence[float] | None = None) -> list[tuple[int, bytes]]:
        """:meth:`receive` every frame of ``msgs`` (at ``times``, s, default ``now``),
        then :meth:`step` at ``now``: in one compiled call."""
        while len(msgs) > _CAPACITY:  # a burst: the first frames on their own
            self._take(msgs[:_CAPACITY], now, None if times is None else times[:_CAPACITY],
                       False)
            msgs = msgs[_CAPACITY:]
            times = None if times is None else times[_CAPACITY:]
        return self._take(msgs, now, times, True)

    def _take(self, msgs: Sequence[can.Message], now: float, times: Sequence[float] | None,
              step: bool) -> list[tuple[int, bytes]]:
        frames = self._frames
        for i, msg in enumerate(msgs):
            frames[0, i] = msg.arbitration_id
            frames[1, i] = len(msg.data)
        if times is not None:
            self._times[:len(times)] = times
        return self._run(b"".join([m.data for m in msgs]), len(msgs), times is not None,
                         step, now)

    def _run(self, blob: bytes, n: int, arrival: bool, step: bool,
             now: float) -> list[tuple[int, bytes]]:
        flags = dc.drive_cycle(*self._state_args, blob, n, arrival, step, now,
                               *self._out_args)
        if flags == dc.SENT_FORCE:  # the every-step case
            return [(self._ids[0], self._force_out.tobytes())]
        if flags & dc.EVENTS:
            self._log_events()
        if not step:
            return []
        if flags & (dc.NAN_FORCE | dc.NAN_STATUS):
            ep = self.tx_force if flags & dc.NAN_FORCE else self.tx_status
            raise DbcError(ep.name, ep.codec.signal_names[int(self._ds[dc.D_BAD])],
                           "value is NaN")
        out = []
        if flags & dc.SENT_FORCE:
            out.append((self._ids[0], self._force_out.tobytes()))
        if flags & dc.SENT_STATUS:
            out.append((self._ids[1], self._status_out.tobytes()))
        return out

    def _log_events(self) -> None:
        """Log what the compiled step reported: faults latched, cleared, the activation."""
        ds = self._ds
        new = int(ds[dc.D_NEW_FAULTS])
        for k, bit in enumerate(dc.FAULT_BITS):
            if not new & bit:
                continue
            m, why = int(ds[dc.D_LOG_MSG + k]), int(ds[dc.D_LOG_STATUS + k])
            if why == dc.WHY_ESTOP:
                text = "E-stop"
            elif why == dc.WHY_TIMEOUT:
                text = f"{self._names[m]} timeout"
            else:
                text = f"{self._names[m]} E2E {_E2E_STATUS[why].name}"
            self.log.warning("drive fault %s at t=%.4f s: %s", Fault(bit).name,
                        ds[dc.D_LOG_T + k], text)
        if ds[dc.D_CLEARED]:
            self.log.warning("drive faults %s cleared by re-enable at t=%.4f s",
                        Fault(int(ds[dc.D_CLEARED])).name, ds[dc.D_CLEARED_T])
        if ds[dc.D_ACTIVATED]:
            self.log.info("drive active at t=%.4f s", ds[dc.D_ACTIVATED_T])
        ds[dc.D_NEW_FAULTS] = ds[dc.D_CLEARED] = ds[dc.D_ACTIVATED] = 0.0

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


#: Frames one compiled call takes (a longer burst goes in several).
_CAPACITY = 32
#: E2E statuses of a frame that may start a lockstep cycle (valid ones), and of one
#: that takes its message's place in it (see DriveNode.run_lockstep).
_STARTS = frozenset(int(s) for s in (E2EStatus.OK, E2EStatus.OK_SOME_LOST, E2EStatus.INITIAL))
_TAKES_PLACE = _STARTS | {int(E2EStatus.WRONG_SEQUENCE)}
_STATES = tuple(DriveState)
_E2E_STATUS = tuple(E2EStatus)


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
        times = None
        if self.arrival_time:
            wall = time.time()
            times = [now - min(max(wall - msg.timestamp, 0.0), 1.0) if msg.timestamp else now
                     for msg in msgs]
        for fid, data in self.drive.cycle(msgs, now, times):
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

        Every frame goes to the step, which checks it, counts a failure and reacts
        as the drive's fault policy says, at the cycle's time; but only a frame that
        will pass its E2E check (usable, or ``INITIAL``: valid, resynchronising)
        starts a cycle, so only such a ``StrutState`` gives the tick. A frame with a
        CRC or length error (a classic frame on an FD id too) or the last counter
        repeated completes no cycle either: the good one may still come. One with a
        valid CRC out of sequence does take its message's place: its counter is
        taken, as the check takes it, so the good frame after it fails as well (an
        old frame replayed), and none is worth waiting for. The check is run ahead
        on a scratch copy of each receiver's state, advanced frame by frame as the
        step will advance the drive's own, and taken afresh from it after each step.
        A frame of an id the drive does not receive is counted by the step, nothing
        more. So no such frame moves the clock or a cycle's bounds.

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
        eps = {ep.frame_id: ep for ep in (drive.rx_state, drive.rx_truth, drive.rx_body,
                                          drive.rx_rig)}
        # Cycles between the plant's frames of each message, as the plant sends them.
        every = {fid: drive.db[ep.name].every(dt) for fid, ep in eps.items()}
        # The receivers' state as the step will find it (see the docstring).
        own = {fid: ep.receiver.row for fid, ep in eps.items() if ep.receiver is not None}
        scratch = {fid: row.copy() for fid, row in own.items()}
        self.arrival_time = False
        t0 = time.monotonic()
        pending: list[can.Message] = []
        expected: set[int] = set()
        cycle: int | None = None
        last = -1  # the last cycle stepped
        steps = 0

        def answer(k: int) -> None:
            nonlocal steps, pending, last
            self.step(k * dt, pending)
            for fid, row in own.items():
                scratch[fid][:] = row
            if steps % 100 == 0:
                self.monitor.poll_state()  # a bus-state change is logged, as in run()
            steps += 1
            last = k
            pending = []

        def verdict(fid: int, data: bytearray, now: float) -> int:
            row = scratch.get(fid)
            if row is None:  # an unprotected message: its length is its only check
                return int(E2EStatus.OK if len(data) == eps[fid].codec.length
                           else E2EStatus.ERROR)
            return int(e2e_check(row, data, now))

        while not ((duration is not None and time.monotonic() - t0 >= duration)
                   or (stop is not None and stop())):
            try:
                msg = bus.recv(poll)
            except can.CanError as err:
                raise BusError(f"receive failed on {bus.channel_info}: {err}") from err
            if msg is None or (msg.is_error_frame and not self.monitor.accept(msg)):
                continue
            fid = msg.arbitration_id
            # checked at the open cycle's time, else at the next cycle's
            status = -1 if fid not in eps else verdict(
                fid, msg.data, (last + 1 if cycle is None else cycle) * dt)
            if fid == state.frame_id and status in _STARTS:
                if cycle is not None:  # the last cycle's frames did not all come
                    answer(cycle)
                    verdict(fid, msg.data, (last + 1) * dt)  # on the fresh scratch state
                cycle = int(state.codec.decode_values(msg.data)[i_tick])
                expected = {f for f, n in every.items() if cycle % n == 0}
            pending.append(msg)
            if status in _TAKES_PLACE:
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
