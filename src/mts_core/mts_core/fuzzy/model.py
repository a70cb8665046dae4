"""One in-memory model of a Mamdani system, whatever it was read from (project YAML or .fis).

Membership parameters are held in scikit-fuzzy's order (see :mod:`.membership`). Scaling
gains are explicit: an input's normalised value is ``gain * physical``; an output's physical
value is ``gain * normalised``. A .fis has gains of 1.

From the model:

* :meth:`FuzzyModel.control_system` builds the ``skfuzzy.control.ControlSystem``;
* :func:`mts_core.fuzzy.evaluators.evaluator` compiles the same system straight from the
  model (``semantics="skfuzzy"``, :func:`mts_core.fuzzy.compile.system_of_model`: the engine
  the ControlSystem compiles to, without building it) or builds the MATLAB ``evalfis``
  evaluator (``semantics="matlab"``), wrapped with the gains.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from .membership import check_params, sample_skfuzzy

FloatArray = npt.NDArray[np.float64]

# antecedent tree: ("term", var, term) | ("not", node) | ("and"|"or", a, b)
Node = tuple[str, int, int] | tuple[str, Any] | tuple[str, Any, Any]


class ModelError(ValueError):
    """The rule base is inconsistent; the message names the file/line or item."""


@dataclass
class Term:
    name: str
    kind: str
    params: list[float]  # scikit-fuzzy order


@dataclass
class Variable:
    name: str
    lo: float
    hi: float
    terms: list[Term]
    points: int | None = None  # None: chosen by the caller (e.g. --points for a .fis)
    gain: float = 1.0
    unit: str = ""
    description: str = ""
    defuzzify: str = "centroid"  # outputs only
    no_fire: float | None = None  # outputs only; None = midpoint of the range

    def term_index(self, name: str) -> int:
        for i, t in enumerate(self.terms):
            if t.name == name:
                return i
        raise ModelError(f"{self.name} has no term {name!r} (terms: {', '.join(t.name for t in self.terms)})")

    def universe(self, points: int | None = None) -> FloatArray:
        n = points if points is not None else self.points
        if n is None or n < 2:
            raise ModelError(f"{self.name}: universe needs at least 2 points, got {n}")
        if n > MAX_POINTS:
            raise ModelError(f"{self.name}: universe of {n} points is above the limit {MAX_POINTS}")
        return np.linspace(self.lo, self.hi, int(n))


# Largest universe (points per variable): every rule's output set is sampled on it each step,
# so 1e9 points would need tens of GB; 100001 is 1e-5 of the range, far finer than needed.
MAX_POINTS = 100_001


def check_weight(w: float) -> str | None:
    """Reason a rule weight is refused (MATLAB's range: 0..1), or None."""
    if not (math.isfinite(w) and 0.0 <= w <= 1.0):
        return f"rule weight must be in [0, 1], got {w}"
    return None


@dataclass
class Consequence:
    output: int
    term: int
    negated: bool = False


@dataclass
class Rule:
    antecedent: Node
    consequents: list[Consequence]
    weight: float = 1.0
    label: str = ""


@dataclass
class FuzzyModel:
    name: str
    inputs: list[Variable]
    outputs: list[Variable]
    rules: list[Rule]
    and_method: str = "min"  # min | prod
    or_method: str = "max"  # max | probor
    imp_method: str = "min"  # min | prod (MATLAB semantics only; skfuzzy clips)
    agg_method: str = "max"  # max | sum | probor (MATLAB semantics only)
    source: str = ""
    description: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def input_names(self) -> list[str]:
        return [v.name for v in self.inputs]

    @property
    def output_names(self) -> list[str]:
        return [v.name for v in self.outputs]

    def validate(self) -> None:
        if self.and_method not in ("min", "prod"):
            raise ModelError(f"{self.source}: AND method {self.and_method!r} must be min or prod")
        if self.or_method not in ("max", "probor"):
            raise ModelError(f"{self.source}: OR method {self.or_method!r} must be max or probor")
        for v in self.inputs + self.outputs:
            if not (math.isfinite(v.lo) and math.isfinite(v.hi) and v.lo < v.hi):
                raise ModelError(f"{self.source}: {v.name} range [{v.lo}, {v.hi}] must have lo < hi")
            if not v.terms:
                raise ModelError(f"{self.source}: {v.name} has no terms")
            for t in v.terms:
                check_params(t.kind, t.params, f"{self.source}: {v.name}[{t.name}]: ")
        if not self.rules:
            raise ModelError(f"{self.source}: no rules")

    # ------------------------------------------------------------------ scikit-fuzzy
    def check_skfuzzy(self) -> None:
        """ModelError unless scikit-fuzzy's semantics can express the model: min implication,
        max aggregation, no negated consequent."""
        if self.imp_method != "min" or self.agg_method != "max":
            raise ModelError(
                f"{self.source}: scikit-fuzzy semantics needs ImpMethod min and AggMethod max "
                f"(got {self.imp_method}, {self.agg_method}); use --semantics matlab"
            )
        for i, r in enumerate(self.rules):
            if any(q.negated for q in r.consequents):
                raise ModelError(
                    f"{self.source}: rule {i + 1}: negated consequents exist only in MATLAB semantics"
                )

    def control_system(self, points: int | None = None) -> Any:
        """The equivalent ``skfuzzy.control.ControlSystem`` (normalised units).

        ``points`` overrides every variable's universe size (every universe is then
        ``numpy.linspace(lo, hi, points)``).
        """
        import skfuzzy.control as ctrl

        from .engine import probor

        self.check_skfuzzy()
        ants = []
        for v in self.inputs:
            a = ctrl.Antecedent(v.universe(points), v.name)
            for t in v.terms:
                a[t.name] = sample_skfuzzy(t.kind, t.params, a.universe)
            ants.append(a)
        cons = []
        for v in self.outputs:
            c = ctrl.Consequent(v.universe(points), v.name, defuzzify_method=v.defuzzify)
            for t in v.terms:
                c[t.name] = sample_skfuzzy(t.kind, t.params, c.universe)
            cons.append(c)
        and_f = np.fmin if self.and_method == "min" else np.multiply
        or_f = np.fmax if self.or_method == "max" else probor

        def build(node: Any) -> Any:
            if node[0] == "term":
                a = ants[node[1]]
                return a[self.inputs[node[1]].terms[node[2]].name]
            if node[0] == "not":
                return ~build(node[1])
            if node[0] == "and":
                return build(node[1]) & build(node[2])
            return build(node[1]) | build(node[2])

        rules = []
        for i, r in enumerate(self.rules):
            out = []
            for q in r.consequents:
                term = cons[q.output][self.outputs[q.output].terms[q.term].name]
                out.append(term % float(r.weight) if r.weight != 1.0 else term)
            rules.append(
                ctrl.Rule(
                    build(r.antecedent),
                    out if len(out) > 1 else out[0],
                    label=r.label or f"rule{i + 1}",
                    and_func=and_f,
                    or_func=or_f,
                )
            )
        return ctrl.ControlSystem(rules)
