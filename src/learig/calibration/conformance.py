"""Emulator conformance (``learig calibrate conformance``): emulated drive vs a real one.

A recorded response of a drive (a CAN log or an MCAP evidence file with its
``ForceDemand`` frames: the command ``ForceDemand_*`` and the actual force
``ForceActual_*`` at 1 kHz) is fitted per corner with a first-order-plus-dead-time
model, exactly discretized for a delay of ``n + f`` samples (``0 <= f < 1``)::

    F[k] = a F[k-1] + b0 u[k-n] + b1 u[k-n-1],   a = exp(-dt / tau)
    g = (b0 + b1) / (1 - a),   a^(1-f) = 1 - b0 / g

with the delay counted as the emulator counts it (:class:`learig.lea.LeaActuator`:
a delay of ``n`` samples is ``F[k] = a F[k-1] + (1 - a) u[k-n]``), so the fitted
delay compares directly with ``ActuatorParams.delay``, and ``bandwidth =
1 / (2 pi tau)``. The emulator (the parameter set's actuator) is then driven with
the recorded commands and its force compared with the recorded one (RMS, peak
and RMS relative to the recorded force's RMS).

The verdict is *conformant* when the fitted delay is within
``TOLERANCE["delay"]`` of the emulator's, the bandwidth within
``TOLERANCE["bandwidth"]`` (relative) and the relative RMS force error within
``TOLERANCE["force_error"]``: then CI results on the emulator stand for the
drive. The stimulus (:func:`stimulus`) is random force-test steps.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from learig.calibration.records import CalibrationRecord, make_record
from learig.calibration.report import Series, svg_plot, table, write_report
from learig.errors import DesignError
from learig.lea import LeaActuator
from learig.plant_rt.params import ActuatorParams

ROUTINE = "conformance"
CORNERS = ("FL", "FR", "RL", "RR")
#: Conformance limits: delay (s), bandwidth (relative), RMS force error (relative).
TOLERANCE = {"delay": 1e-3, "bandwidth": 0.10, "force_error": 0.05}
#: Stated recovery tolerance of the fit itself (tests): delay s, bandwidth relative.
FIT_TOLERANCE = {"delay": 0.25e-3, "bandwidth": 0.03}
#: Stimulus: random steps within +-amplitude (N), held hold_min..hold_max (s).
DEFAULT_SETTINGS: dict[str, Any] = {"duration": 3.0, "amplitude": 3000.0, "hold_min": 0.03,
                                    "hold_max": 0.12, "seed": 7}
#: Longest delay searched, s.
MAX_DELAY = 0.06
#: Start of the record left out of the force-error figures (start-up), s.
SKIP = 0.1
VALID_DAYS = 365.0


def stimulus(duration: float, amplitude: float, hold_min: float, hold_max: float,
             seed: int) -> list[tuple[float, list[float]]]:
    """Random setpoint steps: ``(start time s, [FL, FR, RL, RR] N)``, independent corners."""
    rng = np.random.default_rng(seed)
    out, t = [], 0.0
    while t < duration:
        out.append((t, [float(v) for v in rng.uniform(-amplitude, amplitude, 4)]))
        t += float(rng.uniform(hold_min, hold_max))
    return out


@dataclass(frozen=True)
class FopdtFit:
    """First-order-plus-dead-time fit of one corner.

    Attributes
    ----------
    delay : float
        Dead time, s (emulator convention, see the module docstring).
    time_constant : float
        Lag, s.
    bandwidth : float
        ``1 / (2 pi tau)``, Hz.
    gain : float
        Static gain, -.
    residual_rms : float
        One-step prediction residual, N.
    n : int
        Samples.
    """

    delay: float
    time_constant: float
    bandwidth: float
    gain: float
    residual_rms: float
    n: int


def fit_fopdt(command: ArrayLike, actual: ArrayLike, dt: float,
              max_delay: float = MAX_DELAY) -> FopdtFit:
    """Fit delay, lag and gain of ``actual`` on ``command`` sampled every ``dt`` s.

    Raises
    ------
    DesignError
        When the record is too short, the command does not move, or no fit is stable.
    """
    u = np.asarray(command, dtype=float)
    y = np.asarray(actual, dtype=float)
    nmax = round(max_delay / dt)
    if u.size < nmax + 50 or np.ptp(u) <= 0:
        raise DesignError(f"conformance fit needs a moving command over >= {nmax + 50} "
                          f"samples, got {u.size}")
    best: tuple[float, int, np.ndarray] | None = None
    k0 = nmax + 2
    Y = y[k0:]
    for n in range(0, nmax + 1):
        X = np.column_stack([y[k0 - 1:-1], u[k0 - n:u.size - n], u[k0 - n - 1:u.size - n - 1]])
        coef, *_ = np.linalg.lstsq(X, Y, rcond=None)
        res = float(np.sum((Y - X @ coef) ** 2))
        if 0 < coef[0] < 1 and (best is None or res < best[0]):
            best = (res, n, coef)
    if best is None:
        raise DesignError("no stable first-order fit of the recorded force")
    res, n, (a, b0, b1) = best
    g = (b0 + b1) / (1.0 - a)
    ratio = 1.0 - b0 / g if g else 1.0
    # a^(1-f) = 1 - b0/g spans [a, 1) for f in [0, 1); clipped outside.
    if ratio <= a:
        f = 0.0
    elif ratio >= 1.0:
        f = 1.0
    else:
        f = 1.0 - math.log(ratio) / math.log(a)
    tau = -dt / math.log(a)
    return FopdtFit(delay=(n + f) * dt, time_constant=tau, bandwidth=1.0 / (2 * math.pi * tau),
                    gain=float(g), residual_rms=math.sqrt(res / Y.size), n=int(u.size))


def emulate(command: ArrayLike, actuator: ActuatorParams, dt: float) -> np.ndarray:
    """The emulator's actual force for the recorded commands, N (from rest)."""
    lea = LeaActuator(actuator, dt)
    return np.asarray([lea.step(float(v)) for v in np.asarray(command, dtype=float)])


