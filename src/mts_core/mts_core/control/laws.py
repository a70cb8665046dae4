"""The control laws behind :class:`mts_core.control.Controller`, one class each.

A law turns the sheet error into a trim proposal (:meth:`Law.propose`); the controller clips
it, saturates the command and decides whether the proposal may grow (anti-windup), then
hands it back (:meth:`Law.accept`) so the law keeps what it learned. The laws:

* :class:`OpenLoop`: no trim (the sheet runs slow by the slip);
* :class:`PI`: trim = kp*e + ki*integral(e);
* :class:`Fuzzy`: the rule base gives a trim rate (m/s^2), integrated (fuzzy PI in velocity
  form); fuzzy2 reads (e, sheet acceleration), fuzzy4 adds the driven roller's error and
  acceleration;
* :class:`SlipMapLaw`: feedforward from a slip map, trim = ki_map * integral(e).

Each law class carries its name and the settings class it reads (``config``: one per law,
:class:`PIConfig`, :class:`FuzzyConfig`, :class:`SlipMapConfig`; the controller's flat
configuration is made of them, :class:`mts_core.control.config.ControllerConfig`, and hands
each law its own); :data:`LAWS` registers them by name (:data:`CONTROLLERS`, the names in
order). This module reads no controller configuration.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from mts_core.control.slipmap import SlipMap
from mts_core.fields import setting
from mts_core.fuzzy import ScaledEvaluator, load_rule_base, shared_evaluator


# --- each law's settings (the fuzzy_controller node's parameters of the same names) ---------
@dataclass
class PIConfig:
    """pi's gains."""

    kp: float = setting(0.5, "pi: proportional gain", "(m/s)/(m/s)", 0.0, 100.0)
    ki: float = setting(10.0, "pi: integral gain", "1/s", 0.0, 1000.0)


@dataclass
class FuzzyConfig:
    """The fuzzy laws' rule bases and inference."""

    rule_base_dir: str = setting("", "directory of the rule-base files ('' = mts_core's data directory)")
    fuzzy2_file: str = setting(
        "fuzzy2.yaml", "fuzzy2 rule base (project YAML or MATLAB .fis) in rule_base_dir"
    )
    fuzzy4_file: str = setting(
        "fuzzy4.yaml", "fuzzy4 rule base (project YAML or MATLAB .fis) in rule_base_dir"
    )
    semantics: str = setting("skfuzzy", "fuzzy inference semantics", choices=("skfuzzy", "matlab"))


@dataclass
class SlipMapConfig:
    """The slip map: the slipmap law's feed-forward (and every law's, ``slip_feedforward``)."""

    slip_map_file: str = setting(
        "", "slipmap: the slip map CSV (normal_force_n, roller_speed_mps, sheet_speed_mps, as mts sweep "
        "writes it); '' = the shipped test-bed map (mts_core's data directory)",
    )  # fmt: skip
    # the slip map's own force input (the position adjuster's setting, which the rig's operator
    # makes and the load cells read): not the plant's normal force, which only the plant owns
    slip_map_force: float = setting(
        0.7, "the normal force the slip map is read at (slipmap law, slip_feedforward): the position "
        "adjuster's setting", "N", 0.0, 100.0,
    )  # fmt: skip
    ki_map: float = setting(2.0, "slipmap: integral gain on the sheet-speed error", "1/s", 0.0, 1000.0)


def slip_map_files(cfg: SlipMapConfig) -> list[Path]:
    """The slip map ``cfg`` names (slip_map_file, else the shipped one: a rule-base directory
    of tuned rule bases holds no slip map)."""
    from mts_core.data import data_file

    return [Path(cfg.slip_map_file) if cfg.slip_map_file else data_file("slip_map.csv")]


@dataclass(slots=True)
class Proposal:
    """What a law asks for this step."""

    trim: float  # m/s, before the trim limit
    grow: float  # sign of the requested change (anti-windup); 0 = none
    input_names: list[str] = field(default_factory=list)
    inputs: list[float] = field(default_factory=list)
    no_rule_fired: bool = False
    integral: float = 0.0  # PI: the integrator's candidate value


@dataclass
class LawState:
    """The learned state a law reads and writes (the controller owns it, across law changes)."""

    trim: float = 0.0  # m/s
    integral: float = 0.0  # m/s, PI's integrator


@dataclass(slots=True)
class LawInputs:
    """What a law may read at one step (SI)."""

    e: float  # m/s, target - sheet velocity
    accel: float  # m/s^2, sheet acceleration
    driven_error: float  # m/s, target - driven-roller surface speed (0 without rollers)
    driven_accel: float  # m/s^2, the driven roller's filtered acceleration
    dt: float  # s, since the last step
    # the law's action is multiplied by this: the plant's loop gain where its gains were tuned
    # over the local one (gain_schedule), 1 = as tuned
    gain: float = 1.0


class Law:
    """One control law (see the module docstring). A subclass names itself (``name``, the
    ``controller`` value that selects it) and is built by :meth:`from_config`."""

    name: ClassVar[str]
    holds_trim: ClassVar[bool] = True  # False: the trim is dropped while the input is stale
    needs_rollers: ClassVar[bool] = False  # True: stale without fresh roller speeds
    config: ClassVar[type | None] = None  # the settings class the law reads (None: none)

    def __init__(self, cfg: Any = None) -> None:
        self.cfg = cfg  # an instance of ``config``

    @classmethod
    def from_config(cls, cfg: Any, rule_base_dir: Path) -> Law:
        """The law for its settings ``cfg`` (a ``config``), its files (``rule_base_dir``: the
        rule bases' directory) loaded; ValueError naming the file and the problem."""
        return cls(cfg)

    @classmethod
    def input_files(cls, cfg: Any, rule_base_dir: Path) -> list[Path]:
        """The files :meth:`from_config` reads for ``cfg``: a result computed with the law is
        valid while none of them changed (mts_core.experiment.Experiment.key hashes them)."""
        return []

    def feedforward(self, target: float) -> float:
        """m/s, the roller speed before the trim."""
        return target

    def propose(self, state: LawState, x: LawInputs) -> Proposal:
        raise NotImplementedError

    def accept(self, state: LawState, p: Proposal, trim: float, clipped: bool, trim_limit: float) -> None:
        """Keep what the step learned: ``trim`` is the proposal within the trim limit
        (``trim_limit``, m/s, the controller's bound); ``clipped`` says the saturation clips
        the command in the direction it would grow."""
        if not clipped:
            state.trim = trim


