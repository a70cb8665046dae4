"""The launch files' side of the graph: config/graph.yaml -> launch_ros actions.

``node_actions(graph)`` is the pure part (what each launch_ros Node gets: package,
executable, name, namespace, parameters, remappings, respawn), so a test without
launch_ros can check it against what ``mts launch`` starts. ``generate(profile)`` is what
``sim.launch.py``, ``rig.launch.py`` and ``replay.launch.py`` return.
"""

from __future__ import annotations

import tempfile
from typing import Any

from mts_bringup.graph import argument_defaults, load_graph
from mts_bringup.graph.model import Graph, NodeSpec, params_file_text
from mts_bringup.graph.params import check_node_parameters


def _launch_params(spec: NodeSpec) -> dict[str, Any]:
    params = dict(spec.parameters)
    if spec.lifecycle:
        # ros2 launch has no runner to drive transitions: the node brings itself up.
        params["autostart"] = True
    if "start_on_request" in params:
        # nor a runner to release the lockstep plant: it starts on the first driver output
        params["start_on_request"] = False
    return params


def node_actions(graph: Graph) -> list[dict[str, Any]]:
    """Keyword arguments of one launch_ros Node (or LifecycleNode) per process.

    A container (composed nodes) is a plain Node without a name (a name would rename every
    node in it), its nodes as arguments, node-specific remaps, and ``container_parameters``
    (node -> parameters), which ``generate`` writes to the parameter file it passes."""
    out: list[dict[str, Any]] = []
    for proc in graph.processes:
        if proc.container:
            out.append(
                {
                    "package": proc.package,
                    "executable": proc.executable,
                    "name": None,
                    "namespace": proc.namespace,
                    "arguments": proc.executable_args(),
                    "parameters": [],
                    "container_parameters": {n.fqn: _launch_params(n) for n in proc.nodes},
                    "remappings": [(f"{n.name}:{a}", b) for n in proc.nodes for a, b in n.remaps.items()],
                    "respawn": proc.respawn,
                    "respawn_delay": proc.respawn_delay,
                    "additional_env": proc.environment(),
                    "output": "screen",
                    "lifecycle": False,
                }
            )
            continue
        spec = proc.nodes[0]
        out.append(
            {
                "package": spec.package,
                "executable": spec.executable,
                "name": spec.name,
                "namespace": spec.namespace,
                "parameters": [_launch_params(spec)],
                "remappings": list(spec.remaps.items()),
                "respawn": spec.respawn,
                "respawn_delay": spec.respawn_delay,
                "additional_env": proc.environment(),
                "output": "screen",
                "lifecycle": spec.lifecycle,
            }
        )
    return out


def launch_arguments(
    values: dict[str, str], defaults: dict[str, tuple[str, str]], argv: list[str]
) -> dict[str, str]:
    """The arguments for load_graph from the launch configurations (every declared argument,
    given or defaulted): ``profile`` is left out when it was not given (not on the command
    line, ``argv``, and at its default) and ``plant_file`` is, so that load_graph takes the
    plant file's own profile, as ``mts launch sim plant_file:=F`` does."""
    args = dict(values)
    given = {a.split(":=", 1)[0].strip() for a in argv if ":=" in a}
    if args.get("plant_file") and "profile" not in given and args.get("profile") == defaults["profile"][0]:
        del args["profile"]
    return args


def generate(profile: str) -> Any:
    """The LaunchDescription of a profile, its arguments declared from graph.yaml."""
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction, SetEnvironmentVariable
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import LifecycleNode, Node

    from mts_bringup.isolation import dds_profile_env

    defaults = argument_defaults()

    def build(context: Any) -> list[Any]:
        values = {name: LaunchConfiguration(name).perform(context) for name in defaults}
        args = launch_arguments(values, defaults, getattr(context, "argv", None) or [])
        if profile == "rig" and args.get("backend") == "sim":
            args["backend"] = "hw"
        actions = []
        graph = load_graph(profile, args)
        check_node_parameters(graph)  # a value a node would refuse stops the launch here
        for kw in node_actions(graph):
            lifecycle = kw.pop("lifecycle")
            composed = kw.pop("container_parameters", None)
            if composed is not None:
                with tempfile.NamedTemporaryFile(
                    "w", prefix="mts-container-", suffix=".yaml", delete=False
                ) as f:
                    f.write(params_file_text(composed))
                kw["parameters"] = [f.name]
                kw.pop("name")
            actions.append(LifecycleNode(**kw) if lifecycle else Node(**kw))
        return actions

    # the graph's DDS profile (config/fastdds.xml) unless the environment names its own
    profile_env = [SetEnvironmentVariable(k, v) for k, v in dds_profile_env().items()]
    declared = [
        DeclareLaunchArgument(
            name,
            default_value=("hw" if profile == "rig" and name == "backend" else default),
            description=desc,
        )
        for name, (default, desc) in defaults.items()
    ]
    return LaunchDescription([*profile_env, *declared, OpaqueFunction(function=build)])
