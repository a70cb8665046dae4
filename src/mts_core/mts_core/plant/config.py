"""Plant parameters: dataclasses with SI fields, loaded from a ``plant.yaml``
(the shipped one is ``mts_core/data/plant.yaml``).

The YAML file groups parameters by section (``motor``, ``rollers``, ``contact``, ``sheet``,
``flexible``, ``guide``, ``encoders``, ``load_cells``, ``line_sensors``, ``integration``,
``testbed``) and sets ``profile``. A key ending in ``_mm`` is in millimetres and is converted to
metres once, here, at load (the field name drops the suffix). Every value is checked: a
non-physical value (negative mass, friction coefficient outside [0, 2], negative force, ...)
raises ``ValueError`` naming the parameter, its limit and, when it came from a file, the file
and line.

An optional top-level ``uncertainty:`` section maps dotted SI parameter names to ``[low,
high]`` 95 % intervals (a fitted plant says how well it knows its numbers). PlantConfig
ignores it; :func:`load_uncertainty` returns it, validated (each key a real-valued parameter,
each value two finite numbers with low <= high that meet the parameter's limits). ``mts
robust --plant FILE`` draws those parameters around the file's values (docs/batch.md).

Two readings of the paper's numbers are fixed here (see docs/plant.md):

* density: the paper's "8e-6 g/mm^3" cannot be 80 g/m^2 paper 0.1 mm thick (that is
  8e-4 g/mm^3 = 800 kg/m^3). The plant derives the density from grammage / thickness.
* bending stiffness: ``ei_model: plate`` uses E t^3 / 12 (E = 2250 MPa, the paper's
  section 3.2) times the full sheet width, so that the mass and the stiffness of the 2-D
  model refer to the same width basis and forces come out in newtons for the whole sheet.
  ``okuna_v`` / ``okuna_h`` use the paper's eqs. (1)-(2), read as N m^2 per metre of width.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import yaml

G = 9.80665  # m/s^2, standard gravity


@dataclass(frozen=True)
class MotorConfig:
    """Stepper motor and drive (hybrid stepper, 1.8 deg, micro-stepping drive)."""

    full_steps_per_rev: int = 200  # 1, 1.8 deg full step (paper, section 2.1)
    microsteps: int = 16  # 1, microsteps per full step of the drive
    holding_torque: float = 0.40  # N m, peak static torque at standstill (NEMA 17 class)
    pullout_corner: float = 1500.0  # full steps/s at which the pull-out torque falls to 1/sqrt(2)
    rotor_inertia: float = 5.7e-6  # kg m^2, rotor (NEMA 17 class, 57 g cm^2)
    em_damping: float = 5.0e-3  # N m s/rad, electromagnetic damping of rotor vs. field speed


@dataclass(frozen=True)
class RollerConfig:
    """Both shafts: three urethane rollers each (paper, section 2.1)."""

    radius_driving: float = 0.010  # m, R1
    radius_driven: float = 0.010  # m, R2
    roller_mass: float = 0.010  # kg, M1 = M2, one roller (I_G = M R^2 / 2, eqs. 3 and 5)
    n_pairs: int = 3  # 1, roller pairs sharing the normal force
    shaft_inertia: float = 2.5e-7  # kg m^2, each shaft without rollers
    bearing_torque_driving: float = 3.0e-5  # N m, Coulomb bearing torque, driving shaft
    bearing_viscous_driving: float = 1.0e-5  # N m s/rad, viscous drag, driving shaft
    bearing_torque_driven: float = 3.0e-5  # N m, Coulomb bearing torque, driven shaft
    bearing_viscous_driven: float = 1.0e-5  # N m s/rad, viscous drag, driven shaft


@dataclass(frozen=True)
class ContactConfig:
    """Nip contact law (creep with micro-slip, or the paper's Coulomb sgn())."""

    law: str = "creep"  # creep | coulomb
    normal_force: float = 0.7  # N, total nip normal force N (all three pairs)
    mu_driving: float = 0.44  # 1, mu1, driving roller on paper (paper, section 3.2)
    mu_driven: float = 0.44  # 1, mu2, driven roller on paper
    mu_roller_roller: float = 0.8  # 1, urethane on urethane when no sheet is in the nip
    creep_coefficient: float = 0.62  # N per unit slip ratio at normal_force_ref (calibrated)
    normal_force_ref: float = 0.7  # N, force at which creep_coefficient holds
    creep_exponent: float = 0.5  # 1, creep coefficient ~ N^exponent (Hertz line contact: 1/2)
    creep_speed_min: float = 1.0e-3  # m/s, rolling speed floor of the slip ratio (standstill)
    coulomb_velocity: float = 1.0e-3  # m/s, regularisation of sgn() for the implicit integrator


@dataclass(frozen=True)
class SheetConfig:
    """The sheet (paper, section 2.2): 80 g/m^2, 210 x 294 mm, 0.1 mm."""

    model: str = "rigid"  # rigid | flexible
    length: float = 0.294  # m, along the feed direction
    width: float = 0.210  # m
    thickness: float = 1.0e-4  # m
    grammage: float = 0.080  # kg/m^2
    youngs_modulus: float = 2.25e9  # Pa, E (paper, section 3.2: 2250, read as MPa)
    ei_model: str = "plate"  # plate | okuna_v | okuna_h
    start_gap: float = 2.0e-3  # m, leading edge this far upstream of the nip at feed_sheet()

    @property
    def density(self) -> float:
        """kg/m^3, grammage / thickness (800 kg/m^3 for 80 g/m^2 at 0.1 mm)."""
        return self.grammage / self.thickness

    @property
    def mass(self) -> float:
        """kg, m of eq. (4): grammage x width x length."""
        return self.grammage * self.width * self.length

    @property
    def mass_per_length(self) -> float:
        """kg/m, along the feed direction (whole width)."""
        return self.grammage * self.width

    @property
    def ei(self) -> float:
        """N m^2, bending stiffness of the whole sheet width about the cross-feed axis."""
        if self.ei_model == "plate":
            return self.youngs_modulus * self.thickness**3 / 12.0 * self.width
        w_gsm = self.grammage * 1000.0
        coef = 2.27e-10 if self.ei_model == "okuna_v" else 1.92e-10  # eqs. (1), (2)
        return coef * w_gsm**2.93 * self.width


@dataclass(frozen=True)
class FlexibleConfig:
    """The paper's flexible sheet: rigid segments, rotational springs and dampers (k = EI/L)."""

    n_segments: int = 99  # 1 (paper, section 3.2)
    segment_length: float = 3.0e-3  # m (paper, section 3.2); 99 x 3 mm = 297 mm ~ the sheet
    damping_time: float = 1.0e-3  # s, joint damper c = k * damping_time
    contact_stiffness: float = 50.0  # N/m per node, penalty against guide and lower roller
    contact_damping: float = 0.02  # N s/m per node
    theta: float = 0.6  # 1, implicit theta-method weight (0.5 trapezoid, 1 backward Euler)


@dataclass(frozen=True)
class GuideConfig:
    """Guide track under the sheet: F_k3 = mu3 N3 (eq. 4)."""

    mu: float = 0.20  # 1, mu3, paper on the guide
    drop: float = 1.5e-3  # m, downstream guide this far below the nip line (flexible model)
    start: float = 12.0e-3  # m, downstream guide starts this far past the nip line


@dataclass(frozen=True)
class EncoderConfig:
    """Quadrature encoders on both shafts (E40S class)."""

    pulses_per_rev: int = 2500  # 1, lines per revolution; x4 counting -> 10000 counts/rev


@dataclass(frozen=True)
class LoadCellConfig:
    """Two load cells at the ends of the driven shaft, HX711-class 24-bit ADC."""

    rate: float = 80.0  # Hz, conversion rate
    scale: float = 7400.0  # counts/N
    offset_left: int = 12000  # counts at zero force
    offset_right: int = -8000  # counts at zero force
    noise: float = 8.0  # counts, standard deviation of conversion noise

    def force(self, counts: tuple[int, int]) -> float:
        """N, the total force of the (left, right) counts as the load_cell_reader reads them
        untared: its datasheet calibration (mts_nodes/data/load_cells.yaml) is these offsets and
        1 / scale, and F = (counts - offset) * (1 / scale) per cell, summed, to the last bit."""
        k = 1.0 / self.scale
        return (counts[0] - float(self.offset_left)) * k + (counts[1] - float(self.offset_right)) * k


@dataclass(frozen=True)
class LineSensorConfig:
    """Two laser line sensors over the printed lines (paper, section 4.1)."""

    x_sensor: float = -5.0e-3  # m, position along the path relative to the nip line
    spacing: float = 50.0e-3  # m, distance between the two sensors across the width
    spot: float = 0.2e-3  # m, laser spot diameter
    threshold: float = 0.5  # 1, dark fraction of the spot at which the output switches
    jitter: float = 10.0e-6  # s, standard deviation of the edge timestamps
    sheet_skew: float = 0.0  # rad, sheet yaw (sensor 1 sees lines shifted by spacing*tan)
    line_sigma: float = 0.03  # 1, spacing irregularity of the printed pattern (fraction)


@dataclass(frozen=True)
class TestbedConfig:
    """What the paper's rig had that the ideal plant lacks (docs/plant.md argues each default).

    Used only when ``PlantConfig.profile == "testbed"``; the ideal profile ignores it. Every
    effect has its own parameter, and 0 switches that effect off.
    """

    daq_rate: float = 1000.0  # Hz, the DAQ's sample rate of the line sensors (xPC Target base rate)
    sensor_response: float = 0.5e-3  # s, the line sensors' switching delay (1 kHz class sensor)
    runout_driving: float = 38.0e-6  # m, eccentricity of the driving rollers (76 um TIR / 2)
    runout_driven: float = 38.0e-6  # m, eccentricity of the driven rollers
    runout_phase_driving: float = 0.0  # rad, angle of the driving rollers' high point at theta1 = 0
    runout_phase_driven: float = 2.0  # rad, the same for the driven rollers
    adjuster_stiffness: float = 1000.0  # N/m, spring of the position adjuster (both ends together)
    encoder_torque: float = 1.5e-4  # N m, running drag of each shaft's encoder (Coulomb)
    encoder_inertia: float = 4.0e-6  # kg m^2, each encoder's rotor (E40S: max 40 g cm^2)
    detent_torque: float = 0.0  # N m, stepper detent torque amplitude (4 cycles per electrical cycle)


@dataclass(frozen=True)
class IntegrationConfig:
    """Internal time stepping."""

    max_substep: float = 2.0e-3  # s, longest internal step (the sample period is divided)


@dataclass(frozen=True)
class PlantConfig:
    """All plant parameters, SI units. See the section dataclasses for each field's unit."""

    motor: MotorConfig = field(default_factory=MotorConfig)
    rollers: RollerConfig = field(default_factory=RollerConfig)
    contact: ContactConfig = field(default_factory=ContactConfig)
    sheet: SheetConfig = field(default_factory=SheetConfig)
    flexible: FlexibleConfig = field(default_factory=FlexibleConfig)
    guide: GuideConfig = field(default_factory=GuideConfig)
    encoders: EncoderConfig = field(default_factory=EncoderConfig)
    load_cells: LoadCellConfig = field(default_factory=LoadCellConfig)
    line_sensors: LineSensorConfig = field(default_factory=LineSensorConfig)
    integration: IntegrationConfig = field(default_factory=IntegrationConfig)
    testbed: TestbedConfig = field(default_factory=TestbedConfig)
    profile: str = "ideal"  # ideal | testbed

    def validate(self) -> PlantConfig:
        """Raise ValueError naming the first non-physical parameter and its limit."""
        for section, limits in _LIMITS.items():
            obj = getattr(self, section)
            for name, (lo, hi) in limits.items():
                _check(f"{section}.{name}", getattr(obj, name), lo, hi)
        if self.profile not in PROFILES:
            raise ValueError(f"profile = {self.profile!r} is not one of {', '.join(PROFILES)}")
        for section, choices in _CHOICES.items():
            for name, allowed in choices.items():
                v = getattr(getattr(self, section), name)
                if v not in allowed:
                    raise ValueError(f"{section}.{name} = {v!r} is not one of {', '.join(allowed)}")
        return self

    def with_overrides(self, overrides: dict[str, Any]) -> PlantConfig:
        """A copy with dotted-name overrides applied, e.g. {"contact.normal_force": 0.3},
        then validated. Values are SI (no _mm keys here)."""
        cfg = self
        for key, value in overrides.items():
            if key == "profile":
                cfg = replace(cfg, profile=_coerce(key, cfg.profile, value))
                continue
            section, _, name = key.partition(".")
            if not name or section not in SECTIONS:
                raise ValueError(
                    f"unknown plant parameter {key!r} (expected profile or SECTION.NAME, SECTION one of "
                    f"{', '.join(SECTIONS)})"
                )
            sub = getattr(cfg, section)
            if name not in {f.name for f in fields(sub)}:
                hint = f" (SI names here: {key[:-3]}, in m)" if name.endswith("_mm") else ""
                raise ValueError(f"unknown plant parameter {key!r}{hint}")
            cfg = replace(cfg, **{section: replace(sub, **{name: _coerce(key, getattr(sub, name), value)})})
        return cfg.validate()

    def value(self, key: str) -> Any:
        """The value of a dotted SI name (``"contact.creep_coefficient"``, or ``"profile"``)."""
        if key == "profile":
            return self.profile
        section, _, name = key.partition(".")
        if section not in SECTIONS or name not in {f.name for f in fields(getattr(self, section))}:
            raise ValueError(f"unknown plant parameter {key!r}")
        return getattr(getattr(self, section), name)


# the sections of PlantConfig (its dataclass fields but profile)
SECTIONS = tuple(f.name for f in fields(PlantConfig) if f.name != "profile")

_INF = math.inf
# section -> name -> (lo, hi), inclusive. Masses, inertias, forces, stiffnesses >= 0;
# friction coefficients in [0, 2] (an elastomer on paper rarely exceeds 1.5).
_LIMITS: dict[str, dict[str, tuple[float, float]]] = {
    "motor": {
        "full_steps_per_rev": (4, 1000),
        "microsteps": (1, 256),
        "holding_torque": (0.0, 50.0),
        "pullout_corner": (1.0, 1e6),
        "rotor_inertia": (1e-9, 1.0),
        "em_damping": (0.0, 10.0),
    },
    "rollers": {
        "radius_driving": (1e-3, 0.5),
        "radius_driven": (1e-3, 0.5),
        "roller_mass": (0.0, 100.0),
        "n_pairs": (1, 20),
        "shaft_inertia": (0.0, 1.0),
        "bearing_torque_driving": (0.0, 10.0),
        "bearing_viscous_driving": (0.0, 10.0),
        "bearing_torque_driven": (0.0, 10.0),
        "bearing_viscous_driven": (0.0, 10.0),
    },
    "contact": {
        "normal_force": (0.0, 1000.0),
        "mu_driving": (0.0, 2.0),
        "mu_driven": (0.0, 2.0),
        "mu_roller_roller": (0.0, 2.0),
        "creep_coefficient": (1e-6, 1e6),
        "normal_force_ref": (1e-6, 1000.0),
        "creep_exponent": (0.0, 2.0),
        "creep_speed_min": (1e-6, 1.0),
        "coulomb_velocity": (1e-9, 1.0),
    },
    "sheet": {
        "length": (0.01, 2.0),
        "width": (0.01, 2.0),
        "thickness": (1e-6, 0.01),
        "grammage": (1e-3, 2.0),
        "youngs_modulus": (1e6, 1e12),
        "start_gap": (0.0, 0.1),
    },
    "flexible": {
        "n_segments": (2, 1000),
        "segment_length": (1e-4, 0.1),
        "damping_time": (0.0, 10.0),
        "contact_stiffness": (0.0, 1e6),
        "contact_damping": (0.0, 1e3),
        "theta": (0.5, 1.0),
    },
    "guide": {"mu": (0.0, 2.0), "drop": (0.0, 0.1), "start": (0.0, 0.5)},
    "encoders": {"pulses_per_rev": (1, 1_000_000)},
    "load_cells": {
        "rate": (0.1, 10000.0),
        "scale": (1e-3, 1e9),
        "offset_left": (-(2**23), 2**23 - 1),
        "offset_right": (-(2**23), 2**23 - 1),
        "noise": (0.0, 1e6),
    },
    "line_sensors": {
        "x_sensor": (-0.5, 0.0),
        "spacing": (0.0, 1.0),
        "spot": (0.0, 0.29e-3),
        "threshold": (0.01, 0.99),
        "jitter": (0.0, 1e-2),
        "sheet_skew": (-0.5, 0.5),
        "line_sigma": (0.0, 0.29),
    },
    "integration": {"max_substep": (1e-6, 0.01)},
    "testbed": {
        "daq_rate": (0.0, 1e7),
        "sensor_response": (0.0, 0.1),
        "runout_driving": (0.0, 1e-3),
        "runout_driven": (0.0, 1e-3),
        "runout_phase_driving": (-10.0, 10.0),
        "runout_phase_driven": (-10.0, 10.0),
        "adjuster_stiffness": (0.0, 1e7),
        "encoder_torque": (0.0, 1.0),
        "encoder_inertia": (0.0, 1.0),
        "detent_torque": (0.0, 10.0),
    },
}
PROFILES = ("ideal", "testbed")
_CHOICES: dict[str, dict[str, tuple[str, ...]]] = {
    "contact": {"law": ("creep", "coulomb")},
    "sheet": {"model": ("rigid", "flexible"), "ei_model": ("plate", "okuna_v", "okuna_h")},
}


def parameter_limits(key: str) -> tuple[float, float]:
    """The physical limits (inclusive) of a numeric parameter, by dotted SI name; a real-valued
    parameter without limits of its own is (-inf, inf). ValueError for an unknown name or one
    that is not a number (a choice, the profile)."""
    default = PlantConfig().value(key) if key != "profile" else ""
    if isinstance(default, str):
        raise ValueError(f"plant parameter {key!r} is not a number")
    section, _, name = key.partition(".")
    return _LIMITS.get(section, {}).get(name, (-_INF, _INF))


def _check(name: str, value: Any, lo: float, hi: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    if value < lo:
        raise ValueError(f"{name} = {value} is below its limit {lo}")
    if value > hi:
        raise ValueError(f"{name} = {value} is above its limit {hi}")


def _coerce(key: str, current: Any, value: Any) -> Any:
    if isinstance(value, str) and not isinstance(current, str):
        try:  # YAML 1.1 reads "2.25e9" (no exponent sign) as a string
            value = float(value)
        except ValueError:
            pass
    if isinstance(current, str):
        if not isinstance(value, str):
            raise ValueError(f"{key} must be a string, got {value!r}")
        return value
    if isinstance(current, int) and not isinstance(current, bool):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or int(value) != value:
            raise ValueError(f"{key} must be an integer, got {value!r}")
        return int(value)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{key} must be a number, got {value!r}")
    return float(value)


def load_plant_config(path: str | Path | None = None, overrides: dict[str, Any] | None = None) -> PlantConfig:
    """Read plant.yaml (None: the defaults of the dataclasses), apply overrides, validate.

    Args:
        path: the YAML file. Sections and keys as the dataclasses; ``*_mm`` keys in mm; an
            ``uncertainty:`` section is validated and otherwise ignored (load_uncertainty).
        overrides: dotted SI names -> values, e.g. ``{"contact.normal_force": 0.3}``.

    Raises:
        ValueError: a YAML syntax error, an unknown key or a bad value, naming the file and
            line; or a bad override naming the parameter and its limit.
    """
    cfg = PlantConfig()
    if path is not None:
        cfg, _ = _load_file(Path(path))
    return cfg.with_overrides(overrides or {})


def load_uncertainty(path: str | Path) -> dict[str, tuple[float, float]]:
    """The ``uncertainty:`` section of a plant.yaml: dotted SI name -> (low, high), the
    parameter's 95 % interval; {} when the file has none. The whole file is checked as
    load_plant_config checks it.

    Raises:
        ValueError: naming the file and line: a key that is not a real-valued plant parameter
            (an integer, a choice, a ``_mm`` name), a value that is not two finite numbers with
            low <= high, an interval wholly outside the parameter's limits, a key given twice.
    """
    _, uncertainty = _load_file(Path(path))
    return uncertainty


def plant_yaml_with(text: str, overrides: Mapping[str, Any], header: str = "") -> str:
    """The plant.yaml ``text`` with dotted SI ``overrides`` set in it, as YAML (its comments
    are not kept; ``header``, comment lines, goes first). A parameter given in the text as
    ``NAME_mm`` is replaced by its SI key; ``profile`` is the top-level key; the rest of the
    text (the uncertainty section among it) is kept. The overrides are not checked here:
    load the result (or check them with load_plant_config) before a run reads it."""
    data = yaml.safe_load(text) or {}
    if not isinstance(data, dict):
        raise ValueError("the plant config must be a mapping of sections")
    for key, value in overrides.items():
        value = value.item() if hasattr(value, "item") else value  # a numpy scalar
        if key == "profile":
            data["profile"] = value
            continue
        section, _, name = key.partition(".")
        if not isinstance(data.get(section), dict):
            data[section] = {}
        data[section].pop(f"{name}_mm", None)
        data[section][name] = value
    return header + yaml.dump(data, Dumper=_PlantDumper, sort_keys=False)


class _PlantDumper(yaml.SafeDumper):
    """Sections as block mappings, lists (the uncertainty intervals) on one line: [low, high]."""


_PlantDumper.add_representer(
    list, lambda d, v: d.represent_sequence("tag:yaml.org,2002:seq", v, flow_style=True)
)


UNCERTAINTY = "uncertainty"  # the optional top-level section of 95 % intervals


def _load_file(path: Path) -> tuple[PlantConfig, dict[str, tuple[float, float]]]:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise ValueError(f"{path}: cannot read plant config: {e}") from e
    cfg, uncertainty = _parse(path, text)
    return cfg, dict(uncertainty)


@functools.lru_cache(maxsize=16)
def _parse(path: Path, text: str) -> tuple[PlantConfig, dict[str, tuple[float, float]]]:
    """The file's config and uncertainty section, parsed and checked once per text: a batch
    reads one plant.yaml for every run (12 ms of a 120 ms Monte Carlo run was this parse).
    Keyed by the text read, so an edited file is parsed again; the config is frozen, and the
    caller copies the dict."""
    try:
        root = yaml.compose(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        line = f":{mark.line + 1}" if mark is not None else ""
        raise ValueError(f"{path}{line}: YAML error: {getattr(e, 'problem', e)}") from e
    cfg = PlantConfig()
    uncertainty: dict[str, tuple[float, float]] = {}
    if root is None:
        return cfg, uncertainty
    if not isinstance(root, yaml.MappingNode):
        raise ValueError(f"{path}:{root.start_mark.line + 1}: the plant config must be a mapping of sections")
    for knode, vnode in root.value:
        section = knode.value
        where = f"{path}:{knode.start_mark.line + 1}"
        if section == "profile":
            if not isinstance(vnode, yaml.ScalarNode) or vnode.value not in PROFILES:
                raise ValueError(
                    f"{where}: profile must be one of {', '.join(PROFILES)}, got {vnode.value!r}"
                )
            cfg = replace(cfg, profile=vnode.value)
            continue
        if section == UNCERTAINTY:
            uncertainty = _uncertainty(path, knode, vnode)
            continue
        if section not in SECTIONS:
            raise ValueError(f"{where}: unknown section {section!r}")
        if not isinstance(vnode, yaml.MappingNode):
            raise ValueError(f"{where}: section {section!r} must be a mapping")
        sub = getattr(cfg, section)
        names = {f.name for f in fields(sub)}
        for k2, v2 in vnode.value:
            key = k2.value
            where = f"{path}:{k2.start_mark.line + 1}"
            name, scale = (key[:-3], 1e-3) if key.endswith("_mm") else (key, 1.0)
            if name not in names:
                raise ValueError(f"{where}: unknown parameter {section}.{key}")
            try:
                value = yaml.safe_load(yaml.serialize(v2))
                value = _coerce(f"{section}.{name}", getattr(sub, name), value)
                if scale != 1.0:
                    value = float(value) * scale
                sub = replace(sub, **{name: value})
                dataclasses.replace(cfg, **{section: sub}).validate()
            except (ValueError, TypeError) as e:
                raise ValueError(f"{where}: {e}") from e
        cfg = replace(cfg, **{section: sub})
    return cfg, uncertainty


def _uncertainty(path: Path, knode: yaml.Node, vnode: yaml.Node) -> dict[str, tuple[float, float]]:
    """The uncertainty section's intervals, each checked (see load_uncertainty)."""
    if not isinstance(vnode, yaml.MappingNode):
        raise ValueError(
            f"{path}:{knode.start_mark.line + 1}: section {UNCERTAINTY!r} must be a mapping of "
            "SECTION.NAME: [low, high] (SI)"
        )
    out: dict[str, tuple[float, float]] = {}
    defaults = PlantConfig()
    for k, v in vnode.value:
        key = str(k.value)
        where = f"{path}:{k.start_mark.line + 1}: {UNCERTAINTY}.{key}"
        if key in out:
            raise ValueError(f"{where}: given twice")
        try:
            current = defaults.value(key)
        except ValueError:
            section, _, name = key.partition(".")
            hint = f" (SI names here: {key[:-3]}, in m)" if name.endswith("_mm") else ""
            raise ValueError(
                f"{where}: not a plant parameter{hint}; expected SECTION.NAME, SECTION one of {', '.join(SECTIONS)}"
            ) from None
        if isinstance(current, bool) or not isinstance(current, float):
            kind = "a choice" if isinstance(current, str) else "an integer"
            raise ValueError(f"{where}: is {kind}; only real-valued parameters take an interval")
        bounds: list[float] = []
        if isinstance(v, yaml.SequenceNode) and len(v.value) == 2:
            try:
                bounds = [_coerce(key, 0.0, yaml.safe_load(yaml.serialize(x))) for x in v.value]
            except ValueError:
                bounds = []
        if len(bounds) != 2 or not all(math.isfinite(b) for b in bounds):
            raise ValueError(f"{where}: must be [low, high], two finite numbers (SI), got {_text(v)}")
        low, high = bounds
        if low > high:
            raise ValueError(f"{where}: low {low} is above high {high}")
        lo, hi = parameter_limits(key)
        if high < lo or low > hi:
            raise ValueError(f"{where}: [{low}, {high}] lies outside the parameter's limits [{lo}, {hi}]")
        out[key] = (low, high)
    return out


def _text(node: yaml.Node) -> str:
    """A node as it reads in the file (for messages)."""
    return yaml.serialize(node).strip().removesuffix("...").strip()
