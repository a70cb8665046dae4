"""Bad input: every malformed configuration file is refused with a clear error that
names the file and the line of the defect.

Covered loaders: the graph and ROS parameter files (mts_bringup.graph), plant.yaml
(mts_core.plant.config), the line look-up table CSV and the profile-machine export
(mts_core.estimation.lut), the load-cell calibration (mts_core.devices.load_cell), project
YAML rule bases and MATLAB .fis files (mts_core.fuzzy). Each case is one file with one defect
at a known line; the message must contain ``<path>:<line>`` and say what is wrong.
The last tests start real nodes with a bad file: the process exits at start-up, status 2,
with the same file:line message.
"""

from __future__ import annotations

import subprocess
import textwrap
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from mts_bringup.graph import load_graph
from mts_bringup.graph.model import GraphError
from mts_bringup.graph.params import read_params_file
from mts_core.devices.load_cell import CalibrationFileError, load_calibration
from mts_core.estimation.lut import LutError, load_lut, load_profile_csv
from mts_core.fuzzy import load_rule_base, read_fis
from mts_core.fuzzy.model import ModelError
from mts_core.plant.config import load_plant_config

from tests.graph import CORE_DATA  # noqa: E402

CONFIG = CORE_DATA  # the rule bases mts_core ships


def plant(p: Path) -> Any:
    return load_plant_config(p)


def lut(p: Path) -> Any:
    return load_lut(p)


def graph(p: Path) -> Any:
    return load_graph("sim", path=p)


# (id, loader, error type, file name, text, line of the defect, what the message must say)
Case = tuple[str, Callable[[Path], Any], type[Exception], str, str, int, str]

GOOD_LUT = "line_index,position_m,trailing_m\n0,0.009,0.0093\n1,0.0096,0.0099\n2,0.0102,0.0105\n"
CAL = """\
cells:
  left:
    offset: 12000.0
    scale: 0.000135
  right:
    offset: -8000.0
    scale: 0.000135
"""
FIS = (Path(__file__).resolve().parents[1] / "data" / "fuzzy" / "tipper.fis").read_text()
FIS_LINES = FIS.splitlines()


def fis_with(old: str, new: str) -> tuple[str, int]:
    """tipper.fis with the first line starting ``old`` replaced by ``new``; (text, its line)."""
    i = next(k for k, line in enumerate(FIS_LINES) if line.startswith(old))
    lines = list(FIS_LINES)
    lines[i] = new
    return "\n".join(lines) + "\n", i + 1


RULES = (CONFIG / "fuzzy2.yaml").read_text()
RULES_LINES = RULES.splitlines()


def rules_with(old: str, new: str) -> tuple[str, int]:
    i = next(k for k, line in enumerate(RULES_LINES) if old in line)
    lines = list(RULES_LINES)
    lines[i] = lines[i].replace(old, new)
    return "\n".join(lines) + "\n", i + 1


