"""Displacement-sensor calibration (``learig calibrate sensor``): offset and gain.

The rig moves each strut through a range of positions while the reference
position is known: the plant's true suspension deflection ``x2`` (on a rig with
a physical strut, its reference transducer). The measured position is the
``StrutDisp`` the DUT receives in ``StrutState``. Per corner, measured against
reference is fitted by least squares::

    measured = gain * reference + offset

so a correction is ``reference = (measured - offset) / gain``. The stimulus is
the passive car on the road (:data:`DEFAULT_SETTINGS`): the deflection sweeps
some ±30 mm many times over, which averages out the 5 µm quantization of
``StrutDisp``.

Recovers an injected offset within :data:`TOLERANCE` ``["offset"]`` and gain
within ``["gain"]`` (``tests/test_calibration_sensor.py``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from learig.calibration.records import CalibrationRecord, arrays_sha256, make_record
from learig.calibration.report import Series, svg_plot, table, write_report
from learig.errors import DesignError

ROUTINE = "sensor"
CORNERS = ("FL", "FR", "RL", "RR")
#: Stimulus: passive car on the road at this speed for this long (after settling).
DEFAULT_SETTINGS: dict[str, Any] = {"mode": "passive", "speed": 22.0, "duration": 4.0,
                                    "settle": 0.5}
#: Stated recovery tolerances: offset (m), gain (-).
TOLERANCE = {"offset": 10e-6, "gain": 2e-3}
#: Days a sensor calibration stays valid by default.
VALID_DAYS = 90.0


@dataclass(frozen=True)
class SensorFit:
    """Least-squares fit of one sensor.

    Attributes
    ----------
    offset : float
        Measured at zero reference, m.
    gain : float
        Measured per reference, -.
    residual_rms, residual_max : float
        Of the fit, m.
    n : int
        Samples.
    reference_min, reference_max : float
        Range the reference covered, m.
    """

    offset: float
    gain: float
    residual_rms: float
    residual_max: float
    n: int
    reference_min: float
    reference_max: float


def fit_sensor(reference: ArrayLike, measured: ArrayLike) -> SensorFit:
    """Fit ``measured = gain * reference + offset`` by least squares.

    Parameters
    ----------
    reference, measured : array_like
        Paired samples, m.

    Raises
    ------
    DesignError
        With fewer than 10 samples or a reference range under 1 mm.
    """
    r = np.asarray(reference, dtype=float)
    m = np.asarray(measured, dtype=float)
    keep = np.isfinite(r) & np.isfinite(m)
    r, m = r[keep], m[keep]
    if r.size < 10 or np.ptp(r) < 1e-3:
        raise DesignError(f"sensor fit needs >= 10 samples over >= 1 mm, got {r.size} over "
                          f"{1e3 * float(np.ptp(r)) if r.size else 0.0:.3f} mm")
    X = np.column_stack([r, np.ones_like(r)])
    (gain, offset), *_ = np.linalg.lstsq(X, m, rcond=None)
    res = m - X @ np.array([gain, offset])
    return SensorFit(offset=float(offset), gain=float(gain),
                     residual_rms=float(np.sqrt(np.mean(res**2))),
                     residual_max=float(np.max(np.abs(res))), n=int(r.size),
                     reference_min=float(r.min()), reference_max=float(r.max()))


def pair_by_tick(tick: ArrayLike, measured: ArrayLike, ref_tick: ArrayLike,
                 reference: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Reference and measured samples of the same plant cycle.

    Parameters
    ----------
    tick, measured : array_like
        Plant tick of each measured sample and its value.
    ref_tick, reference : array_like
        Plant tick of each reference sample and its value.

    Returns
    -------
    reference, measured : ndarray
        Paired, in tick order.
    """
    t, m = np.asarray(tick, dtype=np.int64), np.asarray(measured, dtype=float)
    rt, r = np.asarray(ref_tick, dtype=np.int64), np.asarray(reference, dtype=float)
    _, i, j = np.intersect1d(t, rt, assume_unique=False, return_indices=True)
    return r[j], m[i]


def sensor_record(fits: Mapping[str, SensorFit], data: Mapping[str, ArrayLike], *,
                  rig_id: str, settings: Mapping[str, Any], source: str,
                  valid_days: float | None = VALID_DAYS) -> CalibrationRecord:
    """The ``sensor`` record: per corner offset (m), gain and fit figures."""
    return make_record(
        ROUTINE, {"corners": {c: asdict(f) for c, f in fits.items()},
                  "correction": "reference = (measured - offset) / gain"},
        settings=dict(settings), data_sha256=arrays_sha256(data),
        data=f"{source}: reference x2 and StrutDisp per corner, paired by plant tick",
        rig_id=rig_id, valid_days=valid_days)


def write_sensor_report(path: str | Path, record: CalibrationRecord,
                        data: Mapping[str, ArrayLike]) -> Path:
    """Report: the fit table and, per corner, measured error against reference."""
    fits = record.payload["corners"]
    rows = [(c, 1e6 * f["offset"], f["gain"], 1e6 * f["residual_rms"], f["n"],
             1e3 * f["reference_min"], 1e3 * f["reference_max"]) for c, f in fits.items()]
    blocks = [table(rows, ("corner", "offset um", "gain", "residual RMS um", "samples",
                           "ref min mm", "ref max mm"))]
    series = []
    for c in fits:
        r = np.asarray(data[f"reference_{c}"], dtype=float)
        m = np.asarray(data[f"measured_{c}"], dtype=float)
        series.append(Series(1e3 * r, 1e6 * (m - r), c, points=True))
    blocks.append(svg_plot(series, title="measured - reference", xlabel="reference x2, mm",
                           ylabel="error, um"))
    return write_report(path, "Displacement sensor (sensor)", record, blocks, notes=[
        "measured = gain * reference + offset, least squares per corner; reference is the "
        "plant's x2, measured the StrutDisp sent to the DUT."])