@dataclass(frozen=True)
class CornerConformance:
    """One corner: the fit and the emulator's force error.

    Attributes
    ----------
    fit : FopdtFit
        Of the recorded drive.
    force_error_rms, force_error_peak : float
        Emulator minus recorded force, N.
    force_error_relative : float
        RMS error over the recorded force's RMS, -.
    """

    fit: FopdtFit
    force_error_rms: float
    force_error_peak: float
    force_error_relative: float


def check_corner(command: ArrayLike, actual: ArrayLike, actuator: ActuatorParams,
                 dt: float) -> CornerConformance:
    """Fit the recorded corner and compare the emulator with it."""
    u = np.asarray(command, dtype=float)
    y = np.asarray(actual, dtype=float)
    fit = fit_fopdt(u, y, dt)
    e = emulate(u, actuator, dt) - y
    k = round(SKIP / dt)
    e, yk = e[k:], y[k:]
    rms_y = float(np.sqrt(np.mean(yk**2))) or 1.0
    rms_e = float(np.sqrt(np.mean(e**2)))
    return CornerConformance(fit=fit, force_error_rms=rms_e,
                             force_error_peak=float(np.max(np.abs(e))),
                             force_error_relative=rms_e / rms_y)


def verdict(corners: Mapping[str, CornerConformance], actuator: ActuatorParams
            ) -> dict[str, Any]:
    """Conformant or not, with each figure against its limit."""
    checks = {}
    for c, r in corners.items():
        checks[c] = {
            "delay_ok": abs(r.fit.delay - actuator.delay) <= TOLERANCE["delay"],
            "bandwidth_ok": abs(r.fit.bandwidth / actuator.bandwidth - 1.0)
            <= TOLERANCE["bandwidth"],
            "force_error_ok": r.force_error_relative <= TOLERANCE["force_error"],
        }
    ok = all(all(v.values()) for v in checks.values())
    return {"conformant": ok, "checks": checks, "tolerance": dict(TOLERANCE)}


def sample_period(t: ArrayLike) -> float:
    """Median spacing of the frame times, s.

    Raises
    ------
    DesignError
        With fewer than two frames.
    """
    tt = np.asarray(t, dtype=float)
    if tt.size < 2:
        raise DesignError("fewer than two ForceDemand frames in the record")
    return float(np.median(np.diff(tt)))


def conformance_record(corners: Mapping[str, CornerConformance], actuator: ActuatorParams,
                       *, data_sha256: str, rig_id: str, settings: Mapping[str, Any],
                       source: str, valid_days: float | None = VALID_DAYS
                       ) -> CalibrationRecord:
    """The ``conformance`` record: fits, emulator figures, force errors, verdict."""
    v = verdict(corners, actuator)
    return make_record(
        ROUTINE, {"corners": {c: asdict(r) for c, r in corners.items()},
                  "emulator": {"delay": actuator.delay, "bandwidth": actuator.bandwidth,
                               "peak_force": actuator.peak_force},
                  **v},
        settings=dict(settings), data_sha256=data_sha256,
        data=f"{source}: ForceDemand frames (command and actual force per corner)",
        rig_id=rig_id, valid_days=valid_days)


def write_conformance_report(path: str | Path, record: CalibrationRecord,
                             traces: Mapping[str, tuple[Any, Any, Any]],
                             actuator: ActuatorParams) -> Path:
    """Report: fit table, verdict, and recorded vs emulated force of the first corner."""
    p = record.payload
    em = p["emulator"]
    rows = [(c, 1e3 * r["fit"]["delay"], r["fit"]["bandwidth"], r["fit"]["gain"],
             r["force_error_rms"], r["force_error_peak"], 100 * r["force_error_relative"])
            for c, r in p["corners"].items()]
    rows.append(("emulator", 1e3 * em["delay"], em["bandwidth"], 1.0, "", "", ""))
    blocks = [table(rows, ("corner", "delay ms", "bandwidth Hz", "gain", "force error RMS N",
                           "peak N", "relative %")),
              f"<p><b>{'CONFORMANT' if p['conformant'] else 'NOT CONFORMANT'}</b> (limits: "
              f"delay {1e3 * TOLERANCE['delay']:g} ms, bandwidth "
              f"{100 * TOLERANCE['bandwidth']:g} %, RMS force error "
              f"{100 * TOLERANCE['force_error']:g} %)</p>"]
    c0 = next(iter(traces))
    t, u, y = (np.asarray(v, dtype=float) for v in traces[c0])
    dt = sample_period(t)
    sel = t <= t[0] + 0.5
    blocks.append(svg_plot(
        [Series(t[sel], u[sel], "command"), Series(t[sel], y[sel], "recorded"),
         Series(t[sel], emulate(u, actuator, dt)[sel], "emulator")],
        title=f"{c0}: recorded drive and emulator", xlabel="time, s", ylabel="force, N"))
    return write_report(path, "Emulator conformance (conformance)", record, blocks, notes=[
        "First-order-plus-dead-time fit of the recorded actual force on the command; the "
        "emulator driven by the same commands."])
