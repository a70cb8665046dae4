"""The graph is defined once: the launch files and the runner start the same processes."""

from __future__ import annotations

import importlib.util
import textwrap
from pathlib import Path

import pytest
from mts_bringup.graph import load_graph
from mts_bringup.graph.model import GraphError
from mts_bringup.graph.params import parse_param_override, read_params_file
from mts_bringup.launch_support import node_actions

WS = Path(__file__).resolve().parents[2]


def _check_launch_params(launch_params: dict, spec) -> None:
    launch_params = dict(launch_params)
    expected = dict(spec.parameters)
    if spec.lifecycle:
        assert launch_params.pop("autostart") is True
    if "start_on_request" in launch_params:
        assert launch_params.pop("start_on_request") is False
        assert expected.pop("start_on_request") in (True, False)
    assert launch_params == expected


@pytest.mark.parametrize("compose", ["false", "true"])
@pytest.mark.parametrize("profile", ["sim", "rig", "replay"])
def test_launch_files_and_runner_read_the_same_graph(profile: str, compose: str) -> None:
    graph = load_graph(profile, {"compose": compose})
    actions = node_actions(graph)
    assert len(actions) == len(graph.processes)
    for a, proc in zip(actions, graph.processes, strict=True):
        assert a["namespace"] == proc.namespace == "rig"
        assert (a["package"], a["executable"]) == (proc.package, proc.executable)
        assert a["respawn"] == proc.respawn
        if proc.container:
            assert a["name"] is None, "a name on a container would rename every node in it"
            assert a["arguments"] == [n.executable for n in proc.nodes]
            assert list(a["container_parameters"]) == [n.fqn for n in proc.nodes]
            for spec in proc.nodes:
                _check_launch_params(a["container_parameters"][spec.fqn], spec)
            continue
        (spec,) = proc.nodes
        assert a["name"] == spec.name
        _check_launch_params(a["parameters"][0], spec)
        assert dict(a["remappings"]) == spec.remaps
    # composing or not, the same nodes with the same parameters
    assert sorted(n.name for p in graph.processes for n in p.nodes) == sorted(n.name for n in graph.nodes)
    # each launch file is a thin wrapper that asks for its own profile
    text = (WS / "mts_bringup/launch" / f"{profile}.launch.py").read_text()
    assert f'generate("{profile}")' in text


def test_lockstep_composes_the_rig_and_leaves_the_recorder_alone() -> None:
    graph = load_graph("sim", {"lockstep": "true", "record": "true"})
    # one container in lockstep: the monitors take every sample on the loop's executor
    assert [p.name for p in graph.processes] == ["rig_container", "bag_recorder"]
    assert graph.processes[0].executable_args()[-2:] == ["slip_monitor", "load_cell_reader"]
    container = graph.processes[0]
    assert container.container and container.executable == "container"
    assert container.executable_args()[0] == "sim_plant"
    assert container.motor and container.holds_plant
    assert not container.respawn, "the plant does not respawn, so neither does its container"
    args = container.ros_args()
    assert "__node:=" not in " ".join(args), "a container must not rename its nodes"
    assert "stepper_driver:command_timeout:=0.1" in args
    # real time: a process per node, unless asked
    assert all(not p.container for p in load_graph("sim").processes)
    assert load_graph("sim", {"compose": "true"}).processes[0].container
    assert all(not p.container for p in load_graph("sim", {"lockstep": "true", "compose": "false"}).processes)
    # the rig profile composes its drivers, and its containers may respawn
    rig = load_graph("rig", {"compose": "true"}).processes
    # the power-stage supervisor is never composed: it must outlive the driver it watches
    assert [p.name for p in rig] == ["power_stage", "rig_container", "monitor_container"]
    assert all(p.respawn for p in rig) and rig[1].motor and not rig[0].motor and not rig[2].motor
    sim = [p.name for p in load_graph("sim").processes]
    assert sim.index("power_stage") < sim.index("stepper_driver")  # up first, stopped after it


def test_bad_compose_value_is_refused_by_name() -> None:
    with pytest.raises(GraphError, match="compose='maybe'"):
        load_graph("sim", {"compose": "maybe"})


