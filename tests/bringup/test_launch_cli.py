"""`mts launch` as ros2 launch takes it: PACKAGE LAUNCH_FILE, a launch file's path,
--show-args, and parameter values a node would refuse stopped before anything starts
(issue 27). The launch files themselves run under launch_ros in the image
(tests/bringup/test_graph.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.graph import mts

WS = Path(__file__).resolve().parents[2]
LAUNCH = WS / "mts_bringup" / "launch"


def test_a_package_and_launch_file_start_the_same_graph_as_the_profile() -> None:
    own = mts("launch", "sim", "controller:=pi", "--dry-run")
    as_ros2 = mts("launch", "mts_bringup", "sim.launch.py", "controller:=pi", "--dry-run")
    by_path = mts("launch", str(LAUNCH / "sim.launch.py"), "controller:=pi", "--dry-run")
    assert own.returncode == as_ros2.returncode == by_path.returncode == 0, (
        own.stderr + as_ros2.stderr + by_path.stderr
    )
    assert "controller:=pi" in own.stdout
    # the same processes (only the temporary parameter files' names may differ)
    assert own.stdout.splitlines() == as_ros2.stdout.splitlines() == by_path.stdout.splitlines()
    rig = mts("launch", "mts_bringup", "rig.launch.py", "--dry-run")
    assert rig.returncode == 0 and "/rig/stepper_driver" in rig.stdout and "sim_plant" not in rig.stdout


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["mts_bringup", "nope.launch.py"],
         "file 'nope.launch.py' was not found in the share directory of package 'mts_bringup' which is at"),
        (["no_such_package", "x.launch.py"], "Package 'no_such_package' not found"),
        (["no_such_file.launch.py"], "No launch file supplied"),
    ],
)  # fmt: skip
def test_what_ros2_launch_cannot_find_exits_1_with_its_message(argv: list[str], message: str) -> None:
    r = mts("launch", *argv, "--dry-run")
    assert r.returncode == 1 and message in r.stderr, r.stderr


def test_a_launch_file_that_is_not_a_graph_file_says_it_needs_ros2_launch(tmp_path: Path) -> None:
    other = tmp_path / "mine.launch.py"
    other.write_text("def generate_launch_description():\n    return None\n")
    r = mts("launch", str(other), "--dry-run")
    assert r.returncode == 1 and "needs ros2 launch (launch_ros)" in r.stderr, r.stderr


def test_show_args_prints_the_arguments_as_ros2_launch_does() -> None:
    r = mts("launch", "mts_bringup", "sim.launch.py", "--show-args")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == "Arguments (pass arguments as '<name>:=<value>'):"
    i = lines.index("    'controller':")
    assert lines[i - 1] == "" and lines[i + 1].startswith("        fuzzy2 | fuzzy4")
    assert lines[i + 2] == "        (default: 'fuzzy4')"
    assert mts("launch", "sim", "-s").stdout == r.stdout


@pytest.mark.parametrize(
    ("arg", "wanted"),
    [
        ("controller:=bogus", "fuzzy_controller: controller = 'bogus' is not one of"),
        ("normal_force:=-1", "sim_plant: normal_force = -1"),
        ("-pfuzzy_controller.target_speed:=fast", "fuzzy_controller: target_speed = 'fast' is not a float"),
        (
            "-pstepper_driver.command_timeout:=30.0",
            "stepper_driver: command_timeout = 30.0 is above its maximum 10.0",
        ),
        ("sheet_model:=paper", "sim_plant: sheet_model = 'paper' is not one of"),
    ],
)
def test_a_value_a_node_would_refuse_stops_the_dry_run_naming_node_and_limit(arg: str, wanted: str) -> None:
    r = mts("launch", "sim", arg, "--dry-run")
    assert r.returncode == 2 and wanted in r.stderr, r.stderr
    assert r.stdout == ""  # nothing listed, nothing started