CASES: list[Case] = [
    # --- graph and parameter files -------------------------------------------------------
    ("graph-syntax", graph, GraphError, "graph.yaml",
     "namespace: rig\nprofiles:\n  sim: [a, b\nnodes: {}\n", 4, "malformed YAML"),
    ("graph-unknown-node", graph, GraphError, "graph.yaml",
     "namespace: rig\narguments: {}\nbackends: {sim: {}}\nprofiles:\n  sim: [ghost]\nnodes: {}\n", 4,
     "profile sim names node 'ghost'"),
    ("params-syntax", read_params_file, GraphError, "params.yaml",
     "fuzzy_controller:\n  ros__parameters:\n    kp: [1, 2\n", 4, "malformed YAML"),
    ("params-no-ros-parameters", read_params_file, GraphError, "params.yaml",
     "sim_plant:\n  ros__parameters: {normal_force: 0.3}\nfuzzy_controller:\n  kp: 1.0\n", 3,
     "no ros__parameters"),
    # --- plant.yaml ------------------------------------------------------------------------
    ("plant-syntax", plant, ValueError, "plant.yaml",
     "contact:\n  normal_force: 0.7\n   mu_kinetic: 0.44\n", 3, "YAML error"),
    ("plant-unknown-section", plant, ValueError, "plant.yaml",
     "contact:\n  normal_force: 0.7\nmotorr:\n  microsteps: 16\n", 3, "unknown section 'motorr'"),
    ("plant-unknown-key", plant, ValueError, "plant.yaml",
     "motor:\n  microsteps: 16\n  microstep: 8\n", 3, "unknown parameter motor.microstep"),
    ("plant-negative-force", plant, ValueError, "plant.yaml",
     "# a comment\ncontact:\n  normal_force: -0.7\n", 3, "below its limit"),
    ("plant-wrong-type", plant, ValueError, "plant.yaml",
     "motor:\n  microsteps: sixteen\n", 2, "must be an integer"),
    # --- line look-up table ----------------------------------------------------------------
    ("lut-header", lut, LutError, "lut.csv", "# table\nindex,pos\n0,0.009\n", 2, "expected header"),
    ("lut-not-a-number", lut, LutError, "lut.csv", GOOD_LUT.replace("0.0096,", "0.0O96,"), 3,
     "position_m '0.0O96' is not a number"),
    ("lut-nan", lut, LutError, "lut.csv", GOOD_LUT.replace("0.0102,", "nan,"), 4, "must be finite"),
    ("lut-not-increasing", lut, LutError, "lut.csv", GOOD_LUT.replace("0.0102,0.0105", "0.0095,0.0098"), 4,
     "does not increase"),
    ("lut-columns", lut, LutError, "lut.csv", GOOD_LUT.replace("1,0.0096,0.0099", "1,0.0096"), 3,
     "expected 3 columns"),
    ("lut-index-sequence", lut, LutError, "lut.csv", GOOD_LUT.replace("\n2,", "\n5,"), 4,
     "out of sequence"),
    ("profile-unit", load_profile_csv, LutError, "profile.csv",
     "Program;x\nUnit;inch\nFeature;Element;X;Y;Z\n", 2, "Unit must be one of"),
    ("profile-decimal-comma", load_profile_csv, LutError, "profile.csv",
     "Unit;mm\nFeature;Element;X;Y;Z\nLeadingEdge;Line;0.0;105;0\nL001.E1;Point;9,02;35;0\n", 4,
     "is not a number"),
    ("profile-duplicate", load_profile_csv, LutError, "profile.csv",
     "Unit;mm\nFeature;Element;X;Y;Z\nLeadingEdge;Line;0.0;105;0\nL001.E1;Point;9.0;35;0\n"
     "L001.E1;Point;9.3;35;0\n", 5, "measured twice"),
    # --- load-cell calibration -------------------------------------------------------------
    ("cal-syntax", load_calibration, CalibrationFileError, "cal.yaml",
     CAL.replace("  right:", "  right"), 6, "not valid YAML"),
    ("cal-zero-scale", load_calibration, CalibrationFileError, "cal.yaml",
     CAL.replace("scale: 0.000135\n  right", "scale: 0.0\n  right"), 4, "scale must be non-zero"),
    ("cal-text-offset", load_calibration, CalibrationFileError, "cal.yaml",
     CAL.replace("-8000.0", "minus eight"), 6, "must be a number"),
    ("cal-unknown-key", load_calibration, CalibrationFileError, "cal.yaml",
     CAL.replace("    offset: -8000.0", "    ofset: -8000.0"), 6, "unknown key 'ofset'"),
    ("cal-missing-cell", load_calibration, CalibrationFileError, "cal.yaml",
     "cells:\n  left:\n    offset: 1.0\n    scale: 0.1\n", 2, "no calibration for cell(s) right"),
    # --- MATLAB .fis -----------------------------------------------------------------------
    ("fis-mf-type", read_fis, ModelError, "tipper.fis",
     *fis_with("MF2='good'", "MF2='good':'gaussianmf',[1.5 5]"), "membership function type 'gaussianmf'"),
    ("fis-mf-arity", read_fis, ModelError, "tipper.fis",
     *fis_with("MF1='cheap'", "MF1='cheap':'trimf',[0 5]"), "trimf takes 3 parameters"),
    ("fis-range", read_fis, ModelError, "tipper.fis",
     *fis_with("Range=[0 30]", "Range=[30 0]"), "Range must be [lo hi] with lo < hi"),
    ("fis-rule", read_fis, ModelError, "tipper.fis",
     *fis_with("1 1, 1 (1) : 2", "1 1, 1 (1) : 3"), "connection 1 or 2"),
    ("fis-rule-index", read_fis, ModelError, "tipper.fis",
     *fis_with("1 1, 1 (1) : 2", "4 1, 1 (1) : 2"), "input 1 has 3 MFs, rule uses 4"),
    ("fis-num-mfs", read_fis, ModelError, "tipper.fis",
     *fis_with("NumMFs=2", "NumMFs=two"), "NumMFs"),
    ("fis-and-method", read_fis, ModelError, "tipper.fis",
     *fis_with("AndMethod=", "AndMethod='average'"), "average"),
    ("fis-negative-weight", read_fis, ModelError, "tipper.fis",
     *fis_with("1 1, 1 (1) : 2", "1 1, 1 (-0.5) : 2"), "rule weight must be in [0, 1], got -0.5"),
    ("fis-num-rules", read_fis, ModelError, "tipper.fis",
     *fis_with("NumRules=3", "NumRules=5"), "NumRules=5 but the file has 3"),
    ("fis-duplicate-term", read_fis, ModelError, "tipper.fis",
     *fis_with("MF2='delicious'", "MF2='rancid':'trapmf',[7 9 10 10]"), "two membership functions named 'rancid'"),
    ("fis-unsorted-mf", read_fis, ModelError, "tipper.fis",
     *fis_with("MF2='average'", "MF2='average':'trimf',[20 15 10]"), "non-decreasing order"),
    # --- project YAML rule bases -----------------------------------------------------------
    ("rules-syntax", load_rule_base, ModelError, "fuzzy2.yaml",
     *rules_with("description: sheet velocity error", "description: sheet: velocity error"), "not valid YAML"),
    ("rules-gain-type", load_rule_base, ModelError, "fuzzy2.yaml",
     *rules_with("gain: 1.0 ", "gain: strong "), "'gain' has the wrong type"),
    ("rules-mf-arity", load_rule_base, ModelError, "fuzzy2.yaml",
     *rules_with("Z: [trimf, [-0.3, 0.0, 0.3]]", "Z: [trimf, [-0.3, 0.3]]"), "trimf takes 3 parameters"),
    ("rules-unknown-term", load_rule_base, ModelError, "fuzzy2.yaml",
     *rules_with('"e[NS]"', '"e[NM]"'), "no term 'NM'"),
    ("rules-unknown-input", load_rule_base, ModelError, "fuzzy2.yaml",
     *rules_with('"e[PB]"', '"v[PB]"'), "'v' is not an input"),
    ("rules-gain", load_rule_base, ModelError, "fuzzy2.yaml",
     *rules_with("gain: 200.0", "gain: -200.0"), "gain must be > 0"),
    ("rules-weight-type", load_rule_base, ModelError, "fuzzy2.yaml",
     *rules_with('then: "trim_rate[PB]"}', 'then: "trim_rate[PB]", weight: heavy}'), "weight"),
    ("rules-no-fire-type", load_rule_base, ModelError, "fuzzy2.yaml",
     *rules_with("no_fire: 0.0", "no_fire: hold"), "no_fire"),
    ("rules-and-method", load_rule_base, ModelError, "fuzzy2.yaml",
     *rules_with("and: min", "and: average"), "average"),
    ("rules-universe-size", load_rule_base, ModelError, "fuzzy2.yaml",
     *rules_with("universe: [-1.0, 1.0, 201]", "universe: [-1.0, 1.0, 1000000000]"), "above the limit 100001"),
    ("rules-unsorted-mf", load_rule_base, ModelError, "fuzzy2.yaml",
     *rules_with("Z: [trimf, [-0.3, 0.0, 0.3]]", "Z: [trimf, [0.3, 0.0, -0.3]]"), "non-decreasing order"),
    ("rules-negative-weight", load_rule_base, ModelError, "fuzzy2.yaml",
     *rules_with('then: "trim_rate[PB]"}', 'then: "trim_rate[PB]", weight: -1}'), "rule weight must be in [0, 1]"),
    ("rules-duplicate-term", load_rule_base, ModelError, "fuzzy2.yaml",
     *rules_with("Z: [trimf, [-0.3, 0.0, 0.3]]", "NS: [trimf, [-0.3, 0.0, 0.3]]"), "duplicate key 'NS'"),
]  # fmt: skip