class OpenLoop(Law):
    name = "open_loop"
    holds_trim = False

    def propose(self, state: LawState, x: LawInputs) -> Proposal:
        return Proposal(0.0, 0.0, ["error", "sheet_acceleration"], [x.e, x.accel])

    def accept(self, state: LawState, p: Proposal, trim: float, clipped: bool, trim_limit: float) -> None:
        if not clipped:
            state.trim = 0.0


class PI(Law):
    name = "pi"
    config = PIConfig

    def propose(self, state: LawState, x: LawInputs) -> Proposal:
        integral = state.integral + x.gain * self.cfg.ki * x.e * x.dt
        return Proposal(x.gain * self.cfg.kp * x.e + integral, x.e, ["error"], [x.e], integral=integral)

    def accept(self, state: LawState, p: Proposal, trim: float, clipped: bool, trim_limit: float) -> None:
        if not clipped:
            state.integral = max(-trim_limit, min(trim_limit, p.integral))
        state.trim = trim  # the proportional part follows the error, clipped or not


class Fuzzy(Law):
    """A fuzzy rule base's trim rate, integrated: :class:`Fuzzy2` reads (e, sheet
    acceleration), :class:`Fuzzy4` adds the driven roller's error and acceleration."""

    n_inputs: ClassVar[int]
    config = FuzzyConfig

    def __init__(self, rule_base: Path, semantics: str) -> None:
        super().__init__()
        model = load_rule_base(rule_base)
        if len(model.inputs) != self.n_inputs or len(model.outputs) != 1:
            raise ValueError(
                f"{rule_base}: {self.name} needs {self.n_inputs} inputs and 1 output, "
                f"got {model.input_names} -> {model.output_names}"
            )
        self.evaluator: ScaledEvaluator = shared_evaluator(model, semantics)
        self.input_names = model.input_names

    def values(self, x: LawInputs) -> list[float]:
        """The rule base's inputs, in its order."""
        raise NotImplementedError

    def propose(self, state: LawState, x: LawInputs) -> Proposal:
        v = self.values(x)
        out, nf = self.evaluator.evaluate(v)
        rate = x.gain * out[0]
        return Proposal(state.trim + x.dt * rate, rate, list(self.input_names), v, no_rule_fired=bool(nf[0]))


class Fuzzy2(Fuzzy):
    name = "fuzzy2"
    n_inputs = 2

    @classmethod
    def from_config(cls, cfg: Any, rule_base_dir: Path) -> Law:
        return cls(cls.input_files(cfg, rule_base_dir)[0], cfg.semantics)

    @classmethod
    def input_files(cls, cfg: Any, rule_base_dir: Path) -> list[Path]:
        return [rule_base_dir / cfg.fuzzy2_file]

    def values(self, x: LawInputs) -> list[float]:
        return [x.e, x.accel]


class Fuzzy4(Fuzzy):
    name = "fuzzy4"
    n_inputs = 4
    needs_rollers = True

    @classmethod
    def from_config(cls, cfg: Any, rule_base_dir: Path) -> Law:
        return cls(cls.input_files(cfg, rule_base_dir)[0], cfg.semantics)

    @classmethod
    def input_files(cls, cfg: Any, rule_base_dir: Path) -> list[Path]:
        return [rule_base_dir / cfg.fuzzy4_file]

    def values(self, x: LawInputs) -> list[float]:
        return [x.e, x.accel, x.driven_error, x.driven_accel]


class SlipMapLaw(Law):
    name = "slipmap"
    config = SlipMapConfig

    def __init__(self, slip_map: SlipMap, cfg: SlipMapConfig) -> None:
        super().__init__(cfg)
        self.slip_map = slip_map

    @classmethod
    def from_config(cls, cfg: Any, rule_base_dir: Path) -> Law:
        return cls(SlipMap.load(cls.input_files(cfg, rule_base_dir)[0]), cfg)

    @classmethod
    def input_files(cls, cfg: Any, rule_base_dir: Path) -> list[Path]:
        return slip_map_files(cfg)

    def feedforward(self, target: float) -> float:
        return self.slip_map.roller_speed(self.cfg.slip_map_force, target)

    def propose(self, state: LawState, x: LawInputs) -> Proposal:
        return Proposal(state.trim + x.gain * self.cfg.ki_map * x.e * x.dt, x.e, ["error"], [x.e])


# the laws by name, in the order the CLI and the docs list them: the one registry (every list
# of law names elsewhere is derived from it; tests/bringup/test_registries.py checks)
LAWS: dict[str, type[Law]] = {law.name: law for law in (OpenLoop, PI, Fuzzy2, Fuzzy4, SlipMapLaw)}
CONTROLLERS: tuple[str, ...] = tuple(LAWS)
FUZZY_LAWS: tuple[str, ...] = tuple(n for n, law in LAWS.items() if issubclass(law, Fuzzy))
