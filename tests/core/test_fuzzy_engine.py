"""The compiled engine reproduces skfuzzy's ControlSystemSimulation.compute()."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import skfuzzy.control as ctrl
from mts_core.fuzzy import compile_control_system, evaluator, load_rule_base, read_fis

# scikit-fuzzy itself calls np.maximum(a, b, out) positionally (deprecated in numpy 2)
pytestmark = pytest.mark.filterwarnings("ignore:Passing more than 2 positional:DeprecationWarning")

from tests.graph import CORE_DATA  # noqa: E402

CONFIG = CORE_DATA  # the rule bases mts_core ships
DATA = Path(__file__).resolve().parents[1] / "data" / "fuzzy"
TOL = 1e-9


def _random_inputs(model, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo = np.array([v.lo for v in model.inputs])
    hi = np.array([v.hi for v in model.inputs])
    span = hi - lo
    return rng.uniform(lo - 0.25 * span, hi + 0.25 * span, size=(n, len(lo)))  # ~1/3 out of range


def _skfuzzy_array(cs, names, X: np.ndarray) -> np.ndarray:
    """compute() on array inputs: one pass, the same per-element defuzzification."""
    sim = ctrl.ControlSystemSimulation(cs)
    for i, n in enumerate(names):
        sim.input[n] = X[:, i].copy()
    sim.compute()
    return np.asarray(next(iter(sim.output.values())), dtype=float)


def _skfuzzy_scalar(cs, names, x) -> float | None:
    sim = ctrl.ControlSystemSimulation(cs)
    for n, v in zip(names, x, strict=True):
        sim.input[n] = float(v)
    sim.compute()
    return next(iter(sim.output.values()), None)


@pytest.mark.parametrize("name", ["fuzzy2", "fuzzy4"])
def test_engine_matches_compute_on_10000_random_inputs_including_out_of_range(name: str) -> None:
    model = load_rule_base(CONFIG / f"{name}.yaml")
    cs = model.control_system()
    eng = compile_control_system(cs, model.input_names)
    X = _random_inputs(model, 10_000, seed=1)
    ref = _skfuzzy_array(cs, model.input_names, X)
    got, nofire = eng.evaluate_many(X)
    assert not nofire.any()
    assert np.max(np.abs(got[:, 0] - ref)) <= TOL


def test_array_reference_equals_scalar_compute() -> None:
    model = load_rule_base(CONFIG / "fuzzy4.yaml")
    cs = model.control_system()
    X = _random_inputs(model, 60, seed=2)
    ref = _skfuzzy_array(cs, model.input_names, X)
    scal = [_skfuzzy_scalar(cs, model.input_names, x) for x in X]
    assert np.max(np.abs(ref - np.array(scal))) <= 1e-12


@pytest.mark.parametrize("method", ["centroid", "bisector", "mom", "som", "lom"])
def test_every_defuzzifier_matches_compute_on_a_gaussian_fis(method: str) -> None:
    # gaussmf/trapmf inputs; more than two output terms overlap only via the numpy path
    model = read_fis(DATA / "tipper.fis")
    model.outputs[0].defuzzify = method
    cs = model.control_system(points=201)
    eng = compile_control_system(cs, model.input_names)
    X = _random_inputs(model, 400, seed=3)
    ref = _skfuzzy_array(cs, model.input_names, X)
    got, _ = eng.evaluate_many(X)
    assert np.max(np.abs(got[:, 0] - ref)) <= TOL


def test_non_unimodal_and_overlapping_terms_match_compute() -> None:
    u = np.linspace(-1, 1, 157)
    x = ctrl.Antecedent(u, "x")
    y = ctrl.Antecedent(u, "y")
    z = ctrl.Consequent(np.linspace(-2, 3, 133), "z")
    import skfuzzy as fuzz

    x["lo"] = fuzz.zmf(u, -0.8, 0.2)
    x["hi"] = fuzz.smf(u, -0.2, 0.9)
    y["mid"] = fuzz.gbellmf(u, 0.4, 2.0, 0.1)
    y["edges"] = 1.0 - fuzz.gaussmf(u, 0.0, 0.3)  # non-unimodal
    z["a"] = fuzz.trimf(z.universe, [-2, -1, 1])
    z["b"] = fuzz.trapmf(z.universe, [-1.5, 0, 0.5, 2])
    z["c"] = fuzz.psigmf(z.universe, 0.0, 6.0, 2.0, -6.0)  # three terms overlap
    z["w"] = 1.0 - fuzz.gaussmf(z.universe, 0.5, 0.6)  # non-unimodal consequent
    from mts_core.fuzzy import probor

    rules = [
        ctrl.Rule(x["lo"] & y["mid"], z["a"], and_func=np.multiply),
        ctrl.Rule(x["hi"] | ~y["mid"], z["b"] % 0.7, or_func=probor),
        ctrl.Rule(~(x["lo"] & y["edges"]), z["c"]),
        ctrl.Rule(y["edges"], (z["w"] % 0.5, z["a"] % 0.3)),
    ]
    cs = ctrl.ControlSystem(rules)
    eng = compile_control_system(cs, ["x", "y"])
    rng = np.random.default_rng(4)
    diffs = []
    for xv, yv in rng.uniform(-1.4, 1.4, size=(300, 2)):
        ref = _skfuzzy_scalar(cs, ["x", "y"], (xv, yv))
        diffs.append(abs(eng.evaluate([xv, yv]).outputs[0] - ref))
    assert max(diffs) <= TOL


def test_no_rule_firing_gives_midpoint_and_flag_where_compute_gives_no_output() -> None:
    u = np.linspace(0, 10, 101)
    x = ctrl.Antecedent(u, "x")
    z = ctrl.Consequent(np.linspace(-4, 6, 101), "z")
    import skfuzzy as fuzz

    x["low"] = fuzz.trimf(u, [0, 1, 2])
    z["one"] = fuzz.trimf(z.universe, [0, 1, 2])
    cs = ctrl.ControlSystem([ctrl.Rule(x["low"], z["one"])])
    eng = compile_control_system(cs, ["x"])
    sim = ctrl.ControlSystemSimulation(cs)
    sim.input["x"] = 7.0
    sim.compute()
    assert "z" not in sim.output  # skfuzzy: lenient, the output is simply missing
    r = eng.evaluate([7.0])
    assert r.no_fire == [True]
    assert r.outputs[0] == pytest.approx(1.0, abs=0)  # midpoint of [-4, 6]
    assert eng.evaluate([1.0]).no_fire == [False]


def test_non_finite_input_is_refused_naming_the_input() -> None:
    eng = evaluator(load_rule_base(CONFIG / "fuzzy2.yaml")).engine
    with pytest.raises(ValueError, match="input a = nan"):
        eng.evaluate([0.1, float("nan")])


# ---------------------------------------------------------------------- backends (numba / python)
# The numba kernel is the default when numba imports; the generated-Python path is the
# fallback. Both must reproduce compute() to TOL.
import functools  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402

import skfuzzy as fuzz  # noqa: E402
from mts_core.fuzzy import EngineError, _kernels  # noqa: E402

needs_numba = pytest.mark.skipif(
    _kernels.numba is None, reason=f"numba does not import: {_kernels.NUMBA_ERROR}"
)


@functools.cache
def _reference(name: str):  # type: ignore[no-untyped-def]
    model = load_rule_base(CONFIG / f"{name}.yaml")
    cs = model.control_system()
    X = _random_inputs(model, 10_000, seed=5)
    return model, cs, X, _skfuzzy_array(cs, model.input_names, X)


@pytest.mark.parametrize("name", ["fuzzy2", "fuzzy4"])
def test_python_fallback_matches_compute_on_10000_random_inputs(name: str) -> None:
    model, cs, X, ref = _reference(name)
    eng = compile_control_system(cs, model.input_names, backend="python")
    assert eng.backend == "python"
    got, nofire = eng.evaluate_many(X)
    assert not nofire.any()
    assert np.max(np.abs(got[:, 0] - ref)) <= TOL


@needs_numba
@pytest.mark.parametrize("name", ["fuzzy2", "fuzzy4"])
def test_numba_backend_is_the_default_and_matches_compute_on_10000_random_inputs(name: str) -> None:
    model, cs, X, ref = _reference(name)
    eng = compile_control_system(cs, model.input_names)
    assert (eng.backend, eng.backend_reason) == ("numba", "")
    got, nofire = eng.evaluate_many(X)
    assert not nofire.any()
    assert np.max(np.abs(got[:, 0] - ref)) <= TOL


_NO_NUMBA_PROBE = """
import json, sys
sys.modules["numba"] = None  # import numba now raises ImportError
import numpy as np
from mts_core.fuzzy import evaluator, load_rule_base
model = load_rule_base(sys.argv[1])
ev = evaluator(model)
X = json.loads(sys.argv[2])
print(json.dumps({"backend": ev.engine.backend, "reason": ev.engine.backend_reason,
                  "y": [ev.engine.evaluate(x).outputs[0] for x in X]}))
