"""Plant parameters: plant.yaml loads to the documented values; bad input is refused naming
the parameter, its limit and (from a file) the file and line."""

from __future__ import annotations

from pathlib import Path

import pytest
from mts_core.plant import Plant, PlantConfig, load_plant_config, load_uncertainty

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


# ---------------------------------------------------------------- the uncertainty section
FITTED = """profile: testbed
contact:
  creep_coefficient: 0.58
uncertainty:
  contact.creep_coefficient: [0.55, 0.61]
  testbed.adjuster_stiffness: [1150.0, 1290.0]
  sheet.youngs_modulus: [2.0e9, 2.5e9]
"""


def test_uncertainty_section_is_read_and_ignored_by_the_config(tmp_path: Path) -> None:
    f = tmp_path / "fitted.yaml"
    f.write_text(FITTED)
    assert load_uncertainty(f) == {
        "contact.creep_coefficient": (0.55, 0.61),
        "testbed.adjuster_stiffness": (1150.0, 1290.0),
        "sheet.youngs_modulus": (2.0e9, 2.5e9),
    }
    cfg = load_plant_config(f)
    assert cfg == PlantConfig().with_overrides({"profile": "testbed", "contact.creep_coefficient": 0.58})
    assert load_uncertainty(YAML) == {}  # the shipped file has none


@pytest.mark.parametrize(
    ("entry", "words"),
    [
        ("contact.creep_coefficient: [0.61, 0.55]", "low 0.61 is above high 0.55"),
        ("contact.creep_coefficient: [0.55, .nan]", "must be [low, high], two finite numbers"),
        ("contact.creep_coefficient: [0.55]", "must be [low, high], two finite numbers"),
        ("contact.creep_coefficient: 0.55", "must be [low, high], two finite numbers"),
        ("contact.creep_coefficient: [low, 0.6]", "must be [low, high], two finite numbers"),
        ("contact.creep: [0.5, 0.6]", "uncertainty.contact.creep: not a plant parameter"),
        ("cotnact.mu_driving: [0.3, 0.4]", "uncertainty.cotnact.mu_driving: not a plant parameter"),
        ("sheet.length_mm: [290, 300]", "SI names here: sheet.length"),
        ("rollers.n_pairs: [2, 4]", "uncertainty.rollers.n_pairs: is an integer"),
        ("contact.law: [0, 1]", "uncertainty.contact.law: is a choice"),
        ("contact.mu_driving: [2.5, 3.0]", "lies outside the parameter's limits [0.0, 2.0]"),
    ],
)
def test_a_bad_uncertainty_entry_names_file_line_and_reason(tmp_path: Path, entry: str, words: str) -> None:
    f = tmp_path / "fitted.yaml"
    f.write_text(f"contact:\n  normal_force: 0.7\nuncertainty:\n  guide.mu: [0.1, 0.3]\n  {entry}\n")
    for load in (load_uncertainty, load_plant_config):
        with pytest.raises(ValueError) as exc:
            load(f)
        assert str(exc.value).startswith(f"{f}:5: ") and words in str(exc.value), exc.value


def test_uncertainty_must_be_a_mapping_and_name_each_parameter_once(tmp_path: Path) -> None:
    f = tmp_path / "fitted.yaml"
    f.write_text("uncertainty: [0.5, 0.6]\n")
    with pytest.raises(ValueError, match=r"fitted.yaml:1: section 'uncertainty' must be a mapping"):
        load_uncertainty(f)
    f.write_text("uncertainty:\n  guide.mu: [0.1, 0.3]\n  guide.mu: [0.1, 0.2]\n")
    with pytest.raises(ValueError, match=r"fitted.yaml:3: uncertainty.guide.mu: given twice"):
        load_uncertainty(f)


def test_an_override_naming_no_section_is_refused_naming_the_sections() -> None:
    for key in ("validate.x", "uncertainty.contact", "contact", "sheet.density"):
        with pytest.raises(ValueError, match=rf"unknown plant parameter {key!r}"):
            PlantConfig().with_overrides({key: 1.0})
    with pytest.raises(ValueError, match=r"SI names here: sheet.length, in m"):
        PlantConfig().with_overrides({"sheet.length_mm": 294.0})


def test_plant_yaml_with_sets_si_values_over_mm_keys_and_keeps_the_rest(tmp_path: Path) -> None:
    from mts_core.plant.config import plant_yaml_with

    sets = {"sheet.length": 0.297, "contact.creep_coefficient": 0.5, "profile": "testbed"}
    text = plant_yaml_with(YAML.read_text() + "uncertainty:\n  guide.mu: [0.1, 0.3]\n", sets, "# header\n")
    assert text.startswith("# header\n") and "  length_mm" not in text and "  length: 0.297" in text
    assert "  guide.mu: [0.1, 0.3]" in text
    f = tmp_path / "merged.yaml"
    f.write_text(text)
    assert load_plant_config(f) == load_plant_config(YAML, sets)
    assert load_uncertainty(f) == {"guide.mu": (0.1, 0.3)}
