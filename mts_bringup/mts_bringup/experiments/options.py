"""What the experiment verbs' shared options mean for a run: the plant a run simulates
(``--plant``, ``--set SECTION.NAME=VALUE``, ``--profile``: :class:`PlantInput`), the
estimator's and controller's settings (``--set estimator.*|controller.*``), the launch
arguments of a recorded run, and the limits the command line checks values against.

The command line itself (argparse, the option groups) is :mod:`mts_bringup.cli.options`'s;
it calls :func:`resolve_options` once the options are read. ``ns`` here is the verb's
options as one object with an attribute per option (an argparse Namespace from the command
line; any such object from a caller). The runs these options drive are
:mod:`mts_bringup.experiments.common`'s.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from mts_core.plant import PlantConfig

# Argument limits of the experiment verbs (SI units). They are those of the node parameters
# the values end up in: sim_plant normal_force and seed, fuzzy_controller target_speed (at most
# its max_speed 0.2 m/s), stepper_driver max_speed (0.3 m/s, open-loop sweeps).
FORCE_RANGE = (0.01, 20.0)  # N, total nip normal force of a closed-loop run
TARGET_SPEED_RANGE = (0.001, 0.2)  # m/s
SEED_RANGE = (0, 2**31 - 1)

# the options of a verb: one attribute per option (cli/ gives an argparse Namespace)
Options = Any

# the simulated plant's profiles: config/graph.yaml plant_profiles, mts_core.plant.config.PROFILES
PLANT_PROFILES = ("ideal", "testbed")


# Plant parameters each run of a verb sets itself (its conditions), with what sets them: a
# plant file's value of these is not used, and --set refuses them
RUN_CONDITIONS = {"contact.normal_force": "--force", "sheet.model": "--model"}


@dataclass(frozen=True)
class PlantInput:
    """The plant a verb's runs simulate: ``source`` (the --plant file, else the shipped
    plant.yaml) as it read at start-up (``text``), the --set values (``overrides``, dotted
    SI names, in the order given), the resulting ``config`` (validated; its profile the
    run's) and the file's ``uncertainty`` section (dotted name -> (low, high))."""

    source: Path
    text: str
    given: bool
    overrides: tuple[tuple[str, Any], ...]
    config: PlantConfig
    uncertainty: Mapping[str, tuple[float, float]]

    def record(self, out: Path) -> Path:
        """Write ``out/plant.yaml``, the plant the runs read (graph and core alike): the
        file as it was given, or, with --set, the file with those values set in it (and a
        header saying so). Returns its path."""
        from mts_core.plant.config import plant_yaml_with

        text = self.text
        if self.overrides:
            header = f"# the plant of this run: {self.source} with\n" + "".join(
                f"#   --set {k}={v}\n" for k, v in self.overrides
            )
            text = plant_yaml_with(self.text, dict(self.overrides), header)
        path = out / "plant.yaml"
        path.write_text(text, encoding="utf-8")
        return path

    def notes(self, conditions: Mapping[str, tuple[Any, str]]) -> list[str]:
        """What a --plant file sets that the runs do not use: each of ``conditions`` (dotted
        name -> (the runs' value, the option that sets it)) that the file sets to another
        value."""
        import yaml

        if not self.given:
            return []
        data = yaml.safe_load(self.text) or {}
        out = []
        for key, (value, option) in conditions.items():
            section, _, name = key.partition(".")
            given = data.get(section) or {}
            if (name in given or f"{name}_mm" in given) and self.config.value(key) != value:
                out.append(
                    f"{self.source} sets {key} = {self.config.value(key)}; the runs use {value} ({option})"
                )
        return out


def parse_plant_set(items: list[str]) -> dict[str, Any]:
    """--set SECTION.NAME=VALUE items -> dotted name -> value (YAML-typed: 0.5, true, rigid;
    a number YAML 1.1 reads as text, 1e-5, is the number);
    a later item for the same name wins. ValueError naming an item that is not NAME=VALUE."""
    import yaml

    from mts_bringup.graph.params import number_text

    out: dict[str, Any] = {}
    for item in items:
        key, eq, text = item.partition("=")
        key = key.strip()
        if not eq or not key or not text.strip():
            raise ValueError(
                f"--set {item!r}: expected SECTION.NAME=VALUE, e.g. contact.creep_coefficient=0.5"
            )
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError:
            value = text.strip()
        if isinstance(value, str):  # YAML 1.1 leaves 1e-5 as text: a number, as the plant's own values
            value = number_text(value)
        out[key] = value
    return out


def plant_input(ns: Options) -> PlantInput:
    """--plant and --set of ``ns`` (add_plant_options) checked and resolved: the file loaded
    (a bad one named with its line), the values set (a bad one named with its limit), the
    profile chosen (add_plant_options says how). ValueError with the reason."""
    from mts_core.data import data_file
    from mts_core.plant import load_plant_config, load_uncertainty

    given = ns.plant_file is not None
    if given and getattr(ns, "rig", False):
        raise ValueError("--plant is sim only: on --rig the plant is the rig")
    if any(not k.startswith(LAW_SECTIONS) for k in parse_plant_set(ns.plant_set)) and getattr(
        ns, "rig", False
    ):
        raise ValueError("--set of a plant parameter is sim only: on --rig the plant is the rig")
    source = Path(ns.plant_file).expanduser().absolute() if given else data_file("plant.yaml")
    base = load_plant_config(source)
    uncertainty = load_uncertainty(source)
    try:
        text = source.read_text(encoding="utf-8")
    except OSError as e:  # gone since it loaded
        raise ValueError(f"{source}: cannot read plant config: {e}") from None
    sets = {k: v for k, v in parse_plant_set(ns.plant_set).items() if not k.startswith(LAW_SECTIONS)}
    for key in sets:
        if key in ns.plant_conditions:
            raise ValueError(
                f"--set {key}: the runs set it themselves ({ns.plant_conditions[key]}), a plant value is not used"
            )
    try:
        config = base.with_overrides(sets)
    except ValueError as e:
        raise ValueError(f"--set: {e}") from None
    profile = getattr(ns, "profile", None) or (
        config.profile if "profile" in sets or given else ns.plant_default_profile
    )
    config = replace(config, profile=profile)
    return PlantInput(source, text, given, tuple(sets.items()), config, uncertainty)


# --set sections that are not the plant's: the estimator's and the controller's settings, by
# the names of the line_velocity_estimator's and fuzzy_controller's parameters
LAW_SECTIONS = ("estimator.", "controller.")
# controller settings each run sets itself, with what sets them
CONTROLLER_CONDITIONS = {
    "controller": "--controller",
    "target_speed": "--speed",
    "slip_map_force": "--force",
    "control_period": "the plant's sample period",
}
ESTIMATOR_CONDITIONS = {"method": "--estimator"}


def law_settings(items: list[str]) -> tuple[dict[str, Any], dict[str, Any]]:
    """The estimator's and the controller's settings among --set's items, by their node
    parameters' names, checked as those parameters check them (an unknown name lists the
    known ones; a bad value names its limit) and as the core configs do: (estimator,
    controller), name -> value. ValueError with the reason."""
    from mts_core.control import ControllerConfig
    from mts_core.control.config import NODE_SETTINGS
    from mts_core.estimation.counting import estimator_from_params, estimator_settings
    from mts_core.estimation.estimator import EstimatorConfig
    from mts_core.estimation.lut import LineTable
    from mts_core.fields import described
    from mts_core.lines import FIRST_LINE, LINE_THICKNESS, N_LINES, NOMINAL_PITCH

    sets = parse_plant_set(items)
    out: dict[str, dict[str, Any]] = {"estimator": {}, "controller": {}}
    known = {
        "estimator": estimator_settings(),
        "controller": {
            d.name: d
            for d in described(ControllerConfig, NODE_SETTINGS)
            if d.name not in CONTROLLER_CONDITIONS
        },
    }
    for key, value in sets.items():
        section, _, name = key.partition(".")
        if section not in out:
            continue
        conditions = CONTROLLER_CONDITIONS if section == "controller" else ESTIMATOR_CONDITIONS
        if name in conditions:
            raise ValueError(f"--set {key}: the runs set it themselves ({conditions[name]})")
        d = known[section].get(name)
        if d is None:
            raise ValueError(
                f"--set {key}: unknown {section} setting (known: {', '.join(sorted(known[section]))})"
            )
        try:
            out[section][name] = d.check(value)
        except ValueError as e:
            raise ValueError(f"--set {section}.{e}") from None
    table = LineTable.uniform(N_LINES, NOMINAL_PITCH, FIRST_LINE, LINE_THICKNESS)
    try:  # the model's own limits (one setting against another)
        estimator_from_params(EstimatorConfig(table=table), "kalman", out["estimator"])
        reason = ControllerConfig(**out["controller"]).check()
    except ValueError as e:
        reason = str(e)
    if reason is not None:
        raise ValueError(f"--set: {reason}")
    return out["estimator"], out["controller"]


def law_overrides(ns: Options) -> dict[str, dict[str, Any]]:
    """The node parameters a graph run of ``ns`` sets from --set estimator.* / controller.*."""
    out: dict[str, dict[str, Any]] = {}
    if ns.estimator_params:
        out["line_velocity_estimator"] = dict(ns.estimator_params)
    if ns.controller_params:
        out["fuzzy_controller"] = dict(ns.controller_params)
    return out


def record_settings(ns: Options, out: Path) -> Path | None:
    """Write ``out/settings.yaml``, the estimator and controller settings --set gave the
    runs (beside plant.yaml: every input of a run in its directory), and, per estimator method
    whose runs take controller defaults of their own (mts_core.control.config.ESTIMATOR_DEFAULTS),
    the controller settings those runs use: the defaults under --set; None when there is
    neither."""
    from mts_core.control.config import estimator_defaults

    used = {
        m: {**estimator_defaults(m), **ns.controller_params}
        for m in sorted(run_methods(ns))
        if estimator_defaults(m)
    }
    if not (ns.estimator_params or ns.controller_params or used):
        return None
    import yaml

    path = out / "settings.yaml"
    doc: dict[str, Any] = {"estimator": dict(ns.estimator_params), "controller": dict(ns.controller_params)}
    head = "# --set estimator.* / controller.* of this run (node parameter names)\n"
    if used:
        doc["controller_by_estimator"] = used
        head += "# controller_by_estimator: the controller settings the runs on that estimate use (its defaults, --set over them)\n"
    path.write_text(head + yaml.safe_dump(doc, sort_keys=True), encoding="utf-8")
    return path


def run_methods(ns: Options) -> set[str]:
    """The sheet-state methods the runs of ``ns`` use: --estimators, else --estimator, else
    the profile's own."""
    from mts_core.experiment import PROFILE_ESTIMATOR

    return set(
        getattr(ns, "estimators", None) or [getattr(ns, "estimator", "") or PROFILE_ESTIMATOR[ns.profile]]
    )


def resolve_options(ns: Options, prog: str, laws: bool = True, controller: bool = True) -> list[str]:
    """The plant, estimator and controller options of ``ns`` resolved in place: ``ns.plant``
    (plant_input), ``ns.profile`` (its profile), ``ns.estimator_params`` and
    ``ns.controller_params`` (law_settings); returns the notes on settings no run reads
    (law_notes). ``laws`` False: the verb (``prog``) runs no estimator or controller of its
    own settings, and a --set of one is refused rather than ignored; ``controller`` False:
    the same for the controller's alone. ValueError with the reason."""
    ns.plant = plant_input(ns)
    ns.estimator_params, ns.controller_params = law_settings(ns.plant_set)
    refused = LAW_SECTIONS if not laws else ("controller.",) if not controller else ()
    given = sorted(k for k in parse_plant_set(ns.plant_set) if refused and k.startswith(refused))
    if given:
        raise ValueError(f"--set {given[0]}: {prog} runs its own {given[0].partition('.')[0]} settings")
    ns.profile = ns.plant.config.profile
    return law_notes(ns)


def law_notes(ns: Options) -> list[str]:
    """The --set estimator settings no method the runs use reads (the fused method's settings
    with none fused; the counting window with neither counting nor fused on the counted lines):
    said, not refused, as a verb may run several methods."""
    from mts_core.estimation.counting import COUNTING_PARAMS, FUSED_FIELDS

    methods = run_methods(ns)
    slow = ns.estimator_params.get("slow_channel", "counting")
    counted = "counting" in methods or ("fused" in methods and slow == "counting")
    out = []
    for name in ns.estimator_params:
        if name in FUSED_FIELDS and "fused" not in methods:
            out.append(
                f"--set estimator.{name} is the fused method's; the runs use {', '.join(sorted(methods))}"
            )
        elif name in COUNTING_PARAMS and not counted:
            out.append(
                f"--set estimator.{name} is the counting method's; the runs use {', '.join(sorted(methods))}"
            )
    return out


def print_plant_notes(verb: str, ns: Options) -> None:
    """Say which of the --plant file's values the runs of ``ns`` (add_run_arguments' or a
    sweep's --model) replace by their own conditions (PlantInput.notes)."""
    conditions: dict[str, tuple[Any, str]] = {}
    if getattr(ns, "force", None) is not None:
        conditions["contact.normal_force"] = (ns.force, "--force")
    if getattr(ns, "model", None) is not None:
        conditions["sheet.model"] = (ns.model, "--model")
    for note in ns.plant.notes(conditions):
        print(f"mts {verb}: note: {note}")


def run_arguments(ns: Options, controller: str, plant_file: Path | None, **sim_only: str) -> dict[str, str]:
    """The launch arguments of one recorded closed-loop run of ``controller``, from the options
    of add_run_arguments, add_plant_options and --rig: the target speed and the estimator
    (when given) always; in simulation
    also the plant's file (``plant_file``, PlantInput.record's), normal force, sheet model,
    seed and profile, then ``sim_only``. On the rig the operator sets the force and the sheet
    is real paper: the graph has none of them to set."""
    args = {"controller": controller, "target_speed": str(ns.speed)}
    if getattr(ns, "estimator", ""):
        args["estimator"] = ns.estimator
    if not ns.rig:
        args.update(
            normal_force=str(ns.force),
            sheet_model=ns.model,
            seed=str(ns.seed),
            profile=ns.profile,
            plant_file=str(plant_file) if plant_file is not None else "",
            **sim_only,
        )
    return args
