"""The compiled engine reproduces skfuzzy's ControlSystemSimulation.compute()."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import skfuzzy.control as ctrl
from mts_core.fuzzy import compile_control_system, load_rule_base, read_fis

# scikit-fuzzy itself calls np.maximum(a, b, out) positionally (deprecated in numpy 2)
pytestmark = pytest.mark.filterwarnings("ignore:Passing more than 2 positional:DeprecationWarning")

CONFIG = Path(__file__).resolve().parents[1] / "mts_bringup" / "config"
DATA = Path(__file__).resolve().parent / "data" / "fuzzy"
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
    eng = load_rule_base(CONFIG / "fuzzy2.yaml").engine().engine
    with pytest.raises(ValueError, match="input a = nan"):
        eng.evaluate([0.1, float("nan")])
