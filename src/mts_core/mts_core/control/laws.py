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

Each law class carries its name; :data:`LAWS` registers them by name (:data:`CONTROLLERS`,
the names in order) and :func:`make_law` builds the one a configuration names with the law's
``from_config``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar

from mts_core.control.slipmap import SlipMap
from mts_core.fuzzy import ScaledEvaluator, evaluator, load_rule_base

if TYPE_CHECKING:  # annotations only: config imports CONTROLLERS from here
    from mts_core.control.config import ControllerConfig


@dataclass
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


@dataclass
class LawInputs:
    """What a law may read at one step (SI)."""

    e: float  # m/s, target - sheet velocity
    accel: float  # m/s^2, sheet acceleration
    driven_error: float  # m/s, target - driven-roller surface speed (0 without rollers)
    driven_accel: float  # m/s^2, the driven roller's filtered acceleration
    dt: float  # s, since the last step


class Law:
    """One control law (see the module docstring). A subclass names itself (``name``, the
    ``controller`` value that selects it) and is built by :meth:`from_config`."""

    name: ClassVar[str]
    holds_trim: ClassVar[bool] = True  # False: the trim is dropped while the input is stale
    needs_rollers: ClassVar[bool] = False  # True: stale without fresh roller speeds

    @classmethod
    def from_config(cls, cfg: ControllerConfig, rule_base_dir: Path) -> Law:
        """The law for ``cfg``, its files (``rule_base_dir``: the rule bases' directory)
        loaded; ValueError naming the file and the problem."""
        return cls()

    @classmethod
    def input_files(cls, cfg: ControllerConfig, rule_base_dir: Path) -> list[Path]:
        """The files :meth:`from_config` reads for ``cfg``: a result computed with the law is
        valid while none of them changed (mts_core.experiment.Experiment.key hashes them)."""
        return slip_map_files(cfg, rule_base_dir) if cfg.slip_feedforward else []

    def feedforward(self, cfg: ControllerConfig, target: float) -> float:
        """m/s, the roller speed before the trim."""
        return target

    def propose(self, cfg: ControllerConfig, state: LawState, x: LawInputs) -> Proposal:
        raise NotImplementedError

    def accept(self, cfg: ControllerConfig, state: LawState, p: Proposal, trim: float, clipped: bool) -> None:
        """Keep what the step learned: ``trim`` is the proposal within the trim limit;
        ``clipped`` says the saturation clips the command in the direction it would grow."""
        if not clipped:
            state.trim = trim


class OpenLoop(Law):
    name = "open_loop"
    holds_trim = False

    def propose(self, cfg: ControllerConfig, state: LawState, x: LawInputs) -> Proposal:
        return Proposal(0.0, 0.0, ["error", "sheet_acceleration"], [x.e, x.accel])

    def accept(self, cfg: ControllerConfig, state: LawState, p: Proposal, trim: float, clipped: bool) -> None:
        if not clipped:
            state.trim = 0.0


class PI(Law):
    name = "pi"

    def propose(self, cfg: ControllerConfig, state: LawState, x: LawInputs) -> Proposal:
        integral = state.integral + cfg.ki * x.e * x.dt
        return Proposal(cfg.kp * x.e + integral, x.e, ["error"], [x.e], integral=integral)

    def accept(self, cfg: ControllerConfig, state: LawState, p: Proposal, trim: float, clipped: bool) -> None:
        if not clipped:
            state.integral = max(-cfg.trim_limit, min(cfg.trim_limit, p.integral))
        state.trim = trim  # the proportional part follows the error, clipped or not


