"""The sequence: a named list of steps with its rig set-up, from YAML or Python.

A sequence file::

    name: ride_b_road_22
    description: Ride on an ISO 8608 class-B road at 22 m/s, passive against active
    rig: {model: four_corner, speed: 22.0, road: {class: B, length: 2000, seed: 1}}
    steps:
      - mode: passive
      - settle: 2.0
      - measure: {name: passive, duration: 20, checks: [...]}

Everything is validated on load (every error names the file, line, field and
reason) and nothing runs from a file that fails: references between checks
must point to earlier measurements, manoeuvres need the full-vehicle model.
The same :class:`Sequence` can be built in Python from step objects.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from learig.errors import SequenceError
from learig.test_sequences.steps import (
    DriveStep,
    ManoeuvreStep,
    MeasureStep,
    Step,
    parse_step,
)
from learig.test_sequences.yamlfile import load_yaml

#: Keys of the ``rig`` section and their meaning.
RIG_KEYS = {
    "model": "four_corner or full_vehicle",
    "speed": "forward speed at the start, m/s",
    "road": "{class, length, seed}: the ISO 8608 road at the start",
    "overrun_budget": "real-time deadline overruns the run may have (default 1 % of cycles)",
}


@dataclass
class Sequence:
    """A test sequence.

    Attributes
    ----------
    name : str
        Name (unique in the library).
    steps : list of Step
        The steps, in order.
    description : str
        One line for listings and the report.
    model : str
        Vehicle model of the rig.
    speed : float
        Speed at the start, m/s.
    road : dict
        ISO 8608 road at the start: ``class``, ``length`` (m), ``seed``.
    overrun_budget : int or None
        Allowed real-time overruns (``None``: 1 % of cycles).
    source : str
        File it came from (``"<python>"`` when built in code).
    text : str
        The file's text (attached to the evidence).
    """

    name: str
    steps: list[Step]
    description: str = ""
    model: str = "four_corner"
    speed: float = 22.0
    road: dict[str, Any] = field(default_factory=lambda: {"class": "B", "length": 2000.0,
                                                          "seed": 1})
    overrun_budget: int | None = None
    source: str = "<python>"
    text: str = ""

    @property
    def duration(self) -> float:
        """Simulated time the sequence takes, s."""
        return sum(s.duration for s in self.steps)

    def validate(self) -> None:
        """Cross-step checks: unique measurement names, references to earlier ones,
        manoeuvres only on the full-vehicle model.

        Raises
        ------
        SequenceError
            Naming the step.
        """
        seen: set[str] = set()
        for i, s in enumerate(self.steps):
            where = f"steps[{i}].{s.kind or type(s).__name__}"
            if isinstance(s, ManoeuvreStep | DriveStep) and self.model != "full_vehicle":
                raise SequenceError(self.source, where,
                                    f"needs rig model full_vehicle (this sequence: {self.model})")
            if isinstance(s, MeasureStep):
                for j, c in enumerate(s.checks):
                    for ref in (c.relative_to, c.reference_of):
                        if ref is not None and ref not in seen:
                            raise SequenceError(self.source, f"{where}.checks[{j}]",
                                                f"refers to {ref!r}, which is not an earlier "
                                                "measurement")
                    if c.name in seen:
                        raise SequenceError(self.source, f"{where}.checks[{j}].name",
                                            f"duplicate measurement name {c.name!r}")
                    seen.add(c.name)


def parse_sequence(data: Any, source: str, base_dir: Path, text: str = "") -> Sequence:
    """A :class:`Sequence` from parsed YAML (see the module docstring).

    Raises
    ------
    SequenceError
        Naming the file, line, field and reason.
    """
    if not isinstance(data, Mapping):
        raise SequenceError(source, "", "a sequence file is a mapping with name and steps", 1)
    ln = getattr(data, "line_of", lambda k: 1)
    unknown = sorted(set(data) - {"name", "description", "rig", "steps"})
    if unknown:
        raise SequenceError(source, unknown[0], "unknown key; known: name, description, rig, "
                            "steps", ln(unknown[0]))
    name = data.get("name")
    if not isinstance(name, str) or not name.strip():
        raise SequenceError(source, "name", "missing or not a string", ln("name"))
    rig = data.get("rig") or {}
    if not isinstance(rig, Mapping):
        raise SequenceError(source, "rig", "must be a mapping", ln("rig"))
    rln = getattr(rig, "line_of", lambda k: ln("rig"))
    bad = sorted(set(rig) - set(RIG_KEYS))
    if bad:
        raise SequenceError(source, f"rig.{bad[0]}", f"unknown key; known: {sorted(RIG_KEYS)}",
                            rln(bad[0]))
    model = rig.get("model", "four_corner")
    if model not in ("four_corner", "full_vehicle"):
        raise SequenceError(source, "rig.model", f"{model!r}: expected four_corner or "
                            "full_vehicle", rln("model"))
    speed = rig.get("speed", 22.0)
    if isinstance(speed, bool) or not isinstance(speed, int | float) or speed < 0 \
            or not math.isfinite(speed):
        raise SequenceError(source, "rig.speed", f"must be a number >= 0 m/s, got {speed!r}",
                            rln("speed"))
    road = dict(rig.get("road") or {})
    bad = sorted(set(road) - {"class", "length", "seed"})
    if bad:
        raise SequenceError(source, f"rig.road.{bad[0]}", "unknown key; known: class, length, "
                            "seed", rln("road"))
    road = {"class": str(road.get("class", "B")), "length": float(road.get("length", 2000.0)),
            "seed": int(road.get("seed", 1))}
    budget = rig.get("overrun_budget")
    if budget is not None and (isinstance(budget, bool) or not isinstance(budget, int)
                               or budget < 0):
        raise SequenceError(source, "rig.overrun_budget", "must be a whole number >= 0",
                            rln("overrun_budget"))
    raw = data.get("steps")
    if not isinstance(raw, list) or not raw:
        raise SequenceError(source, "steps", "missing or empty (a list of steps)", ln("steps"))
    lines = getattr(raw, "item_lines", [ln("steps")] * len(raw))
    steps = [parse_step(item, i, source, lines[i], base_dir) for i, item in enumerate(raw)]
    seq = Sequence(name=name.strip(), steps=steps, description=str(data.get("description", "")),
                   model=model, speed=float(speed), road=road, overrun_budget=budget,
                   source=source, text=text)
    seq.validate()
    return seq


def load_sequence(path: str | Path) -> Sequence:
    """Read, parse and validate a sequence file.

    Raises
    ------
    SequenceError
        For an unreadable or malformed file (file, line, field, reason).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as err:
        raise SequenceError(p, "", f"cannot read: {err.strerror}") from err
    except UnicodeDecodeError as err:
        raise SequenceError(p, "", f"not UTF-8 text (byte {err.start})") from err
    return parse_sequence(load_yaml(text, str(p)), str(p), p.parent, text)
