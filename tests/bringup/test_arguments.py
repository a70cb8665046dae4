"""Bad arguments are refused before anything starts: the reason on stderr, exit 2, no
traceback, no hang (experiment verbs and node processes)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.graph import SAMPLE_BAGS, node_executable, ros_args

WS = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("argv,reason", [
    (["demo", "--force", "-1"], "force (N) = -1 is outside [0.01, 20.0]"),
    (["demo", "--force", "nan"], "force (N) must be finite, got nan"),
    (["demo", "--speed", "10"], "speed (m/s) = 10 is outside [0.001, 0.2]"),
    (["demo", "--speed", "-0.06"], "speed (m/s) = -0.06 is outside"),
    (["demo", "--seed", "-1"], "seed = -1 is outside [0, 2147483647]"),
    (["demo", "--seed", "1.5"], "seed must be an integer, got '1.5'"),
    (["step", "--force", "inf"], "force (N) must be finite, got inf"),
    (["step", "--compare", "pi,fuzzy9"], "--compare: unknown controller 'fuzzy9'"),
    (["sweep", "--forces", "abc"], "forces (N) must be a number, got 'abc'"),
    (["sweep", "--forces", ","], "forces (N) is empty"),
    (["sweep", "--speeds", "0.06,0.5"], "speeds (m/s) = 0.5 is outside [0.001, 0.3]"),
    (["sweep", "--period", "0"], "period (s) = 0 is outside"),
    (["step", "--estimator", "median"], "--estimator: invalid choice: 'median'"),
    (["step", "--set", "estimator.count_widow=0.1"], "--set estimator.count_widow: unknown estimator setting (known: "),
    (["robust", "--set", "controller.kp=-1"], "--set controller.kp = -1.0 is below its limit 0.0"),
    (["step", "--set", "controller.target_speed=0.1"], "--set controller.target_speed: the runs set it themselves (--speed)"),
    (["demo", "--set", "estimator.method=fused"], "--set estimator.method: the runs set it themselves (--estimator)"),
    (["tune", "--controller", "pi", "--set", "controller.runout_feedforward=2"], "runout_feedforward must be true or false"),
    (["sweep", "--set", "controller.kp=1"], "--set controller.kp: mts sweep runs its own controller settings"),
    (["robust", "--set", "controller.control_period=0.004"], "--set controller.control_period: the runs set it themselves (the plant's sample period)"),
    (["tune", "--controller", "pi", "--set", "controller.kp=1"], "--set controller.kp: mts tune tunes it"),
    (["paper", "--set", "estimator.count_window=0.1"], "--set estimator.count_window: mts paper runs its own estimator"),
    (["robust", "--estimator", "fusion"], "--estimator: invalid choice: 'fusion'"),
])  # fmt: skip
def test_an_experiment_verb_refuses_a_bad_argument_with_exit_2(
    argv: list[str], reason: str, tmp_path
) -> None:
    r = subprocess.run([sys.executable, "-m", "mts_bringup.cli", *argv, "--out", str(tmp_path / "out")],
                       capture_output=True, text=True, timeout=60, env=os.environ.copy(), cwd=WS)  # fmt: skip
    assert r.returncode == 2, r.stdout + r.stderr
    assert reason in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "out").exists(), "an output directory was made before the refusal"


BAD_PLANT = "contact:\n  normal_force: 0.7\n  creep_coefficient: -1\n"  # line 3 is wrong


@pytest.mark.parametrize("argv,reason", [
    (["demo", "--plant", "{bad}"], "{bad}:3: contact.creep_coefficient = -1.0 is below its limit 1e-06"),
    (["sweep", "--plant", "{bad}"], "{bad}:3: contact.creep_coefficient = -1.0 is below its limit"),
    (["robust", "--plant", "{bad}"], "{bad}:3: contact.creep_coefficient"),
    (["paper", "--plant", "{missing}"], "{missing}: cannot read plant config"),
    (["step", "--set", "contact.creep=0.5"], "--set: unknown plant parameter 'contact.creep'"),
    (["tune", "--controller", "pi", "--set", "contact.creep_exponent=3"], "contact.creep_exponent = 3.0 is above its limit 2.0"),
    (["sweep", "--set", "contact.normal_force=0.3"], "--set contact.normal_force: the runs set it themselves (--forces)"),
    (["robust", "--set", "sheet.grammage=0.1"], "--set sheet.grammage: the runs set it themselves (each sample's draw"),
    (["demo", "--set", "creep_coefficient"], "expected SECTION.NAME=VALUE"),
    (["demo", "--rig", "--plant", "{good}"], "--plant is sim only"),
])  # fmt: skip
def test_a_bad_plant_file_or_value_is_refused_with_exit_2_before_anything(argv, reason, tmp_path) -> None:
    files = {
        "bad": tmp_path / "bad.yaml",
        "missing": tmp_path / "missing.yaml",
        "good": tmp_path / "good.yaml",
    }
    files["bad"].write_text(BAD_PLANT)
    files["good"].write_text("profile: testbed\n")
    argv = [a.format(**files) for a in argv]
    r = subprocess.run([sys.executable, "-m", "mts_bringup.cli", *argv, "--out", str(tmp_path / "out")],
                       capture_output=True, text=True, timeout=60, env=os.environ.copy(), cwd=WS)  # fmt: skip
    assert r.returncode == 2, r.stdout + r.stderr
    assert f"mts {argv[0]}: " in r.stderr and reason.format(**files) in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and not r.stdout, r.stdout + r.stderr
    assert not (tmp_path / "out").exists(), "an output directory was made before the refusal"


def test_launch_refuses_a_bad_plant_file_naming_its_line(tmp_path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(BAD_PLANT)
    r = subprocess.run([sys.executable, "-m", "mts_bringup.cli", "launch", "sim", f"plant_file:={bad}", "--dry-run"],
                       capture_output=True, text=True, timeout=60, env=os.environ.copy(), cwd=WS)  # fmt: skip
    assert r.returncode == 2, r.stdout + r.stderr
    assert f"mts launch: launch argument plant_file: {bad}:3: contact.creep_coefficient" in r.stderr
    assert not r.stdout, "a process was listed"


@pytest.mark.parametrize("exe,param,value,reason", [
    ("stepper_driver", "max_speed", 5.0, "max_speed = 5.0 is above its maximum 2.0"),
    ("stepper_driver", "command_timeout", "nan", "command_timeout must be finite, got nan"),
    ("fuzzy_controller", "target_speed", -1.0, "target_speed = -1.0 is below its minimum 0.0"),
    ("sim_plant", "seed", -1, "seed = -1 is below its minimum 0"),
    ("slip_monitor", "max_age", "abc", "max_age must be of type float"),
])  # fmt: skip
def test_a_node_started_with_a_bad_parameter_exits_2_naming_it(exe, param, value, reason) -> None:
    cmd = [sys.executable, str(node_executable("mts_nodes", exe)), *ros_args({param: value})]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stdout + r.stderr
    assert reason in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_bag_export_of_a_topic_not_in_the_bag_exits_2_naming_it(tmp_path) -> None:
    bag = SAMPLE_BAGS / "cdr_test"
    r = subprocess.run([sys.executable, "-m", "mts_bringup.cli", "bag", "export", str(bag), "--csv",
                        str(tmp_path / "csv"), "--topics", "/nope"],
                       capture_output=True, text=True, timeout=60, env=os.environ.copy(), cwd=WS)  # fmt: skip
    assert r.returncode == 2, r.stdout + r.stderr
    assert (
        "no topic /nope in the bag (it has: /array_topic, /test_topic)" in r.stderr
        and "Traceback" not in r.stderr
    )
    assert not (tmp_path / "csv").exists()


@pytest.mark.parametrize(
    ("line", "offered"),
    [
        ("mts step --contr", "--controller"),
        ("mts envelope --esti", "--estimators"),
        ("mts launch --dry", "--dry-run"),
        ("mts demo --profile ", "testbed"),
        ("mts identify record --for", "--forces"),
    ],
)
def test_tab_completion_reads_each_verbs_own_parser(tmp_path: Path, line: str, offered: str) -> None:
    """Every verb's options come from its parser in cli/ (build_parser), so completion offers
    an experiment verb's options as it does the ros2cli stand-ins'."""
    out = tmp_path / "completions"
    env = {**os.environ, "_ARGCOMPLETE": "1", "COMP_LINE": line, "COMP_POINT": str(len(line)),
           "_ARGCOMPLETE_STDOUT_FILENAME": str(out)}  # fmt: skip
    subprocess.run([sys.executable, "-m", "mts_bringup.cli"], env=env, timeout=60, capture_output=True)
    assert offered in out.read_text().replace("\v", " ").split()
