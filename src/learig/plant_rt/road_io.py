"""Road profiles to and from CSV (kept out of the I/O-free physics).

Columns: ``distance_m`` and either ``elevation_m`` (one track, used for
both) or ``left_m`` and ``right_m``. Lines starting with ``#`` are comments.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import TextIO

import numpy as np

from learig.errors import ParameterError
from learig.plant_rt.physics.road import DEFAULT_DX, DEFAULT_HIGHPASS, RoadProfile, from_samples


def write_csv(profile: RoadProfile, dest: str | Path | TextIO) -> None:
    """Write ``profile`` as CSV (``distance_m,left_m,right_m``), metres."""
    def emit(f: TextIO) -> None:
        f.write(f"# {profile.description}\n")
        f.write("distance_m,left_m,right_m\n")
        for s, zl, zr in zip(profile.distance, profile.left, profile.right, strict=True):
            f.write(f"{s:.3f},{zl:.7f},{zr:.7f}\n")

    if isinstance(dest, str | Path):
        with open(dest, "w", encoding="utf-8", newline="") as f:
            emit(f)
    else:
        emit(dest)


def read_csv(
    path: str | Path, *, dx: float = DEFAULT_DX, highpass_cutoff: float = DEFAULT_HIGHPASS
) -> RoadProfile:
    """Read a measured profile and filter it like a synthesized one.

    Raises
    ------
    ParameterError
        Naming the file, the column and the row, for a missing column, a
        non-numeric value, or distances that do not increase.
    """
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as err:
        raise ParameterError(source, "", f"cannot read: {err.strerror}") from err
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    reader = csv.DictReader(io.StringIO("\n".join(lines)))
    cols = [c.strip() for c in (reader.fieldnames or [])]
    if "distance_m" not in cols:
        raise ParameterError(source, "distance_m", f"missing column (found {cols})")
    if "elevation_m" in cols:
        wanted = ["distance_m", "elevation_m"]
    elif "left_m" in cols and "right_m" in cols:
        wanted = ["distance_m", "left_m", "right_m"]
    else:
        raise ParameterError(source, "elevation_m", "need elevation_m, or left_m and right_m")
    data: dict[str, list[float]] = {c: [] for c in wanted}
    for row_no, row in enumerate(reader, start=2):
        row = {k.strip(): v for k, v in row.items() if k is not None}
        for c in wanted:
            try:
                data[c].append(float(row[c]))
            except (TypeError, ValueError):
                raise ParameterError(
                    source, c, f"line {row_no}: not a number: {row.get(c)!r}"
                ) from None
    arrays = {c: np.asarray(v) for c, v in data.items()}
    left = arrays.get("left_m", arrays.get("elevation_m"))
    right = arrays.get("right_m")
    return from_samples(arrays["distance_m"], left, right, dx=dx, highpass_cutoff=highpass_cutoff,
                        description=f"measured profile {Path(path).name}", source=source)
