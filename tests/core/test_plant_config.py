"""Plant parameters: plant.yaml loads to the documented values; bad input is refused naming
the parameter, its limit and (from a file) the file and line."""

from __future__ import annotations

from pathlib import Path

import pytest
from mts_core.plant import Plant, PlantConfig, load_plant_config

from tests.graph import CORE_DATA

WS = Path(__file__).resolve().parents[2]
YAML = CORE_DATA / "plant.yaml"


def test_plant_yaml_loads_and_converts_mm_to_metres() -> None:
    cfg = load_plant_config(YAML)
    assert cfg.rollers.radius_driving == pytest.approx(0.010, rel=1e-12)
    assert cfg.sheet.length == pytest.approx(0.294, rel=1e-12)
    assert cfg.line_sensors.x_sensor == pytest.approx(-0.005, rel=1e-12)
    assert cfg.flexible.segment_length == pytest.approx(0.003, rel=1e-12)


def test_density_and_ei_readings() -> None:
    sheet = load_plant_config(YAML).sheet
    assert sheet.density == pytest.approx(800.0, rel=1e-9)  # not the paper's 8e-6 g/mm^3
    assert sheet.mass == pytest.approx(0.080 * 0.210 * 0.294, rel=1e-9)
    assert sheet.ei == pytest.approx(2.25e9 * 1e-4**3 / 12 * 0.210, rel=1e-9)
    okuna = PlantConfig().with_overrides({"sheet.ei_model": "okuna_v"}).sheet.ei
    assert okuna == pytest.approx(2.27e-10 * 80**2.93 * 0.210, rel=1e-9)
    assert 0.4 < okuna / sheet.ei < 2.5  # the paper's two numbers agree within about 2.2x


@pytest.mark.parametrize(
    ("key", "value", "words"),
    [
        ("rollers.roller_mass", -0.01, ["rollers.roller_mass", "below", "0"]),
        ("contact.mu_driving", 2.5, ["contact.mu_driving", "above", "2"]),
        ("contact.mu_driven", -0.1, ["contact.mu_driven", "below", "0"]),
        ("guide.mu", 3.0, ["guide.mu", "above", "2"]),
        ("contact.normal_force", -0.5, ["contact.normal_force", "below", "0"]),
        ("motor.rotor_inertia", -1e-6, ["motor.rotor_inertia", "below"]),
        ("sheet.model", "floppy", ["sheet.model", "rigid", "flexible"]),
    ],
)
def test_non_physical_override_is_refused_naming_parameter_and_limit(
    key: str, value: object, words: list[str]
) -> None:
    with pytest.raises(ValueError) as exc:
        load_plant_config(YAML, {key: value})
    for w in words:
        assert w in str(exc.value)


def test_bad_value_in_file_names_file_and_line(tmp_path: Path) -> None:
    text = YAML.read_text().replace("  roller_mass: 0.010", "  roller_mass: -0.010")
    bad = tmp_path / "plant.yaml"
    bad.write_text(text)
    line = next(i for i, s in enumerate(text.splitlines(), 1) if s.startswith("  roller_mass:"))
    with pytest.raises(
        ValueError, match=rf"plant.yaml:{line}: rollers.roller_mass = -0.01 is below its limit 0"
    ):
        load_plant_config(bad)


def test_yaml_syntax_error_names_file_and_line(tmp_path: Path) -> None:
    bad = tmp_path / "plant.yaml"
    bad.write_text("motor:\n  microsteps: 16\n  holding_torque: [0.4\nrollers:\n  n_pairs: 3\n")
    with pytest.raises(ValueError, match=r"plant.yaml:\d+: YAML error"):
        load_plant_config(bad)


def test_unknown_key_is_refused(tmp_path: Path) -> None:
    bad = tmp_path / "plant.yaml"
    bad.write_text("contact:\n  normal_forse: 0.7\n")
    with pytest.raises(ValueError, match=r"plant.yaml:2: unknown parameter contact.normal_forse"):
        load_plant_config(bad)


def test_plant_refuses_negative_normal_force_at_run_time() -> None:
    plant = Plant(PlantConfig())
    with pytest.raises(ValueError, match="normal_force"):
        plant.set_normal_force(-1.0)
    with pytest.raises(ValueError, match="dt"):
        plant.step(0.0, True, 0.0)
    with pytest.raises(ValueError, match="step_rate"):
        plant.step(float("nan"), True, 0.002)
