"""Parameter file loading and validation."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from learig.errors import ConfigError, ParameterError
from learig.plant_rt.params import load_params, parse_params

DEFAULT = Path(__file__).parents[1] / "src/learig/data/vehicle_jaguar_xj.yaml"


def _write(tmp_path: Path, mutate) -> Path:
    data = yaml.safe_load(DEFAULT.read_text())
    mutate(data)
    p = tmp_path / "car.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def test_table1_in_si_units(params):
    v = params.vehicle
    assert v.tyre_stiffness == 180_000.0  # the paper's "N/mm" is a slip
    assert v.damping_front == 1000.0 and v.damping_rear == 1130.0
    assert v.spring_rate_front == 20_100.0
    assert params.strut.spring_rate == 30_000.0
    assert params.actuator.delay == 0.010 and params.actuator.bandwidth == 100.0


def test_corner_masses_from_distribution(params):
    front = params.quarter_car("front")
    rear = params.quarter_car("rear")
    assert front.sprung_mass == pytest.approx(1665 * 0.52 / 2)
    assert rear.sprung_mass == pytest.approx(1665 * 0.48 / 2)
    assert 2 * (front.sprung_mass + rear.sprung_mass) == pytest.approx(1665)
    active = params.quarter_car("front", active=True)
    assert active.spring_rate == 30_000.0 and active.damping == 0.0


@pytest.mark.parametrize(
    ("mutate", "field", "reason"),
    [
        (lambda d: d["vehicle"].pop("wheel_mass"), "vehicle.wheel_mass", "missing"),
        (lambda d: d["vehicle"].update(body_mass=-3.0), "vehicle.body_mass", "negative"),
        (lambda d: d["actuator"].update(delay="ten ms"), "actuator.delay", "not a number"),
        (lambda d: d["strut"].update(spring_rate=0), "strut.spring_rate", "positive"),
        (lambda d: d["vehicle"].update(wheel_mas=1.0), "vehicle.wheel_mas", "unknown field"),
        (lambda d: d.pop("actuator"), "actuator", "missing section"),
        (lambda d: d["vehicle"].update(total_mass=3000.0), "vehicle.total_mass", "disagrees"),
    ],
)
def test_bad_field_names_file_and_field(tmp_path, mutate, field, reason):
    path = _write(tmp_path, mutate)
    with pytest.raises(ParameterError) as exc:
        load_params(path)
    msg = str(exc.value)
    assert str(path) in msg and field in msg and reason in msg
    assert exc.value.field == field
    assert isinstance(exc.value, ValueError) and isinstance(exc.value, ConfigError)


def test_signed_product_of_inertia_allowed(params):
    assert params.vehicle.product_of_inertia_xz < 0


def test_bad_yaml_and_missing_file(tmp_path):
    p = tmp_path / "broken.yaml"
    p.write_text("vehicle: [1, 2\n")
    with pytest.raises(ParameterError, match=r"broken\.yaml.*not valid YAML"):
        load_params(p)
    with pytest.raises(ParameterError, match=r"nothere\.yaml.*cannot read"):
        load_params(tmp_path / "nothere.yaml")
    with pytest.raises(ParameterError, match="expected a mapping"):
        parse_params([1, 2], "list.yaml")