class Fuzzy(Law):
    """A fuzzy rule base's trim rate, integrated: :class:`Fuzzy2` reads (e, sheet
    acceleration), :class:`Fuzzy4` adds the driven roller's error and acceleration."""

    n_inputs: ClassVar[int]

    def __init__(self, rule_base: Path, semantics: str) -> None:
        model = load_rule_base(rule_base)
        if len(model.inputs) != self.n_inputs or len(model.outputs) != 1:
            raise ValueError(
                f"{rule_base}: {self.name} needs {self.n_inputs} inputs and 1 output, "
                f"got {model.input_names} -> {model.output_names}"
            )
        self.evaluator: ScaledEvaluator = evaluator(model, semantics)
        self.input_names = model.input_names

    def values(self, x: LawInputs) -> list[float]:
        """The rule base's inputs, in its order."""
        raise NotImplementedError

    def propose(self, cfg: ControllerConfig, state: LawState, x: LawInputs) -> Proposal:
        v = self.values(x)
        out, nf = self.evaluator.evaluate(v)
        rate = out[0]
        return Proposal(state.trim + x.dt * rate, rate, list(self.input_names), v, no_rule_fired=bool(nf[0]))


class Fuzzy2(Fuzzy):
    name = "fuzzy2"
    n_inputs = 2

    @classmethod
    def from_config(cls, cfg: ControllerConfig, rule_base_dir: Path) -> Law:
        return cls(cls.input_files(cfg, rule_base_dir)[0], cfg.semantics)

    @classmethod
    def input_files(cls, cfg: ControllerConfig, rule_base_dir: Path) -> list[Path]:
        return [rule_base_dir / cfg.fuzzy2_file, *super().input_files(cfg, rule_base_dir)]

    def values(self, x: LawInputs) -> list[float]:
        return [x.e, x.accel]


class Fuzzy4(Fuzzy):
    name = "fuzzy4"
    n_inputs = 4
    needs_rollers = True

    @classmethod
    def from_config(cls, cfg: ControllerConfig, rule_base_dir: Path) -> Law:
        return cls(cls.input_files(cfg, rule_base_dir)[0], cfg.semantics)

    @classmethod
    def input_files(cls, cfg: ControllerConfig, rule_base_dir: Path) -> list[Path]:
        return [rule_base_dir / cfg.fuzzy4_file, *super().input_files(cfg, rule_base_dir)]

    def values(self, x: LawInputs) -> list[float]:
        return [x.e, x.accel, x.driven_error, x.driven_accel]


def slip_map_files(cfg: ControllerConfig, rule_base_dir: Path) -> list[Path]:
    """The slip map ``cfg`` names (slip_map_file, else the shipped one in rule_base_dir)."""
    return [Path(cfg.slip_map_file) if cfg.slip_map_file else rule_base_dir / "slip_map.csv"]


class SlipMapLaw(Law):
    name = "slipmap"

    def __init__(self, slip_map: SlipMap) -> None:
        self.slip_map = slip_map

    @classmethod
    def from_config(cls, cfg: ControllerConfig, rule_base_dir: Path) -> Law:
        return cls(SlipMap.load(cls.input_files(cfg, rule_base_dir)[0]))

    @classmethod
    def input_files(cls, cfg: ControllerConfig, rule_base_dir: Path) -> list[Path]:
        return slip_map_files(cfg, rule_base_dir)

    def feedforward(self, cfg: ControllerConfig, target: float) -> float:
        return self.slip_map.roller_speed(cfg.slip_map_force, target)

    def propose(self, cfg: ControllerConfig, state: LawState, x: LawInputs) -> Proposal:
        return Proposal(state.trim + cfg.ki_map * x.e * x.dt, x.e, ["error"], [x.e])


# the laws by name, in the order the CLI and the docs list them: the one registry (every list
# of law names elsewhere is derived from it; tests/bringup/test_registries.py checks)
LAWS: dict[str, type[Law]] = {law.name: law for law in (OpenLoop, PI, Fuzzy2, Fuzzy4, SlipMapLaw)}
CONTROLLERS: tuple[str, ...] = tuple(LAWS)
FUZZY_LAWS: tuple[str, ...] = tuple(n for n, law in LAWS.items() if issubclass(law, Fuzzy))


def make_law(cfg: ControllerConfig, rule_base_dir: Path) -> Law:
    """The law ``cfg.controller`` names, its rule base or slip map loaded (ValueError naming
    the file and the problem)."""
    law = LAWS.get(cfg.controller)
    if law is None:
        raise ValueError(f"controller {cfg.controller!r} is unknown")
    return law.from_config(cfg, rule_base_dir)