def test_container_refuses_unknown_or_renamed_nodes() -> None:
    from mts_nodes.container import ContainerError, node_factories

    with pytest.raises(ContainerError, match="'bag_recorder' is not a composable node"):
        node_factories(["sim_plant", "bag_recorder"], [])
    with pytest.raises(ContainerError, match="named twice"):
        node_factories(["sim_plant", "sim_plant"], [])
    with pytest.raises(ContainerError, match="__node remap"):
        node_factories(["sim_plant"], ["--ros-args", "-r", "__node:=x"])
    assert len(node_factories(["sim_plant", "fuzzy_controller"], ["--ros-args"])) == 2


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


ESTIMATE_SETTINGS = ("runout_feedforward", "slip_feedforward", "force_feedforward", "force_by_angle", "runout_limit",
                     "runout_max_rate", "driven_creep_time", "gain_schedule")  # fmt: skip


def _estimate_settings(graph) -> dict:
    params = graph.node("fuzzy_controller").parameters
    return {k: params[k] for k in ESTIMATE_SETTINGS if k in params}


def test_the_controller_takes_the_defaults_of_the_estimate_it_reads_under_explicit_settings(
    tmp_path: Path,
) -> None:
    """estimator_defaults in graph.yaml: the fuzzy_controller's estimate-dependent settings are
    the registry's for the method line_velocity_estimator resolves to (mts_core.control.config
    .estimator_defaults), however it was chosen; none for the paper's counted lines or the
    Kalman filter; and a parameter given (-p, a parameter file) wins."""
    from mts_core.control.config import estimator_defaults

    fused = estimator_defaults("fused")
    assert fused and set(fused) == set(ESTIMATE_SETTINGS)
    assert _estimate_settings(load_graph("sim", {"profile": "testbed", "estimator": "fused"})) == fused
    assert _estimate_settings(load_graph("rig", {"estimator": "fused"})) == fused  # the rig's encoders too
    by_p = load_graph("sim", {"profile": "testbed"}, {"line_velocity_estimator": {"method": "fused"}})
    assert _estimate_settings(by_p) == fused
    for args in (
        {},
        {"profile": "testbed"},
        {"profile": "testbed", "estimator": "counting"},
        {"estimator": "kalman"},
    ):
        assert _estimate_settings(load_graph("sim", args)) == {}, args  # the node's own (the paper's)
    f = tmp_path / "p.yaml"
    f.write_text("/rig/fuzzy_controller:\n  ros__parameters:\n    runout_feedforward: false\n")
    overrides = read_params_file(f)
    node, param, value = parse_param_override("fuzzy_controller.gain_schedule:=none")
    overrides.setdefault(node, {})[param] = value
    given = _estimate_settings(load_graph("sim", {"profile": "testbed", "estimator": "fused"}, overrides))
    assert given == {**fused, "runout_feedforward": False, "gain_schedule": "none"}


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


def test_use_sim_time_without_a_clock_source_is_refused_at_launch() -> None:
    """Outside lockstep nothing in the sim or rig graph publishes /clock: use_sim_time:=true
    there once ran with every stamp 0 and only the 1 s wall-clock backstop acting (a stop
    1075 ms after the controller's SIGKILL). Lockstep and replay (the player's clock) keep it."""
    for profile in ("sim", "rig"):
        with pytest.raises(
            GraphError, match=f"use_sim_time=true without lockstep: the {profile} graph has no clock"
        ):
            load_graph(profile, {"use_sim_time": "true"})
    assert all(n.parameters["use_sim_time"] is True for n in load_graph("sim", {"lockstep": "true"}).nodes)
    assert all(
        n.parameters["use_sim_time"] is True
        for n in load_graph("replay", {"use_sim_time": "true", "bag": "/tmp/b"}).nodes
    )


def test_realtime_scheduling_is_for_the_rigs_loop_and_the_recorder() -> None:
    def prio(profile: str, **args: str) -> dict[str, int]:
        return {p.name: p.sched_priority for p in load_graph(profile, {"record": "true", **args}).processes}

    rig = prio("rig")
    assert rig["fuzzy_controller"] == rig["line_velocity_estimator"] == rig["encoder_reader"] == 40
    assert rig["stepper_driver"] == 45, "the drive's watchdog outranks the loop it guards"
    assert rig["power_stage"] == 46, "the power stage's supervisor outranks the driver it watches"
    assert rig["bag_recorder"] == 20 and rig["slip_monitor"] == rig["load_cell_reader"] == 0
    assert set(prio("sim").values()) == {0}, "a simulation on a desk asks for it"
    assert prio("sim", realtime="true")["sim_plant"] == 40
    # lockstep: never the loop (it runs flat out), the recorder still
    assert prio("sim", lockstep="true") == {"rig_container": 0, "bag_recorder": 20}
    assert set(prio("sim", lockstep="true", realtime="false").values()) == {0}
    with pytest.raises(GraphError, match="realtime=true: not with lockstep"):
        load_graph("sim", {"lockstep": "true", "realtime": "true"})