"""


def test_without_numba_the_engine_falls_back_to_python_and_says_why() -> None:
    model, cs, X, ref = _reference("fuzzy2")
    env = {k: v for k, v in os.environ.items() if k != "MTS_FUZZY_BACKEND"}
    out = subprocess.run(
        [
            sys.executable,
            "-W",
            "ignore",
            "-c",
            _NO_NUMBA_PROBE,
            str(CONFIG / "fuzzy2.yaml"),
            json.dumps(X[:200].tolist()),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
        check=True,
    ).stdout
    r = json.loads(out.strip().splitlines()[-1])
    assert r["backend"] == "python"
    assert r["reason"].startswith("numba is not available (ModuleNotFoundError: import of numba halted")
    assert np.max(np.abs(np.array(r["y"]) - ref[:200])) <= TOL


def test_environment_variable_selects_the_python_backend(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MTS_FUZZY_BACKEND", "python")
    eng = evaluator(load_rule_base(CONFIG / "fuzzy2.yaml")).engine
    assert (eng.backend, eng.backend_reason) == ("python", "backend 'python' requested")


def test_unknown_backend_is_refused_naming_the_choices() -> None:
    cs = load_rule_base(CONFIG / "fuzzy2.yaml").control_system()
    with pytest.raises(EngineError, match="backend 'fast' must be one of auto, numba, python"):
        compile_control_system(cs, ["e", "a"], backend="fast")


def _two_input_system(and_func=np.fmin):  # type: ignore[no-untyped-def]
    u = np.linspace(-1, 1, 101)
    x = ctrl.Antecedent(u, "x")
    y = ctrl.Antecedent(u, "y")
    z = ctrl.Consequent(np.linspace(-1, 1, 121), "z")
    x.automf(3, names=["n", "z", "p"])
    y.automf(3, names=["n", "z", "p"])
    z.automf(3, names=["n", "z", "p"])
    rules = [
        ctrl.Rule(x["n"] & y["n"], z["n"], and_func=and_func),
        ctrl.Rule(x["z"] | y["z"], z["z"]),
        ctrl.Rule(x["p"] & ~y["n"], z["p"], and_func=and_func),
        ctrl.Rule(x["n"] & y["p"], z["z"], and_func=and_func),
        ctrl.Rule(x["p"] & y["n"], z["z"], and_func=and_func),  # every input fires a rule
    ]
    return ctrl.ControlSystem(rules)


def test_custom_and_function_runs_on_python_and_numba_backend_refuses_it() -> None:
    def my_and(a, b):  # type: ignore[no-untyped-def]
        return np.fmin(a, b)

    cs = _two_input_system(my_and)
    eng = compile_control_system(cs, ["x", "y"])
    assert eng.backend == "python"
    assert eng.backend_reason.startswith("rule 1 (")
    assert eng.backend_reason.endswith(
        "uses a custom and function test_custom_and_function_runs_on_python_and_numba_backend_refuses_it.<locals>.my_and"
    )
    X = np.random.default_rng(6).uniform(-1.3, 1.3, size=(300, 2))
    ref = _skfuzzy_array(cs, ["x", "y"], X)
    got, _ = eng.evaluate_many(X)
    assert np.max(np.abs(got[:, 0] - ref)) <= TOL
    with pytest.raises(EngineError, match="backend 'numba' unavailable: .*custom and function"):
        compile_control_system(cs, ["x", "y"], backend="numba")


@needs_numba
def test_seven_inputs_use_the_buffer_kernel_and_match_compute() -> None:
    u = np.linspace(-1, 1, 81)
    ins = [ctrl.Antecedent(u, f"x{i}") for i in range(7)]
    for a in ins:
        a["lo"] = fuzz.trapmf(u, [-1, -1, -0.4, 0.3])
        a["hi"] = fuzz.trapmf(u, [-0.3, 0.4, 1, 1])
    z = ctrl.Consequent(np.linspace(-2, 2, 141), "z")
    z["n"] = fuzz.trimf(z.universe, [-2, -1, 0.2])
    z["z"] = fuzz.gaussmf(z.universe, 0.0, 0.4)
    z["p"] = fuzz.trimf(z.universe, [-0.2, 1, 2])
    rules = [ctrl.Rule(ins[i]["lo"] & ins[(i + 1) % 7]["hi"], z[("n", "z", "p")[i % 3]]) for i in range(7)]
    rules.append(ctrl.Rule(ins[0]["hi"] | ins[6]["lo"], z["z"] % 0.6))
    cs = ctrl.ControlSystem(rules)
    names = [f"x{i}" for i in range(7)]
    eng = compile_control_system(cs, names)
    assert eng.backend == "numba"
    X = np.random.default_rng(7).uniform(-1.3, 1.3, size=(400, 7))
    ref = _skfuzzy_array(cs, names, X)
    got, _ = eng.evaluate_many(X)
    assert np.max(np.abs(got[:, 0] - ref)) <= TOL


@needs_numba
def test_two_outputs_centroid_and_mom_match_compute_on_the_numba_backend() -> None:
    u = np.linspace(-1, 1, 101)
    x = ctrl.Antecedent(u, "x")
    x.automf(3, names=["n", "z", "p"])
    z1 = ctrl.Consequent(np.linspace(-1, 1, 111), "z1")
    z2 = ctrl.Consequent(np.linspace(0, 5, 91), "z2", defuzzify_method="mom")
    z1.automf(3, names=["n", "z", "p"])
    z2.automf(3, names=["lo", "mid", "hi"])
    cs = ctrl.ControlSystem(
        [
            ctrl.Rule(x["n"], (z1["n"], z2["hi"])),
            ctrl.Rule(x["z"], (z1["z"] % 0.8, z2["mid"])),
            ctrl.Rule(x["p"], (z1["p"], z2["lo"] % 0.5)),
        ]
    )
    eng = compile_control_system(cs, ["x"])
    assert eng.backend == "numba"
    for xv in np.random.default_rng(8).uniform(-1.3, 1.3, size=120):
        sim = ctrl.ControlSystemSimulation(cs)
        sim.input["x"] = float(xv)
        sim.compute()
        r = eng.evaluate([float(xv)])
        assert r.no_fire == [False, False]
        assert r.outputs[0] == pytest.approx(sim.output["z1"], abs=TOL)
        assert r.outputs[1] == pytest.approx(sim.output["z2"], abs=TOL)


def test_integer_and_numpy_scalar_inputs_give_the_float_result() -> None:
    eng = evaluator(load_rule_base(CONFIG / "fuzzy2.yaml")).engine
    want = eng.evaluate([0.0, 0.0]).outputs[0]
    assert eng.evaluate([0, 0]).outputs[0] == want
    assert eng.evaluate(np.zeros(2, dtype=np.float32)).outputs[0] == want
    assert eng.evaluate((np.float64(0.0), np.int64(0))).outputs[0] == want


def test_non_finite_input_of_a_four_input_engine_is_refused_naming_it() -> None:
    eng = evaluator(load_rule_base(CONFIG / "fuzzy4.yaml")).engine
    with pytest.raises(ValueError, match="input ed = inf is not finite"):
        eng.evaluate([0.1, 0.0, float("inf"), 0.0])
    with pytest.raises(ValueError, match=r"expected 4 inputs \['e', 'a', 'ed', 'ad'\], got 3"):
        eng.evaluate([0.1, 0.0, 0.0])


def _synthetic_model():
    """Two inputs, two outputs (centroid, mom), prod/probor, a negation and rule weights."""
    from mts_core.fuzzy.model import Consequence, FuzzyModel, Rule, Term, Variable

    tri = [Term("n", "trimf", [-1.0, -1.0, 0.0]), Term("z", "trimf", [-1.0, 0.0, 1.0]),
           Term("p", "trimf", [0.0, 1.0, 1.0])]  # fmt: skip
    x = Variable("x", -1.0, 1.0, list(tri), points=101)
    y = Variable(
        "y", -1.0, 1.0, [Term("lo", "gaussmf", [-0.5, 0.4]), Term("hi", "gaussmf", [0.5, 0.4])], points=81
    )
    z1 = Variable("z1", -1.0, 1.0, list(tri), points=111)
    z2 = Variable("z2", 0.0, 5.0, [Term("a", "trapmf", [0.0, 0.0, 1.0, 2.5]), Term("b", "trapmf", [1.5, 3.0, 5.0, 5.0])],
                  points=91, defuzzify="mom")  # fmt: skip
    rules = [
        Rule(("and", ("term", 0, 0), ("term", 1, 0)), [Consequence(0, 0), Consequence(1, 1)]),
        Rule(("or", ("term", 0, 1), ("not", ("term", 1, 1))), [Consequence(0, 1)], weight=0.5),
        Rule(("term", 0, 2), [Consequence(0, 2), Consequence(1, 0)], weight=0.8, label="third"),
        Rule(("term", 1, 1), [Consequence(0, 2)]),
    ]
    return FuzzyModel("synthetic", [x, y], [z1, z2], rules, and_method="prod", or_method="probor")


@pytest.mark.parametrize("which", ["fuzzy2", "fuzzy4", "tipper", "synthetic"])
def test_the_model_compiles_to_the_engine_its_control_system_compiles_to(which: str) -> None:
    """evaluator() compiles straight from the model (no scikit-fuzzy ControlSystem, 0.6 s of
    a node's start); the engine is the ControlSystem's: the same generated source, the same
    kernel tables, the same outputs."""
    from mts_core.fuzzy.compile import compile_system, system_of_model

    points = None
    if which == "tipper":
        model, points = read_fis(DATA / "tipper.fis"), 77
    elif which == "synthetic":
        model = _synthetic_model()
    else:
        model = load_rule_base(CONFIG / f"{which}.yaml")
    ref = compile_control_system(model.control_system(points), model.input_names)
    got = compile_system(system_of_model(model, points))
    assert got.source == ref.source
    assert got.backend == ref.backend and np.array_equal(got._B, ref._B)
    assert (got.output_names, got.input_ranges) == (ref.output_names, ref.input_ranges)
    X = _random_inputs(model, 300, seed=3)
    a, fa = got.evaluate_many(X)
    b, fb = ref.evaluate_many(X)
    assert np.array_equal(a, b) and np.array_equal(fa, fb)


def test_a_model_scikit_fuzzy_cannot_express_is_refused_on_the_direct_path_too() -> None:
    from mts_core.fuzzy.compile import system_of_model
    from mts_core.fuzzy.model import ModelError

    model = _synthetic_model()
    model.rules[0].consequents[0].negated = True
    with pytest.raises(ModelError, match="rule 1: negated consequents"):
        system_of_model(model)
    model = _synthetic_model()
    model.imp_method = "prod"
    with pytest.raises(ModelError, match="ImpMethod min"):
        system_of_model(model)


def test_a_shared_evaluator_is_one_per_model_content_and_thread() -> None:
    import threading

    from mts_core.fuzzy import shared_evaluator

    a = shared_evaluator(load_rule_base(CONFIG / "fuzzy2.yaml"))
    assert shared_evaluator(load_rule_base(CONFIG / "fuzzy2.yaml")) is a  # re-read: equal content
    changed = load_rule_base(CONFIG / "fuzzy2.yaml")
    changed.inputs[0].gain *= 2.0
    b = shared_evaluator(changed)
    assert b is not a and b.evaluate([0.001, 0.0])[0] != a.evaluate([0.001, 0.0])[0]
    other: list[object] = []
    t = threading.Thread(
        target=lambda: other.append(shared_evaluator(load_rule_base(CONFIG / "fuzzy2.yaml")))
    )
    t.start()
    t.join()
    assert other[0] is not a  # an engine writes its buffers: never two threads on one


def _one_rule_model():
    """One output, one rule on a term that is 0 at both ends of its universe (so inputs at
    or beyond them fire nothing), gains on both sides."""
    from mts_core.fuzzy.model import Consequence, FuzzyModel, Rule, Term, Variable

    tri = [Term("n", "trimf", [-1.0, -1.0, 0.0]), Term("z", "trimf", [-1.0, 0.0, 1.0]),
           Term("p", "trimf", [0.0, 1.0, 1.0])]  # fmt: skip
    x = Variable("x", -1.0, 1.0, list(tri), points=101, gain=2.0)
    z = Variable("z", -1.0, 1.0, list(tri), points=111, gain=0.5, no_fire=0.25)
    return FuzzyModel("one rule", [x], [z], [Rule(("term", 0, 1), [Consequence(0, 1)])])


@needs_numba
@pytest.mark.parametrize("name", ["fuzzy2", "fuzzy4", "one rule"])
def test_the_straight_line_evaluate_is_the_generic_one(name: str) -> None:
    """ScaledEvaluator's generated evaluate (one centroid output on the arity kernel) gives
    the generic steps' outputs and no-fire flags, and refuses what they refuse, in the same
    words: over random inputs, far out of range, where no rule fires, and bad ones."""
    model = _one_rule_model() if name == "one rule" else load_rule_base(CONFIG / f"{name}.yaml")
    ev = evaluator(model)
    assert ev.evaluate.__qualname__ == "evaluate"  # the generated one, not the method
    X = _random_inputs(model, 3000, seed=5) * np.array([1.0 / v.gain for v in model.inputs]) * 4.0
    for x in X.tolist():
        assert ev.evaluate(x) == ev._evaluate_generic(x)
    if name == "one rule":
        assert ev.evaluate([0.9]) == ([0.125], [True]), "beyond the term's support: the no-fire value"
    good = X[0].tolist()
    for bad in ([math.nan, *good[1:]], [*good[:-1], -math.inf], [*good, 0.0]):
        with pytest.raises(ValueError) as a:
            ev.evaluate(bad)
        with pytest.raises(ValueError) as b:
            ev._evaluate_generic(bad)
        assert str(a.value) == str(b.value)
