"""Logged drives as CSV: the paper's test-vehicle inputs (steering and wheel speeds).

The file reading lives here, outside the I/O-free physics; the replay is
:class:`learig.plant_rt.physics.manoeuvres.RecordedDrive`.

Format: a header row, then one row per sample, comma separated::

    time_s,steer_deg,wheel_fl_mps,wheel_fr_mps,wheel_rl_mps,wheel_rr_mps

The steering column is one of ``steer_rad`` or ``steer_deg`` (road-wheel angle)
or ``handwheel_deg`` (hand-wheel angle, divided by ``steering_ratio``). Wheel
speeds are circumferential, ``omega R_e``, in m/s. ``#`` starts a comment line.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from learig.errors import ParameterError
from learig.plant_rt.physics.manoeuvres import RecordedDrive

#: Wheel-speed columns, FL, FR, RL, RR.
WHEEL_COLUMNS = ("wheel_fl_mps", "wheel_fr_mps", "wheel_rl_mps", "wheel_rr_mps")

#: Steering columns accepted, with their factor to road-wheel radians (hand wheel: / ratio).
STEER_COLUMNS = ("steer_rad", "steer_deg", "handwheel_deg")

#: Steering ratio used for a hand-wheel column when none is given (XJ-like), -.
DEFAULT_STEERING_RATIO = 16.0


def parse_drive_csv(text: str, source: str = "<text>", *,
                    steering_ratio: float = DEFAULT_STEERING_RATIO) -> RecordedDrive:
    """A :class:`RecordedDrive` from CSV text.

    Parameters
    ----------
    text : str
        The file's content.
    source : str
        Its name, for error messages.
    steering_ratio : float
        Hand-wheel to road-wheel ratio, for a ``handwheel_deg`` column, -.

    Raises
    ------
    ParameterError
        Naming the file, the column and the row: missing columns, a value that is
        not a number, time not strictly increasing, fewer than two rows.
    """
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise ParameterError(source, "", "empty file")
    reader = csv.reader(io.StringIO("\n".join(lines)))
    header = [h.strip() for h in next(reader)]
    steer_col = next((c for c in STEER_COLUMNS if c in header), None)
    missing = [c for c in ("time_s", *WHEEL_COLUMNS) if c not in header]
    if steer_col is None:
        missing.append("|".join(STEER_COLUMNS))
    if missing:
        raise ParameterError(source, missing[0], f"missing column; header is {header}")
    cols = ["time_s", steer_col, *WHEEL_COLUMNS]
    idx = [header.index(c) for c in cols]
    rows = []
    for n, row in enumerate(reader, start=2):
        try:
            rows.append([float(row[i]) for i in idx])
        except (ValueError, IndexError):
            bad = next((c for c, i in zip(cols, idx, strict=True)
                        if i >= len(row) or not _is_float(row[i])), cols[0])
            raise ParameterError(source, bad, f"row {n}: not a number") from None
    if len(rows) < 2:
        raise ParameterError(source, "time_s", "need at least 2 rows")
    a = np.array(rows)
    steer = a[:, 1]
    if steer_col == "steer_deg":
        steer = np.radians(steer)
    elif steer_col == "handwheel_deg":
        if not steering_ratio > 0:
            raise ParameterError(source, "steering_ratio", "must be positive")
        steer = np.radians(steer) / steering_ratio
    return RecordedDrive(time=a[:, 0], steer=steer, wheel_speeds=a[:, 2:6], source=source)


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def load_drive_csv(path: str | Path, *,
                   steering_ratio: float = DEFAULT_STEERING_RATIO) -> RecordedDrive:
    """Read a logged drive from a CSV file (see the module docstring).

    Raises
    ------
    ParameterError
        For an unreadable file or bad content, naming the file.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as err:
        raise ParameterError(str(path), "", f"cannot read: {err.strerror}") from err
    return parse_drive_csv(text, str(path), steering_ratio=steering_ratio)


def format_drive_csv(drive: RecordedDrive) -> str:
    """CSV text of a drive (road-wheel angle in degrees), readable by :func:`parse_drive_csv`."""
    out = ["time_s,steer_deg," + ",".join(WHEEL_COLUMNS)]
    for t, d, w in zip(drive.time, drive.steer, drive.wheel_speeds, strict=True):
        out.append(f"{t:.6f},{math.degrees(d):.6f}," + ",".join(f"{v:.6f}" for v in w))
    return "\n".join(out) + "\n"