def test_sched_fifo_is_taken_where_permitted_and_refused_with_a_warning_elsewhere() -> None:
    """As root SCHED_FIFO is granted; without CAP_SYS_NICE (setpriv drops it) the process
    says so once and carries on under the normal scheduler."""
    import shutil
    import subprocess
    import sys

    code = (
        "import os; from mts_nodes.framework import apply_realtime_scheduling as a; "
        "print(a({'MTS_SCHED_FIFO': '30'}), os.sched_getscheduler(0) == os.SCHED_FIFO)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    if r.returncode != 0 or "SCHED_FIFO 30" not in r.stdout:
        pytest.skip(f"SCHED_FIFO not permitted here: {r.stdout.strip()} {r.stderr.strip()[-200:]}")
    assert r.stdout.split()[-1] == "True"
    if shutil.which("setpriv") is None:
        pytest.skip("no setpriv to drop CAP_SYS_NICE")
    drop = ["setpriv", "--bounding-set", "-sys_nice", "--inh-caps", "-sys_nice"]
    r = subprocess.run([*drop, sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["normal", "scheduler", "False"], r.stdout
    assert "SCHED_FIFO priority 30 refused (Operation not permitted)" in r.stderr, r.stderr


def test_plant_file_reaches_the_plant_and_brings_its_profile(tmp_path: Path) -> None:
    from mts_bringup.graph import argument_defaults
    from mts_bringup.launch_support import launch_arguments

    twin = tmp_path / "twin.yaml"
    twin.write_text("profile: testbed\ncontact:\n  creep_coefficient: 0.5\n")
    graph = load_graph("sim", {"plant_file": str(twin)})
    plant, est = graph.node("sim_plant").parameters, graph.node("line_velocity_estimator").parameters
    assert plant["config_file"] == str(twin) and plant["profile"] == "testbed"
    assert est["method"] == "counting", "the test-bed profile's sensing comes with it"
    given = load_graph("sim", {"plant_file": str(twin), "profile": "ideal"})
    assert given.node("sim_plant").parameters["profile"] == "ideal", "a profile given wins over the file's"
    assert load_graph("sim").node("sim_plant").parameters["config_file"] == ""  # the shipped file
    # the launch files: every argument has a value there; profile defaulted is left to the file
    defaults = argument_defaults()
    values = {k: d for k, (d, _) in defaults.items()} | {"plant_file": str(twin)}
    assert "profile" not in launch_arguments(values, defaults, ["plant_file:=" + str(twin)])
    assert launch_arguments(values, defaults, ["plant_file:=x", "profile:=ideal"])["profile"] == "ideal"
    assert launch_arguments({**values, "plant_file": ""}, defaults, [])["profile"] == "ideal"


def test_a_bad_plant_file_is_refused_naming_file_and_line(tmp_path: Path) -> None:
    bad = tmp_path / "twin.yaml"
    bad.write_text("contact:\n  creep_coefficient: -1\n")
    with pytest.raises(GraphError, match=rf"plant_file: {bad}:2: contact.creep_coefficient = -1.0 is below"):
        load_graph("sim", {"plant_file": str(bad)})


def test_a_command_line_number_yaml_1_1_reads_as_text_is_a_double_as_rcl_types_it() -> None:
    """``-p fuzzy_controller.runout_gain:=2e-1``: rcl's parser types an unquoted value by strtol,
    then strtod, so 2e-1 is a double to ros2 (YAML 1.1 needs a dot and reads it as text); our
    override types it alike and the graph gives the node the double. Quoted, it stays text."""
    from mts_bringup.graph.params import parse_scalar

    assert parse_scalar("1e-5") == 1e-5 and parse_scalar("0.5") == 0.5 and parse_scalar("3") == 3
    assert (
        parse_scalar("'1e-5'") == "1e-5" and parse_scalar("fast") == "fast" and parse_scalar("true") is True
    )
    node, param, value = parse_param_override("fuzzy_controller.runout_gain:=2e-1")
    graph = load_graph("sim", overrides={node: {param: value}})
    assert graph.node("fuzzy_controller").parameters["runout_gain"] == 0.2
    assert parse_param_override("fuzzy_controller.runout_gain:='2e-1'")[2] == "2e-1"
