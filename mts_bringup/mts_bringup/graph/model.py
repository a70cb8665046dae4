"""What a resolved graph is: its nodes (:class:`NodeSpec`), the processes they run in
(:class:`ProcessSpec`: one node, or a container of several), the whole (:class:`Graph`), and
:class:`GraphError`, which every malformed graph or parameter file raises."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import yaml


class GraphError(ValueError):
    """A graph or parameter file is malformed; the message names the file and the line."""


@dataclass
class NodeSpec:
    """One process of the graph."""

    name: str
    package: str
    executable: str
    namespace: str
    parameters: dict[str, Any] = field(default_factory=dict)
    remaps: dict[str, str] = field(default_factory=dict)
    lifecycle: bool = False
    respawn: bool = False
    respawn_delay: float = 1.0
    motor: bool = False
    recorder: bool = False
    sched_priority: int = 0  # SCHED_FIFO priority when the graph runs in real time (0: none)

    @property
    def fqn(self) -> str:
        return f"/{self.namespace}/{self.name}" if self.namespace else f"/{self.name}"

    def ros_args(self, params_file: str | None = None) -> list[str]:
        """The ``--ros-args`` a process needs: namespace, node name, remaps, parameters."""
        args = ["--ros-args", "-r", f"__ns:=/{self.namespace}", "-r", f"__node:={self.name}"]
        for src, dst in self.remaps.items():
            args += ["-r", f"{src}:={dst}"]
        if params_file:
            args += ["--params-file", params_file]
        else:
            for k, v in self.parameters.items():
                args += ["-p", f"{k}:={format_value(v)}"]
        return args


CONTAINER_EXECUTABLE = "container"


def params_file_text(sections: Mapping[str, Mapping[str, Any]]) -> str:
    """A ROS 2 parameter file: node (fully qualified) -> its parameters."""
    return yaml.safe_dump({fqn: {"ros__parameters": dict(p)} for fqn, p in sections.items()}, sort_keys=True)


@dataclass
class ProcessSpec:
    """One process of the graph: a single node, or a container hosting several (ROS 2
    composition: one executor, and Fast DDS delivers between its nodes in-process, with no
    transport and no thread hand-off)."""

    name: str
    package: str
    executable: str
    namespace: str
    nodes: list[NodeSpec]
    container: bool = False
    sched_priority: int = 0  # SCHED_FIFO priority the process asks for (0: the normal scheduler)

    @property
    def lifecycle_nodes(self) -> list[NodeSpec]:
        return [n for n in self.nodes if n.lifecycle]

    @property
    def motor_nodes(self) -> list[NodeSpec]:
        return [n for n in self.nodes if n.motor]

    @property
    def respawn(self) -> bool:
        # restarting a container restarts all its nodes: only when each of them allows it
        return all(n.respawn for n in self.nodes)

    @property
    def respawn_delay(self) -> float:
        return max(n.respawn_delay for n in self.nodes)

    @property
    def motor(self) -> bool:
        return bool(self.motor_nodes)

    @property
    def recorder(self) -> bool:
        return any(n.recorder for n in self.nodes)

    @property
    def holds_plant(self) -> bool:
        """A node waits for the runner's sim/start (lockstep ``start_on_request``)."""
        return any(n.parameters.get("start_on_request") is True for n in self.nodes)

    def environment(self) -> dict[str, str]:
        """Environment variables the process needs (its real-time scheduling)."""
        return {"MTS_SCHED_FIFO": str(self.sched_priority)} if self.sched_priority else {}

    def params_yaml(self) -> str:
        """The process's parameters as one ROS 2 parameter file, a section per node."""
        return params_file_text({n.fqn: n.parameters for n in self.nodes})

    def executable_args(self) -> list[str]:
        """Arguments before ``--ros-args``: a container's nodes, by executable name."""
        return [n.executable for n in self.nodes] if self.container else []

    def ros_args(self, params_file: str | None = None) -> list[str]:
        """The ``--ros-args`` of the process. A container's remaps are node-specific
        (``node:from:=to``), and its nodes keep their own names (no ``__node`` rule, which
        would rename every node of the process)."""
        if not self.container:
            return self.nodes[0].ros_args(params_file)
        args = ["--ros-args", "-r", f"__ns:=/{self.namespace}"]
        for n in self.nodes:
            for src, dst in n.remaps.items():
                args += ["-r", f"{n.name}:{src}:={dst}"]
        if params_file:
            args += ["--params-file", params_file]
        else:
            for n in self.nodes:
                for k, v in n.parameters.items():
                    args += ["-p", f"{n.name}:{k}:={format_value(v)}"]
        return args


@dataclass
class Graph:
    profile: str
    namespace: str
    arguments: dict[str, str]
    nodes: list[NodeSpec]
    processes: list[ProcessSpec] = field(default_factory=list)

    def node(self, name: str) -> NodeSpec:
        for n in self.nodes:
            if n.name == name:
                return n
        raise KeyError(
            f"no node {name!r} in the {self.profile} graph ({', '.join(n.name for n in self.nodes)})"
        )


def format_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(format_value(x) for x in v) + "]"
    if isinstance(v, str):
        return v if v else "''"
    return repr(v)