@pytest.mark.parametrize(("loader", "error", "fname", "text", "line", "says"),
                         [c[1:] for c in CASES], ids=[c[0] for c in CASES])  # fmt: skip
def test_malformed_file_is_refused_naming_the_file_and_the_line(
    tmp_path: Path,
    loader: Callable[[Path], Any],
    error: type[Exception],
    fname: str,
    text: str,
    line: int,
    says: str,
) -> None:
    path = tmp_path / fname
    path.write_text(text, encoding="utf-8")
    with pytest.raises(error) as info:
        loader(path)
    msg = str(info.value)
    assert f"{path}:{line}:" in msg, f"message does not name {path}:{line}: {msg!r}"
    assert says in msg, f"message does not say {says!r}: {msg!r}"


def test_missing_files_are_named() -> None:
    missing = Path("/nonexistent/mts/file")
    for loader, error in ((load_lut, LutError), (load_calibration, CalibrationFileError),
                          (read_fis, ModelError), (load_rule_base, ModelError),
                          (plant, ValueError), (graph, GraphError)):  # fmt: skip
        with pytest.raises(error, match="/nonexistent/mts/file"):
            loader(missing)


# --- the same at node start-up (real processes) ----------------------------------------------
def run_node(exe: str, params: dict[str, Any], timeout: float = 30.0) -> subprocess.CompletedProcess[bytes]:
    import sys

    from tests.graph import node_executable, ros_args

    cmd = [sys.executable, str(node_executable("mts_nodes", exe)), *ros_args(params)]
    return subprocess.run(cmd, capture_output=True, timeout=timeout)


