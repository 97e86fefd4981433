"""LEA force-constant calibration (``learig calibrate force-constant``), like Figure 2.

The rig puts the drive in force test (``RigMode`` 3) and steps the
``ForceSetpoint_*`` through a staircase (:func:`sweep_levels`), the strut
blocked (the plant applies no force). At each level, once settled, the drive's
``DriveStatus`` gives the phase current (A) and the thrust (N; on a rig with a
load cell, its reading). The thrust is fitted against the current by least
squares, ``F = k_f I + c``, over the low-current part of the sweep, which is
linear on any sane machine; the *onset of non-linearity* is the lowest current
above which the thrust leaves that line by more than :data:`DEVIATION`; the
force constant is then refitted below the onset.

The emulated drive's thrust is exactly linear (it reports ``I = F / k_f``), so
on the emulator the onset is "none within the sweep"; the detector is tested on
:func:`saturating_thrust`, a documented iron-saturation knee. Recovers an
injected ``force_constant`` within :data:`TOLERANCE` (relative).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from learig.calibration.records import CalibrationRecord, arrays_sha256, make_record
from learig.calibration.report import Series, svg_plot, table, write_report
from learig.errors import DesignError

ROUTINE = "force-constant"
CORNERS = ("FL", "FR", "RL", "RR")
#: Relative departure from the linear fit that marks the onset of non-linearity.
DEVIATION = 0.02
#: Share of the largest current the first (linear) fit uses.
FIT_FRACTION = 0.5
#: Stated recovery tolerance of the force constant, relative.
TOLERANCE = 0.005
#: Sweep: peak setpoint (N), step (N), hold per level (s), settling left out (s).
DEFAULT_SETTINGS: dict[str, Any] = {"peak": 5000.0, "step": 250.0, "hold": 0.15,
                                    "settle": 0.06}
VALID_DAYS = 180.0


def sweep_levels(peak: float, step: float) -> list[float]:
    """Staircase of setpoints, N: ``0, step .. peak, -step .. -peak, 0``."""
    if not (peak > 0 and step > 0):
        raise ValueError(f"peak and step must be positive, got {peak}, {step}")
    n = round(peak / step)
    up = [step * i for i in range(1, n + 1)]
    return [0.0, *up, *(-v for v in up), 0.0]


def saturating_thrust(current: ArrayLike, force_constant: float, saturation_current: float,
                      incremental_ratio: float = 0.5) -> np.ndarray:
    """Thrust of a machine whose iron saturates, N (a test model, not the emulator's).

    Linear, ``F = k_f I``, up to ``saturation_current``; above it each further
    ampere gives only ``incremental_ratio * k_f`` (the flux path saturates, the
    magnet's share of the flux linkage stops growing with the armature current).

    Parameters
    ----------
    current : array_like
        Phase current, A.
    force_constant : float
        N/A below saturation.
    saturation_current : float
        Knee, A.
    incremental_ratio : float
        Incremental force constant above the knee as a share of ``k_f``.
    """
    i = np.asarray(current, dtype=float)
    a = np.abs(i)
    over = np.maximum(a - saturation_current, 0.0)
    return np.sign(i) * force_constant * (np.minimum(a, saturation_current)
                                          + incremental_ratio * over)


@dataclass(frozen=True)
class ForceConstantFit:
    """Fit of thrust against current.

    Attributes
    ----------
    force_constant : float
        Slope of the linear part, N/A.
    intercept : float
        Thrust at zero current, N.
    residual_rms : float
        Of the linear fit over its range, N.
    r2 : float
        Coefficient of determination of that fit, -.
    fit_current : float
        Largest current the fit used, A.
    onset_current : float or None
        Onset of non-linearity, A; ``None``: linear over the whole sweep.
    max_current : float
        Largest current in the sweep, A.
    n : int
        Samples.
    """

    force_constant: float
    intercept: float
    residual_rms: float
    r2: float
    fit_current: float
    onset_current: float | None
    max_current: float
    n: int


def _line(i: np.ndarray, f: np.ndarray) -> tuple[float, float, float, float]:
    X = np.column_stack([i, np.ones_like(i)])
    (k, c), *_ = np.linalg.lstsq(X, f, rcond=None)
    res = f - (k * i + c)
    var = float(np.var(f))
    r2 = 1.0 - float(np.var(res)) / var if var > 0 else 1.0
    return float(k), float(c), float(np.sqrt(np.mean(res**2))), r2


def fit_force_constant(current: ArrayLike, thrust: ArrayLike, *,
                       fit_fraction: float = FIT_FRACTION,
                       deviation: float = DEVIATION) -> ForceConstantFit:
    """Linear fit of thrust on current and the onset of non-linearity.

    Parameters
    ----------
    current : array_like
        Phase current, A (settled samples).
    thrust : array_like
        Thrust, N.
    fit_fraction : float
        The first fit uses ``|I| <= fit_fraction * max |I|``.
    deviation : float
        Relative departure from the line that marks the onset.

    Raises
    ------
    DesignError
        With fewer than 4 samples in the fit range or no current.
    """
    i = np.asarray(current, dtype=float)
    f = np.asarray(thrust, dtype=float)
    keep = np.isfinite(i) & np.isfinite(f)
    i, f = i[keep], f[keep]
    imax = float(np.max(np.abs(i))) if i.size else 0.0
    low = np.abs(i) <= fit_fraction * imax
    if imax <= 0 or np.count_nonzero(low) < 4:
        raise DesignError(f"force-constant fit needs current and >= 4 samples below "
                          f"{fit_fraction:.0%} of the peak, got {np.count_nonzero(low)}")
    k, c, _, _ = _line(i[low], f[low])
    # Departure relative to the line's thrust; ignore the bottom 5 % (noise floor).
    line = k * i + c
    floor = 0.05 * abs(k) * imax
    rel = np.abs(f - line) / np.maximum(np.abs(line), floor)
    bad = (rel > deviation) & (np.abs(i) > fit_fraction * imax * 0.2)
    onset = float(np.min(np.abs(i[bad]))) if np.any(bad) else None
    lin = np.abs(i) < onset if onset is not None else np.ones_like(i, dtype=bool)
    if np.count_nonzero(lin) < 4:
        lin = low
    k, c, rms, r2 = _line(i[lin], f[lin])
    return ForceConstantFit(force_constant=k, intercept=c, residual_rms=rms, r2=r2,
                            fit_current=float(np.max(np.abs(i[lin]))), onset_current=onset,
                            max_current=imax, n=int(i.size))


def settled_mask(t: ArrayLike, starts: Sequence[float], hold: float, settle: float
                 ) -> np.ndarray:
    """Samples at least ``settle`` s into a level that started at ``starts[j]``, before its end."""
    tt = np.asarray(t, dtype=float)
    m = np.zeros(tt.shape, dtype=bool)
    for s in starts:
        m |= (tt >= s + settle) & (tt < s + hold - 1e-9)
    return m


def force_constant_record(fits: Mapping[str, ForceConstantFit], data: Mapping[str, ArrayLike],
                          *, rig_id: str, settings: Mapping[str, Any], source: str,
                          valid_days: float | None = VALID_DAYS) -> CalibrationRecord:
    """The ``force-constant`` record: per corner fit, and the mean force constant (N/A)."""
    mean = float(np.mean([f.force_constant for f in fits.values()]))
    return make_record(
        ROUTINE, {"corners": {c: asdict(f) for c, f in fits.items()}, "force_constant": mean,
                  "linear_emulator_note": "the emulated drive reports I = F / k_f: exactly "
                  "linear, no onset expected"},
        settings=dict(settings), data_sha256=arrays_sha256(data),
        data=f"{source}: settled DriveStatus PhaseCurrent and StatusForce per corner",
        rig_id=rig_id, valid_days=valid_days)


def write_force_constant_report(path: str | Path, record: CalibrationRecord,
                                data: Mapping[str, ArrayLike]) -> Path:
    """Report: thrust against current per corner with the fit line (Figure 2 style)."""
    fits = record.payload["corners"]
    rows = [(c, f["force_constant"], f["intercept"], f["residual_rms"], f["r2"],
             "none in sweep" if f["onset_current"] is None else f["onset_current"],
             f["max_current"]) for c, f in fits.items()]
    blocks = [table(rows, ("corner", "k_f N/A", "intercept N", "residual RMS N", "R^2",
                           "onset A", "max current A"))]
    series = []
    for c in fits:
        i = np.asarray(data[f"current_{c}"], dtype=float)
        series.append(Series(i, np.asarray(data[f"thrust_{c}"], dtype=float), c, points=True))
    c0, f0 = next(iter(fits.items()))
    ii = np.linspace(-f0["max_current"], f0["max_current"], 3)
    series.append(Series(ii, f0["force_constant"] * ii + f0["intercept"], f"fit {c0}"))
    blocks.append(svg_plot(series, title="thrust against phase current",
                           xlabel="phase current, A", ylabel="thrust, N"))
    return write_report(path, "LEA force constant (force-constant)", record, blocks, notes=[
        f"linear fit below {FIT_FRACTION:.0%} of the peak current, onset where the thrust "
        f"leaves the line by more than {DEVIATION:.0%}, then refitted below the onset."])
