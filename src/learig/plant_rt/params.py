"""Vehicle, strut and actuator parameters, loaded and validated.

The parameter file is YAML with three sections, ``vehicle``, ``strut`` and
``actuator``; every value is in SI units (see the shipped
``learig/data/vehicle_jaguar_xj.yaml``, which is Table 1 of the paper with its
unit slips fixed). :func:`parse_params` validates a mapping without I/O;
:func:`load_params` reads a file and names it in every error.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal, TypeVar

import yaml

from learig.errors import ParameterError

#: The parameter file shipped with learig (Table 1 of the paper).
DEFAULT_PARAMS_NAME = "vehicle_jaguar_xj.yaml"

Corner = Literal["front", "rear"]


def _f(unit: str, *, minimum: float = 0.0, strict: bool = True, signed: bool = False) -> Any:
    """A float field with its unit and lower bound kept as metadata."""
    return field(metadata={"unit": unit, "min": minimum, "strict": strict, "signed": signed})


@dataclass(frozen=True)
class VehicleParams:
    """Whole-vehicle parameters (paper Table 1), SI units.

    Fields carry their unit in ``dataclasses.fields(...)[i].metadata["unit"]``.
    """

    total_mass: float = _f("kg")
    front_mass_fraction: float = _f("-")
    body_mass: float = _f("kg")
    wheel_mass: float = _f("kg")
    roll_inertia: float = _f("kg m^2")
    pitch_inertia: float = _f("kg m^2")
    yaw_inertia: float = _f("kg m^2")
    product_of_inertia_xz: float = _f("kg m^2", signed=True)
    wheelbase: float = _f("m")
    cg_height: float = _f("m")
    track_front: float = _f("m")
    track_rear: float = _f("m")
    roll_centre_height_front: float = _f("m", strict=False)
    roll_centre_height_rear: float = _f("m", strict=False)
    damping_front: float = _f("N s/m", strict=False)
    damping_rear: float = _f("N s/m", strict=False)
    spring_rate_front: float = _f("N/m")
    spring_rate_rear: float = _f("N/m")
    tyre_stiffness: float = _f("N/m")
    tyre_damping: float = _f("N s/m", strict=False)
    anti_roll_bar_front: float = _f("N/m", strict=False)
    anti_roll_bar_rear: float = _f("N/m", strict=False)
    gravity: float = _f("m/s^2")

    def corner_sprung_mass(self, corner: Corner) -> float:
        """Sprung (body) mass carried by one corner, kg, from the mass distribution."""
        frac = self.front_mass_fraction if corner == "front" else 1.0 - self.front_mass_fraction
        return self.body_mass * frac / 2.0


@dataclass(frozen=True)
class StrutParams:
    """The LEA strut: coil spring and travel limits, SI units."""

    spring_rate: float = _f("N/m")
    travel_bump: float = _f("m")
    travel_rebound: float = _f("m")


@dataclass(frozen=True)
class ActuatorParams:
    """The linear electromagnetic actuator, SI units.

    ``delay`` is a pure transport delay (s) and ``bandwidth`` the corner of a
    first-order lag (Hz) after it. ``force_constant`` (N/A) and
    ``winding_resistance`` (ohm) feed the electrical power model.
    """

    delay: float = _f("s", strict=False)
    bandwidth: float = _f("Hz")
    peak_force: float = _f("N")
    rms_force_rating: float = _f("N")
    force_constant: float = _f("N/A")
    winding_resistance: float = _f("ohm", strict=False)

    @property
    def time_constant(self) -> float:
        """Time constant of the first-order lag, s."""
        return 1.0 / (2.0 * math.pi * self.bandwidth)


@dataclass(frozen=True)
class QuarterCarParams:
    """One corner of the vehicle as a two-mass quarter car, SI units.

    Parameters
    ----------
    sprung_mass : float
        Body mass on this corner, kg.
    unsprung_mass : float
        Wheel mass, kg.
    spring_rate : float
        Suspension spring rate, N/m.
    damping : float
        Passive damper rate, N s/m (0 when the actuator supplies all damping).
    tyre_rate : float
        Tyre vertical stiffness, N/m.
    tyre_damping : float
        Tyre damping, N s/m.
    gravity : float
        Gravitational acceleration, m/s^2.
    """

    sprung_mass: float
    unsprung_mass: float
    spring_rate: float
    damping: float
    tyre_rate: float
    tyre_damping: float = 0.0
    gravity: float = 9.81

    def with_(self, **changes: float) -> QuarterCarParams:
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class ParamSet:
    """All parameters of one vehicle with its LEA struts."""

    vehicle: VehicleParams
    strut: StrutParams
    actuator: ActuatorParams
    source: str = "<memory>"

    def quarter_car(self, corner: Corner = "front", *, active: bool = False) -> QuarterCarParams:
        """The quarter car of one corner.

        Parameters
        ----------
        corner : {"front", "rear"}
            Which axle's corner.
        active : bool
            False: the production passive spring and damper. True: the LEA strut,
            its selected coil spring and no passive damping (the actuator supplies
            all of it, paper section 4.1).
        """
        v = self.vehicle
        if corner not in ("front", "rear"):
            raise ValueError(f"corner must be 'front' or 'rear', not {corner!r}")
        if active:
            k, b = self.strut.spring_rate, 0.0
        elif corner == "front":
            k, b = v.spring_rate_front, v.damping_front
        else:
            k, b = v.spring_rate_rear, v.damping_rear
        return QuarterCarParams(
            sprung_mass=v.corner_sprung_mass(corner),
            unsprung_mass=v.wheel_mass,
            spring_rate=k,
            damping=b,
            tyre_rate=v.tyre_stiffness,
            tyre_damping=v.tyre_damping,
            gravity=v.gravity,
        )


T = TypeVar("T")


def _section(cls: type[T], data: Any, section: str, source: str) -> T:
    if not isinstance(data, Mapping):
        raise ParameterError(source, section, "missing section (expected a mapping of fields)")
    known = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - known)
    if unknown:
        raise ParameterError(
            source, f"{section}.{unknown[0]}", f"unknown field; known fields: {sorted(known)}"
        )
    values: dict[str, float] = {}
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        name = f"{section}.{f.name}"
        if f.name not in data:
            raise ParameterError(source, name, f"missing (unit {f.metadata['unit']})")
        raw = data[f.name]
        if isinstance(raw, bool) or not isinstance(raw, int | float):
            raise ParameterError(source, name, f"not a number: {raw!r}")
        value = float(raw)
        if not math.isfinite(value):
            raise ParameterError(source, name, f"not finite: {raw!r}")
        if not f.metadata["signed"]:
            if value < 0:
                raise ParameterError(source, name, f"negative ({value} {f.metadata['unit']})")
            if f.metadata["strict"] and value == 0:
                raise ParameterError(source, name, f"must be positive, got 0 {f.metadata['unit']}")
        values[f.name] = value
    return cls(**values)


def parse_params(data: Any, source: str = "<memory>") -> ParamSet:
    """Validate a parameter mapping (I/O-free).

    Parameters
    ----------
    data : mapping
        With ``vehicle``, ``strut`` and ``actuator`` sections of numbers.
    source : str
        Name of the file the mapping came from, used in error messages.

    Raises
    ------
    ParameterError
        Naming the source and the dotted field, for a missing, unknown,
        non-numeric, non-finite or negative value, or an inconsistent set.
    """
    if not isinstance(data, Mapping):
        raise ParameterError(source, "", "expected a mapping with vehicle, strut, actuator")
    vehicle = _section(VehicleParams, data.get("vehicle"), "vehicle", source)
    strut = _section(StrutParams, data.get("strut"), "strut", source)
    actuator = _section(ActuatorParams, data.get("actuator"), "actuator", source)
    if not 0.0 < vehicle.front_mass_fraction < 1.0:
        raise ParameterError(source, "vehicle.front_mass_fraction", "must lie strictly in (0, 1)")
    sprung_plus_unsprung = vehicle.body_mass + 4.0 * vehicle.wheel_mass
    if abs(sprung_plus_unsprung - vehicle.total_mass) > 0.02 * vehicle.total_mass:
        raise ParameterError(
            source,
            "vehicle.total_mass",
            f"{vehicle.total_mass} kg disagrees with body_mass + 4 wheel_mass = "
            f"{sprung_plus_unsprung:.1f} kg by more than 2 %",
        )
    return ParamSet(vehicle=vehicle, strut=strut, actuator=actuator, source=source)


def load_params(path: str | Path | None = None) -> ParamSet:
    """Load and validate a parameter file; ``None`` loads the shipped Table 1 set.

    Raises
    ------
    ParameterError
        For an unreadable file, bad YAML or any bad field; the message names
        the file and the field.
    """
    if path is None:
        ref = resources.files("learig.data").joinpath(DEFAULT_PARAMS_NAME)
        text, source = ref.read_text(encoding="utf-8"), f"learig/data/{DEFAULT_PARAMS_NAME}"
    else:
        source = str(path)
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as err:
            raise ParameterError(source, "", f"cannot read: {err.strerror}") from err
        except UnicodeDecodeError as err:
            raise ParameterError(source, "", f"not UTF-8 text (byte {err.start})") from err
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ParameterError(source, "", f"not valid YAML: {err}") from err
    return parse_params(data, source)