@pytest.mark.graph
@pytest.mark.parametrize(
    ("exe", "param", "fname", "text", "line"),
    [
        ("line_velocity_estimator", "lut_file", "lut.csv", GOOD_LUT.replace("0.0096,", "0.0O96,"), 3),
        ("load_cell_reader", "calibration_file", "cal.yaml", CAL.replace("-8000.0", "minus eight"), 6),
    ],
    ids=["estimator-lut", "load-cell-calibration"],
)
def test_a_node_given_a_malformed_file_exits_at_start_up_naming_file_and_line(
    tmp_path: Path, exe: str, param: str, fname: str, text: str, line: int
) -> None:
    path = tmp_path / fname
    path.write_text(text, encoding="utf-8")
    res = run_node(exe, {param: str(path)})
    out = (res.stdout + res.stderr).decode("utf-8", "replace")
    assert res.returncode == 2, out
    assert f"{path}:{line}:" in out, out


@pytest.mark.graph
def test_fuzzy_controller_given_a_malformed_rule_base_exits_naming_file_and_line(tmp_path: Path) -> None:
    text, line = rules_with("Z: [trimf, [-0.3, 0.0, 0.3]]", "Z: [trimf, [-0.3, 0.3]]")
    (tmp_path / "fuzzy2.yaml").write_text(text, encoding="utf-8")
    res = run_node("fuzzy_controller", {"controller": "fuzzy2", "rule_base_dir": str(tmp_path)})
    out = (res.stdout + res.stderr).decode("utf-8", "replace")
    assert res.returncode == 2, out
    assert f"{tmp_path / 'fuzzy2.yaml'}:{line}:" in out, out


@pytest.mark.graph
def test_mts_launch_given_a_malformed_params_file_exits_naming_file_and_line(tmp_path: Path) -> None:
    bad = tmp_path / "params.yaml"
    bad.write_text(textwrap.dedent("""\
        fuzzy_controller:
          ros__parameters:
            kp: [1, 2
        """), encoding="utf-8")  # fmt: skip
    mts = Path(__file__).resolve().parents[2] / "mts"
    res = subprocess.run([str(mts), "launch", "sim", "--params-file", str(bad), "--dry-run"],
                         capture_output=True, timeout=60)  # fmt: skip
    out = (res.stdout + res.stderr).decode("utf-8", "replace")
    assert res.returncode == 2, out
    assert f"{bad}:4:" in out, out


@pytest.mark.parametrize(
    ("argument", "says"),
    [
        ("target_speed:=abc", "launch argument target_speed='abc': a finite number"),
        ("seed:=1.5", "launch argument seed='1.5': an integer"),
        ("lockstep:=maybe", "launch argument lockstep='maybe': true or false"),
    ],
)
def test_mts_launch_refuses_a_launch_argument_of_the_wrong_type_before_starting_anything(
    argument: str, says: str
) -> None:
    """A launch argument is checked against its default's type (a node declared as double
    once refused target_speed:=abc only after the launch was up, and was respawned forever)."""
    mts = Path(__file__).resolve().parents[2] / "mts"
    res = subprocess.run([str(mts), "launch", "sim", argument], capture_output=True, timeout=60)
    out = (res.stdout + res.stderr).decode("utf-8", "replace")
    assert res.returncode == 2 and says in out and "started" not in out, out


@pytest.mark.graph
def test_a_node_that_refuses_its_parameters_ends_the_launch_with_exit_2_not_a_respawn_loop() -> None:
    mts = Path(__file__).resolve().parents[2] / "mts"
    # each value inside its declared range (a value outside one is refused before anything
    # starts, tests/bringup/test_launch_cli.py), the two together refused by the controller
    res = subprocess.run([str(mts), "launch", "sim", "-p", "fuzzy_controller.min_speed:=0.5", "--duration", "60"],
                         capture_output=True, timeout=90)  # fmt: skip
    out = (res.stdout + res.stderr).decode("utf-8", "replace")
    assert res.returncode == 2, out
    assert "fuzzy_controller exited with 2 at start-up" in out and "min_speed < max_speed" in out, out
    assert "restarted fuzzy_controller" not in out, out
    # the motor was stopped first, as at every end of a launch
    assert "stopping: motor first" in out
