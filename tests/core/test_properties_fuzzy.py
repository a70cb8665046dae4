"""Property-based: the fuzzy engine (both semantics) and the control law built on it
never raise on finite input, and always answer finite values inside the output universe.

* The shipped rule bases (fuzzy2, fuzzy4) and a MATLAB .fis, at any finite input, however
  large: output finite and within [gain * lo, gain * hi] of the output variable.
* Random valid Mamdani systems (trimf / trapmf / gaussmf terms, AND/OR/NOT antecedents,
  weights, every defuzzifier): the same, for skfuzzy and MATLAB semantics.
* A non-finite input is refused with ValueError naming the input (never a silent number).
* mts_core.control.Controller.step: any sample, NaN/inf included, time going backwards:
  no exception, command finite within [min_speed, max_speed] and within the rate limit.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from mts_core.control import Controller, ControllerConfig, RollerSample, SheetSample
from mts_core.fuzzy import evaluator, load_rule_base, read_fis
from mts_core.fuzzy.model import Consequence, FuzzyModel, Rule, Term, Variable

from tests.graph import CORE_DATA  # noqa: E402

CONFIG = CORE_DATA  # the rule bases mts_core ships
TIPPER = Path(__file__).resolve().parents[1] / "data" / "fuzzy" / "tipper.fis"

EXAMPLES = int(os.environ.get("MTS_HYPOTHESIS_EXAMPLES", "60"))
SETTINGS = settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=EXAMPLES <= 100,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)

ANY_FINITE = st.floats(allow_nan=False, allow_infinity=False, width=64)
NEAR = st.floats(min_value=-3.0, max_value=3.0, allow_nan=False)
NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])


def _load(name: str):
    return read_fis(TIPPER) if name == "tipper.fis" else load_rule_base(CONFIG / name)


SHIPPED = {}
for _name in ("fuzzy2.yaml", "fuzzy4.yaml", "tipper.fis"):
    for _sem in ("skfuzzy", "matlab"):
        _m = _load(_name)
        SHIPPED[(_name, _sem)] = (_m, evaluator(_m, _sem, points=101 if _name == "tipper.fis" else None))


def output_limits(model: FuzzyModel) -> list[tuple[float, float]]:
    lims = []
    for v in model.outputs:
        a, b = v.gain * v.lo, v.gain * v.hi
        lims.append((min(a, b), max(a, b)))
    return lims


def assert_in_universe(
    model: FuzzyModel, outs: list[float], flags: list[bool], semantics: str = "matlab"
) -> None:
    """Finite and inside the output universe. For scikit-fuzzy semantics the hull also holds
    0: compute() divides the centroid moment by max(area, eps), so an aggregate of area below
    2.2e-16 (a rule firing at ~1e-17) moves the output towards 0; the engine reproduces that
    (test_skfuzzy_semantics_shrink_a_sub_eps_activation_towards_zero_as_compute_does)."""
    assert len(outs) == len(model.outputs) and len(flags) == len(model.outputs)
    for y, (lo, hi), v in zip(outs, output_limits(model), model.outputs, strict=True):
        assert math.isfinite(y), f"{v.name} = {y} is not finite"
        if semantics == "skfuzzy":
            lo, hi = min(lo, 0.0), max(hi, 0.0)
        tol = 1e-9 * max(1.0, abs(lo), abs(hi))
        assert lo - tol <= y <= hi + tol, f"{v.name} = {y} outside [{lo}, {hi}]"


@pytest.mark.parametrize("key", sorted(SHIPPED), ids=lambda k: f"{k[0]}-{k[1]}")
def test_shipped_rule_bases_answer_inside_the_output_universe_for_any_finite_input(key) -> None:
    model, ev = SHIPPED[key]
    n = len(model.inputs)

    @given(st.lists(st.one_of(ANY_FINITE, NEAR), min_size=n, max_size=n))
    @SETTINGS
    def prop(x: list[float]) -> None:
        outs, flags = ev.evaluate(x)
        assert_in_universe(model, outs, flags, key[1])

    prop()


@pytest.mark.parametrize("key", sorted(SHIPPED), ids=lambda k: f"{k[0]}-{k[1]}")
def test_a_non_finite_input_is_refused_naming_the_input(key) -> None:
    model, ev = SHIPPED[key]
    n = len(model.inputs)

    @given(st.lists(NEAR, min_size=n, max_size=n), st.integers(0, n - 1), NON_FINITE)
    @SETTINGS
    def prop(x: list[float], i: int, bad: float) -> None:
        x = list(x)
        x[i] = bad
        name = model.input_names[i]
        with pytest.raises(ValueError, match=rf"input {name} = (nan|inf|-inf) is not finite"):
            ev.evaluate(x)

    prop()


# --- random valid systems ------------------------------------------------------------
@st.composite
def term(draw: st.DrawFn, lo: float, hi: float, k: int) -> Term:
    span = hi - lo
    kind = draw(st.sampled_from(["trimf", "trapmf", "gaussmf"]))
    pts = sorted(draw(st.lists(st.floats(lo, hi), min_size=4, max_size=4)))
    if kind == "trimf":
        a, b, c = pts[0], pts[1], pts[3]
        assume(a < c)
        return Term(f"t{k}", kind, [a, b, c])
    if kind == "trapmf":
        assume(pts[0] < pts[3])
        return Term(f"t{k}", kind, pts)
    sigma = draw(st.floats(0.02 * span, span))
    return Term(f"t{k}", kind, [pts[1], sigma])  # scikit-fuzzy order: mean, sigma


@st.composite
def variable(draw: st.DrawFn, name: str, output: bool) -> Variable:
    lo = draw(st.floats(-100.0, 100.0))
    hi = lo + draw(st.floats(0.1, 100.0))
    terms = [draw(term(lo, hi, k)) for k in range(draw(st.integers(2, 4)))]
    v = Variable(name, lo, hi, terms, points=draw(st.integers(11, 61)), gain=draw(st.floats(0.01, 100.0)))
    if output:
        v.defuzzify = draw(st.sampled_from(["centroid", "bisector", "mom", "som", "lom"]))
        v.gain = draw(st.sampled_from([1.0, 0.05, -2.0]))
    return v


@st.composite
def antecedent(draw: st.DrawFn, inputs: list[Variable], depth: int = 0):
    if depth >= 2 or draw(st.booleans()):
        i = draw(st.integers(0, len(inputs) - 1))
        node = ("term", i, draw(st.integers(0, len(inputs[i].terms) - 1)))
        return ("not", node) if draw(st.integers(0, 4)) == 0 else node
    op = draw(st.sampled_from(["and", "or"]))
    return (op, draw(antecedent(inputs, depth + 1)), draw(antecedent(inputs, depth + 1)))


@st.composite
def system(draw: st.DrawFn, semantics: str) -> FuzzyModel:
    inputs = [draw(variable(f"x{i}", False)) for i in range(draw(st.integers(1, 3)))]
    out = draw(variable("y", True))
    rules = []
    for r in range(draw(st.integers(len(inputs), 6))):
        ante = draw(antecedent(inputs))
        if r < len(inputs):  # every input is named by some rule (scikit-fuzzy needs that)
            ante = ("and", ("term", r, draw(st.integers(0, len(inputs[r].terms) - 1))), ante)
        rules.append(
            Rule(
                ante,
                [Consequence(0, draw(st.integers(0, len(out.terms) - 1)))],
                weight=draw(st.sampled_from([1.0, 0.5, 0.1])),
                label=f"r{r}",
            )
        )
    m = FuzzyModel("random", inputs, [out], rules, source="<hypothesis>")
    m.and_method = draw(st.sampled_from(["min", "prod"]))
    m.or_method = draw(st.sampled_from(["max", "probor"]))
    if semantics == "matlab":
        m.imp_method = draw(st.sampled_from(["min", "prod"]))
        m.agg_method = draw(st.sampled_from(["max", "sum", "probor"]))
    return m


@pytest.mark.parametrize("semantics", ["skfuzzy", "matlab"])
def test_random_systems_answer_inside_the_output_universe(semantics: str) -> None:
    @given(system(semantics), st.data())
    @SETTINGS
    def prop(model: FuzzyModel, data: st.DataObject) -> None:
        ev = evaluator(model, semantics)
        for _ in range(5):
            x = data.draw(
                st.lists(
                    st.one_of(ANY_FINITE, st.floats(-200.0, 200.0)),
                    min_size=len(model.inputs),
                    max_size=len(model.inputs),
                )  # fmt: skip
            )
            outs, flags = ev.evaluate(x)
            assert_in_universe(model, outs, flags, semantics)

    prop()


def test_skfuzzy_semantics_shrink_a_sub_eps_activation_towards_zero_as_compute_does() -> None:
    """Found by the random-system property: a rule firing at 2.6e-18 (a gaussian tail) over an
    output universe [1, 2]. MATLAB semantics give the centroid 1.5; scikit-fuzzy's compute()
    gives 0.0174 (moment / max(area, eps)), and the compiled engine reproduces compute()."""
    import skfuzzy.control as ctrl

    x = Variable("x", 0.0, 9.0, [Term("far", "gaussmf", [9.0, 1.0])], points=11)
    y = Variable("y", 1.0, 2.0, [Term("t", "gaussmf", [1.0, 1.0])], points=11)
    m = FuzzyModel("tiny", [x], [y], [Rule(("term", 0, 0), [Consequence(0, 0)])], source="<t>")
    sim = ctrl.ControlSystemSimulation(m.control_system())
    sim.input["x"] = 0.0
    sim.compute()
    assert evaluator(m, "skfuzzy").evaluate([0.0])[0][0] == pytest.approx(sim.output["y"], abs=1e-12)
    assert sim.output["y"] < 1.0  # outside the universe: scikit-fuzzy's own behaviour
    assert evaluator(m, "matlab").evaluate([0.0])[0][0] == pytest.approx(1.5, abs=1e-9)


# --- the control law ---------------------------------------------------------------------
CONTROLLERS = {k: Controller(ControllerConfig(controller=k, rule_base_dir=str(CONFIG))) for k in
               ("fuzzy2", "fuzzy4", "pi", "open_loop")}  # fmt: skip
ANY = st.one_of(ANY_FINITE, NEAR, NON_FINITE, st.floats(-0.2, 0.2))


@st.composite
def samples(draw: st.DrawFn) -> list[tuple[float, SheetSample | None, RollerSample | None]]:
    t = 0.0
    out = []
    for _ in range(draw(st.integers(1, 60))):
        dt = draw(st.sampled_from([0.002, 0.002, 0.002, 0.0, -0.01, 0.5, math.nan, 1e9]))
        t = t + dt
        ts = t - draw(st.sampled_from([0.0, 0.0, 0.01, 0.2, math.nan]))
        sheet = (
            None
            if draw(st.integers(0, 9)) == 0
            else SheetSample(ts, draw(ANY), draw(ANY), draw(st.booleans()))
        )
        rollers = None if draw(st.integers(0, 9)) == 0 else RollerSample(ts, draw(ANY), draw(ANY))
        out.append((t, sheet, rollers))
    return out


@pytest.mark.parametrize("kind", sorted(CONTROLLERS))
def test_controller_step_never_raises_and_commands_stay_within_limits(kind: str) -> None:
    ctl = CONTROLLERS[kind]
    cfg = ctl.config

    @given(samples())
    @SETTINGS
    def prop(seq) -> None:
        ctl.reset()
        last: float | None = None
        last_t: float | None = None
        for t, sheet, rollers in seq:
            cmd, state = ctl.step(t, sheet, rollers)
            assert math.isfinite(cmd), f"command {cmd}"
            assert cfg.min_speed <= cmd <= cfg.max_speed
            assert state.command == cmd
            for k in ("trim", "error", "sheet_acceleration", "feedforward"):
                assert math.isfinite(getattr(state, k)), f"{k} = {getattr(state, k)}"
            if last is not None and math.isfinite(t) and last_t is not None and t >= last_t:
                dt = cfg.control_period if t == last_t else min(t - last_t, 10 * cfg.control_period)
                assert abs(cmd - last) <= cfg.max_rate * dt + 1e-12
            if math.isfinite(t) and (last_t is None or t >= last_t):
                last_t = t
            last = cmd

    prop()
