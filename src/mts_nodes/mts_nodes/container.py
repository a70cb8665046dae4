"""container: several mts nodes in one process (ROS 2 composition, for rclpy).

    ros2 run mts_nodes container sim_plant stepper_driver fuzzy_controller \\
        --ros-args -r __ns:=/rig --params-file rig.yaml -r fuzzy_controller:sheet/state:=est/state

Each argument before ``--ros-args`` names a node by its executable; the node keeps that name.
All nodes spin on one executor (the EventsExecutor of :func:`mts_nodes.framework.run_nodes`), and
Fast DDS delivers messages between them in-process: no transport, no receive thread, no
hand-off between processes. In a lockstep graph, where every sample goes plant -> estimator ->
controller -> driver -> plant in turn, that is most of the time a sample costs.

Parameters come from a parameter file with a section per node (``/rig/sim_plant:`` ...) or
node-specific ``-p node:name:=value``; remaps are node-specific (``node:from:=to``). A global
``__node`` remap would rename every node of the process and is refused. The recorder, the
Foxglove bridge and the bag player are not composable: the recorder must outlive the nodes it
records, the bridge's guard condition needs a wait-set executor, and the player paces its
own thread.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable

from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from mts_nodes.framework import run_nodes

# executable -> the node class it runs
COMPOSABLE = {
    "sim_plant": "mts_nodes.sim_plant:SimPlant",
    "stepper_driver": "mts_nodes.stepper_driver:StepperDriver",
    "encoder_reader": "mts_nodes.encoder_reader:EncoderReader",
    "load_cell_reader": "mts_nodes.load_cell_reader:LoadCellReader",
    "line_velocity_estimator": "mts_nodes.line_velocity_estimator:LineVelocityEstimator",
    "slip_monitor": "mts_nodes.slip_monitor:SlipMonitor",
    "fuzzy_controller": "mts_nodes.fuzzy_controller:FuzzyController",
}


class ContainerError(ValueError):
    pass


def node_factories(names: list[str], ros_args: list[str]) -> list[Callable[[], Node]]:
    """The node classes of ``names`` (executables), checked before anything starts."""
    if not names:
        raise ContainerError(f"container: name the nodes to run ({', '.join(COMPOSABLE)})")
    seen: set[str] = set()
    out: list[Callable[[], Node]] = []
    for name in names:
        if name not in COMPOSABLE:
            raise ContainerError(
                f"container: {name!r} is not a composable node (one of {', '.join(COMPOSABLE)})"
            )
        if name in seen:
            raise ContainerError(f"container: {name!r} named twice")
        seen.add(name)
        module, cls = COMPOSABLE[name].split(":")
        out.append(getattr(importlib.import_module(module), cls))
    for i, a in enumerate(ros_args[:-1]):
        if a in ("-r", "--remap") and ros_args[i + 1].startswith("__node:="):
            raise ContainerError(
                "container: a __node remap would rename every node in it; use one process per node"
            )
    return out


def main(args: list[str] | None = None) -> int:
    argv = list(sys.argv if args is None else args)
    names = remove_ros_args(argv)[1:]
    ros_args = argv[argv.index("--ros-args") :] if "--ros-args" in argv else []
    try:
        factories = node_factories(names, ros_args)
    except ContainerError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return run_nodes(factories, argv)


if __name__ == "__main__":
    raise SystemExit(main())
