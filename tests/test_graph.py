"""The graph is defined once: the launch files and the runner start the same processes."""

from __future__ import annotations

import importlib.util
import textwrap
from pathlib import Path

import pytest
from mts_bringup.graph import GraphError, load_graph, parse_param_override, read_params_file
from mts_bringup.launch_support import node_actions

WS = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("profile", ["sim", "rig", "replay"])
def test_launch_files_and_runner_read_the_same_graph(profile: str) -> None:
    graph = load_graph(profile)
    actions = node_actions(graph)
    assert [a["name"] for a in actions] == [n.name for n in graph.nodes]
    for a, spec in zip(actions, graph.nodes, strict=True):
        assert a["namespace"] == spec.namespace == "rig"
        assert (a["package"], a["executable"]) == (spec.package, spec.executable)
        launch_params = dict(a["parameters"][0])
        if spec.lifecycle:
            assert launch_params.pop("autostart") is True
        if "start_on_request" in launch_params:
            assert launch_params.pop("start_on_request") is False
            assert spec.parameters.pop("start_on_request") in (True, False)
        assert launch_params == spec.parameters
        assert dict(a["remappings"]) == spec.remaps
        assert a["respawn"] == spec.respawn
    # each launch file is a thin wrapper that asks for its own profile
    text = (WS / "mts_bringup/launch" / f"{profile}.launch.py").read_text()
    assert f'generate("{profile}")' in text


def test_rig_profile_uses_hardware_backends_and_no_plant() -> None:
    graph = load_graph("rig")
    names = [n.name for n in graph.nodes]
    assert "sim_plant" not in names
    assert graph.node("stepper_driver").parameters["backend"] == "pwm_sysfs"
    assert graph.node("encoder_reader").parameters["backend"] == "counter_sysfs"
    assert graph.node("load_cell_reader").parameters["backend"] == "iio_sysfs"


def test_arguments_reach_node_parameters_typed() -> None:
    graph = load_graph(
        "sim", {"normal_force": "0.3", "controller": "pi", "lockstep": "true", "record": "true"}
    )
    assert graph.node("sim_plant").parameters["normal_force"] == pytest.approx(0.3)
    assert graph.node("sim_plant").parameters["lockstep"] is True
    assert graph.node("fuzzy_controller").parameters["controller"] == "pi"
    assert all(n.parameters["use_sim_time"] is True for n in graph.nodes), "lockstep implies sim time"
    assert graph.nodes[-1].name == "bag_recorder" and graph.nodes[-1].recorder


def test_overrides_from_params_file_and_command_line(tmp_path: Path) -> None:
    f = tmp_path / "p.yaml"
    f.write_text(
        "/rig/sim_plant:\n  ros__parameters:\n    normal_force: 1.0\n/**:\n  ros__parameters:\n    seed_x: 3\n"
    )
    overrides = read_params_file(f)
    node, param, value = parse_param_override("fuzzy_controller.target_speed:=0.12")
    overrides.setdefault(node, {})[param] = value
    graph = load_graph("sim", overrides=overrides)
    assert graph.node("sim_plant").parameters["normal_force"] == 1.0
    assert graph.node("fuzzy_controller").parameters["target_speed"] == 0.12
    assert graph.node("slip_monitor").parameters["seed_x"] == 3


def test_unknown_argument_is_refused_by_name() -> None:
    with pytest.raises(GraphError, match="unknown launch argument 'normal_forc'"):
        load_graph("sim", {"normal_forc": "0.3"})


def test_malformed_params_file_names_file_and_line(tmp_path: Path) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text(
        textwrap.dedent("""\
        sim_plant:
          ros__parameters:
            normal_force: [1.0
            seed: 2
        """)
    )
    with pytest.raises(GraphError, match=rf"{f}:\d+: malformed YAML"):
        read_params_file(f)


@pytest.mark.skipif(
    importlib.util.find_spec("launch_ros") is None,
    reason="launch_ros is not installed (pip-only ROS 2: no launch); the docker image runs these",
)
@pytest.mark.parametrize("profile", ["sim", "rig", "replay"])
def test_launch_description_builds(profile: str) -> None:
    from launch import LaunchContext

    spec = importlib.util.spec_from_file_location("lf", WS / "mts_bringup/launch" / f"{profile}.launch.py")
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    ld = mod.generate_launch_description()
    ctx = LaunchContext()
    for entity in ld.entities:
        entity.visit(ctx)
    assert ld.entities
