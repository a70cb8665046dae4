"""The launch files' side of the graph: config/graph.yaml -> launch_ros actions.

``node_actions(graph)`` is the pure part (what each launch_ros Node gets: package,
executable, name, namespace, parameters, remappings, respawn), so a test without
launch_ros can check it against what ``mts launch`` starts. ``generate(profile)`` is what
``sim.launch.py``, ``rig.launch.py`` and ``replay.launch.py`` return.
"""

from __future__ import annotations

from typing import Any

from mts_bringup.graph import Graph, argument_defaults, load_graph


def node_actions(graph: Graph) -> list[dict[str, Any]]:
    """Keyword arguments of one launch_ros Node (or LifecycleNode) per process."""
    out = []
    for spec in graph.nodes:
        params = dict(spec.parameters)
        if spec.lifecycle:
            # ros2 launch has no runner to drive transitions: the node brings itself up.
            params["autostart"] = True
        if "start_on_request" in params:
            # nor a runner to release the lockstep plant: it starts on the first driver output
            params["start_on_request"] = False
        out.append(
            {
                "package": spec.package,
                "executable": spec.executable,
                "name": spec.name,
                "namespace": spec.namespace,
                "parameters": [params],
                "remappings": list(spec.remaps.items()),
                "respawn": spec.respawn,
                "respawn_delay": spec.respawn_delay,
                "output": "screen",
                "lifecycle": spec.lifecycle,
            }
        )
    return out


def generate(profile: str) -> Any:
    """The LaunchDescription of a profile, its arguments declared from graph.yaml."""
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import LifecycleNode, Node

    defaults = argument_defaults()

    def build(context: Any) -> list[Any]:
        args = {name: LaunchConfiguration(name).perform(context) for name in defaults}
        if profile == "rig" and args.get("backend") == "sim":
            args["backend"] = "hw"
        actions = []
        for kw in node_actions(load_graph(profile, args)):
            lifecycle = kw.pop("lifecycle")
            actions.append(LifecycleNode(**kw) if lifecycle else Node(**kw))
        return actions

    declared = [
        DeclareLaunchArgument(
            name,
            default_value=("hw" if profile == "rig" and name == "backend" else default),
            description=desc,
        )
        for name, (default, desc) in defaults.items()
    ]
    return LaunchDescription([*declared, OpaqueFunction(function=build)])
