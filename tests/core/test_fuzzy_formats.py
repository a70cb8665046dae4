"""Rule-base files: project YAML and MATLAB .fis, MATLAB evalfis semantics, error messages."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mts_core.fuzzy import RuleBaseError, evaluator, load_rule_base, read_fis
from mts_core.fuzzy.fis import FisError, parse_fis
from mts_core.fuzzy.membership import matlab_to_skfuzzy, sample_matlab, sample_skfuzzy

from tests.graph import CORE_DATA

# scikit-fuzzy itself calls np.maximum(a, b, out) positionally (deprecated in numpy 2)
pytestmark = pytest.mark.filterwarnings("ignore:Passing more than 2 positional:DeprecationWarning")

WS = Path(__file__).resolve().parents[2]
DATA = WS / "tests" / "data" / "fuzzy"
TIPPER = (DATA / "tipper.fis").read_text()


# MATLAB's published evalfis outputs for its tipper example (inputs [service food]):
#  https://www.mathworks.com/help/fuzzy/mamfis.evalfis.html : evalfis(fis,[2 1]) = 7.0169 and
#  evalfis(fis,[2 1; 4 5; 7 8]) = [7.0169; 14.4585; 20.3414]; older documentation (quoted in
#  MATLAB Answers 343909): evalfis([1 2],fis) = 5.5586. Four decimals published -> 5e-5.
@pytest.mark.parametrize(
    ("x", "published"), [([2, 1], 7.0169), ([4, 5], 14.4585), ([7, 8], 20.3414), ([1, 2], 5.5586)]
)
def test_matlab_semantics_reproduce_published_evalfis_outputs(x: list[float], published: float) -> None:
    ev = evaluator(read_fis(DATA / "tipper.fis"), "matlab")
    y, nf = ev.evaluate(x)
    assert nf == [False]
    assert y[0] == pytest.approx(published, abs=5e-5)


def test_matlab_no_rule_fired_gives_range_midpoint_and_flag() -> None:
    text = (
        TIPPER.replace("MF1='poor':'gaussmf',[1.5 0]", "MF1='poor':'trimf',[0 1 2]")
        .replace("MF2='good':'gaussmf',[1.5 5]", "MF2='good':'trimf',[4 5 6]")
        .replace("MF3='excellent':'gaussmf',[1.5 10]", "MF3='excellent':'trimf',[8 9 10]")
    )
    ev = evaluator(parse_fis(text, "gappy.fis"), "matlab")
    y, nf = ev.evaluate([3.0, 5.0])  # service 3 and food 5 fire nothing
    assert nf == [True] and y == [15.0]


def test_matlab_parameter_orders_are_converted_for_skfuzzy() -> None:
    u = np.linspace(-3, 7, 301)
    for kind, mparams in [
        ("gaussmf", [1.2, 2.0]),
        ("gauss2mf", [0.5, 1.0, 1.5, 3.0]),
        ("sigmf", [2.0, 1.0]),
        ("dsigmf", [5.0, -1.0, 5.0, 3.0]),
        ("psigmf", [2.0, 0.0, -3.0, 4.0]),
        ("gbellmf", [2.0, 3.0, 1.0]),
        ("trapmf", [-1, 0, 2, 4]),
        ("pimf", [-2, 0, 2, 5]),
        ("zmf", [0, 3]),
        ("smf", [-1, 2]),
        ("trimf", [-1, 1, 4]),
    ]:
        ours = sample_matlab(kind, mparams, u)
        theirs = sample_skfuzzy(kind, matlab_to_skfuzzy(kind, mparams), u)
        assert np.max(np.abs(ours - theirs)) <= 1e-12, kind


def test_fis_under_skfuzzy_semantics_uses_linspace_universes() -> None:
    cs = read_fis(DATA / "tipper.fis").control_system(points=77)
    for v in list(cs.antecedents) + list(cs.consequents):
        assert v.universe.size == 77
        assert v.universe[0] in (0.0,) and v.universe[-1] in (10.0, 30.0)


def test_fis_errors_name_file_and_line() -> None:
    bad = TIPPER.replace("MF2='delicious':'trapmf',[7 9 10 10]", "MF2='delicious':'foomf',[7 9]")
    with pytest.raises(FisError, match=r"bad\.fis:29: membership function type 'foomf'"):
        parse_fis(bad, "bad.fis")
    with pytest.raises(FisError, match=r"bad\.fis:42: rule needs 2 antecedent"):
        parse_fis(TIPPER.replace("3 2, 3 (1) : 2", "3, 3 (1) : 2"), "bad.fis")
    with pytest.raises(FisError, match=r"takes 3 parameters, got 2"):
        parse_fis(TIPPER.replace("[0 5 10]", "[0 5]"), "bad.fis")


def test_yaml_errors_name_file_and_line(tmp_path: Path) -> None:
    src = (CORE_DATA / "fuzzy2.yaml").read_text()
    p = tmp_path / "r.yaml"
    p.write_text(src.replace('then: "trim_rate[PB]"', 'then: "trim_rate[HUGE]"'))
    line = next(i for i, s in enumerate(p.read_text().splitlines(), 1) if "HUGE" in s)
    with pytest.raises(RuleBaseError, match=rf"r\.yaml:{line}: trim_rate has no term 'HUGE'"):
        load_rule_base(p)
    p.write_text(src.replace("[trimf, [-0.6, -0.3, 0.0]]", "[trimf, [-0.6, -0.3]]"))
    line = next(i for i, s in enumerate(p.read_text().splitlines(), 1) if "[-0.6, -0.3]]" in s)
    with pytest.raises(RuleBaseError, match=rf"r\.yaml:{line}: e\[NS\]: trimf takes 3 parameters"):
        load_rule_base(p)


def test_paper_rule_bases_have_7_and_12_rules_and_explicit_gains() -> None:
    f2 = load_rule_base(CORE_DATA / "fuzzy2.yaml")
    f4 = load_rule_base(CORE_DATA / "fuzzy4.yaml")
    assert (len(f2.inputs), len(f2.rules)) == (2, 7)
    assert (len(f4.inputs), len(f4.rules)) == (4, 12)
    assert f2.inputs[0].gain == 200.0 and f2.outputs[0].gain == 0.05
    # gains: a 1 mm/s error is 0.2 normalised; the trim rate comes out in m/s^2
    y, _ = evaluator(f2).evaluate([0.001, 0.0])
    assert 0.0 < y[0] < 0.05


def test_rule_bases_give_zero_trim_rate_at_zero_error() -> None:
    for name in ("fuzzy2", "fuzzy4"):
        m = load_rule_base(CORE_DATA / f"{name}.yaml")
        y, _ = evaluator(m).evaluate([0.0] * len(m.inputs))
        assert abs(y[0]) <= 1e-12


def test_cli_eval_prints_one_column_per_output(tmp_path: Path) -> None:
    csv = tmp_path / "in.csv"
    csv.write_text("food,service\n1,2\n8,7\n")
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "mts_bringup",
            "fuzzy",
            "eval",
            str(DATA / "tipper.fis"),
            "--csv",
            str(csv),
            "--semantics",
            "matlab",
        ],
        capture_output=True,
        text=True,
        cwd=WS,
        check=True,
    ).stdout.splitlines()
    assert out[0] == "tip"
    assert float(out[1]) == pytest.approx(7.0169, abs=5e-5)
    assert float(out[2]) == pytest.approx(20.3414, abs=5e-5)
