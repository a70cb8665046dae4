"""The Foxglove Parameters capability of foxglove_bridge: the parameters of the graph's nodes
under the bridge's namespace, read and set through each node's parameter services.

A parameter appears to Foxglove as ``<node>.<name>`` (``/rig/fuzzy_controller.target_speed``),
as Foxglove's own ROS 2 bridge names them. The server calls back on its own threads; the ROS
side runs on the bridge's companion node (``foxglove_ros.RosSide``): a callback has the
service calls started there, then waits at most ``timeout`` s for the answers, leaving out a
node that does not answer in time. A value a node refuses is not applied: the reply
carries the node's current value, and a status message of level error carries the node's
reason, which the Foxglove app shows.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

from mts_nodes.foxglove_ros import RosSide


def split_name(full: str) -> tuple[str, str]:
    """'/rig/fuzzy_controller.target_speed' -> ('/rig/fuzzy_controller', 'target_speed'); node
    names hold no '.', so the first '.' after the last '/' ends the node's name."""
    cut = full.find(".", full.rfind("/"))
    if not full.startswith("/") or cut < 0:
        raise ValueError(f"{full!r} is not a parameter name of the form /namespace/node.parameter")
    return full[:cut], full[cut + 1 :]


def to_python(value: Any) -> Any:
    """A ROS ParameterValue as a plain value (arrays as lists); None when not set."""
    if value.type == ParameterType.PARAMETER_NOT_SET:
        return None
    v = parameter_value_to_python(value)
    return list(v) if value.type >= ParameterType.PARAMETER_BYTE_ARRAY else v


def coerce(value: Any, ros_type: int) -> Any:
    """A value from the Foxglove app in the type the node declared: JSON carries 3 for 3.0
    and 3.0 for 3."""
    if ros_type == ParameterType.PARAMETER_DOUBLE and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if ros_type == ParameterType.PARAMETER_INTEGER and isinstance(value, float) and value.is_integer():
        return int(value)
    if ros_type == ParameterType.PARAMETER_DOUBLE_ARRAY and isinstance(value, list):
        return [float(x) if isinstance(x, int) and not isinstance(x, bool) else x for x in value]
    if ros_type == ParameterType.PARAMETER_INTEGER_ARRAY and isinstance(value, list):
        return [int(x) if isinstance(x, float) and x.is_integer() else x for x in value]
    return value


class GraphParameters:
    """Reads and sets parameters of the nodes under the bridge's namespace (not the bridge's)."""

    def __init__(self, ros: RosSide) -> None:
        self._ros = ros
        self.timeout = ros.timeout
        self._node = ros.node
        self._clients: dict[str, AsyncParameterClient] = {}

    def _issue(self, calls: Callable[[], dict[str, Any]]) -> dict[str, Any]:
        """Start the service calls on the ROS side's thread; their futures."""
        return dict(self._ros.run(calls))

    _wait = staticmethod(RosSide.wait)

    def _nodes(self) -> list[str]:
        out = []
        for name, ns in self._node.get_node_names_and_namespaces():
            full = ns.rstrip("/") + "/" + name
            if name.startswith("_") or self._ros.is_own(full):
                continue
            if self._ros.inside(full):
                out.append(full)
        return sorted(set(out))

    def _client(self, node: str) -> AsyncParameterClient | None:
        """The parameter client of a node whose services are discovered (executor thread)."""
        client = self._clients.get(node)
        if client is None:
            client = self._clients[node] = AsyncParameterClient(self._node, node)
        return client if client.services_are_ready() else None

    def _get(self, by_node: dict[str, list[str]], deadline: float) -> dict[str, Any]:
        def calls() -> dict[str, Any]:
            return {
                n: c.get_parameters(ps)
                for n, ps in by_node.items()
                if ps and (c := self._client(n)) is not None
            }

        got = self._wait(self._issue(calls), deadline)
        return {
            f"{n}.{p}": v
            for n, res in got.items()
            for p, v in zip(by_node[n], res.values, strict=False)
            if v.type != ParameterType.PARAMETER_NOT_SET
        }

    def get(self, names: list[str]) -> dict[str, Any]:
        """Full name -> ROS ParameterValue; every parameter of every node when ``names`` is empty."""
        deadline = time.monotonic() + self.timeout
        by_node: dict[str, list[str]] = {}
        if not names:
            nodes = self._nodes()

            def calls() -> dict[str, Any]:
                return {n: c.list_parameters() for n in nodes if (c := self._client(n)) is not None}

            listed = self._wait(self._issue(calls), deadline)
            by_node = {n: sorted(res.result.names) for n, res in listed.items()}
        else:
            for full in names:
                try:
                    node, param = split_name(full)
                except ValueError:
                    continue
                by_node.setdefault(node, []).append(param)
        return self._get(by_node, deadline)

    def set(self, values: dict[str, Any]) -> tuple[dict[str, Any], list[str]]:
        """Set full name -> plain value; returns (every named parameter's value afterwards,
        the refusals as 'name: reason')."""
        deadline = time.monotonic() + self.timeout
        refused: list[str] = []
        by_node: dict[str, dict[str, Any]] = {}
        for full, value in values.items():
            try:
                node, param = split_name(full)
            except ValueError as e:
                refused.append(str(e))
                continue
            by_node.setdefault(node, {})[param] = value
        names = {n: list(ps) for n, ps in by_node.items()}
        current = self._get(names, deadline)
        msgs: dict[str, list[Any]] = {}
        for node, params in by_node.items():
            for p, v in params.items():
                cur = current.get(f"{node}.{p}")
                if cur is None:
                    refused.append(f"{node}.{p}: no such parameter, or node {node} did not answer")
                    continue
                try:
                    msgs.setdefault(node, []).append(
                        Parameter(p, value=coerce(v, cur.type)).to_parameter_msg()
                    )
                except TypeError as e:
                    refused.append(f"{node}.{p}: {e}")

        def calls() -> dict[str, Any]:
            return {n: c.set_parameters(ms) for n, ms in msgs.items() if (c := self._client(n)) is not None}

        results = self._wait(self._issue(calls), deadline)
        for node, ms in msgs.items():
            if node not in results:
                refused += [f"{node}.{m.name}: node {node} did not answer in time" for m in ms]
                continue
            for m, r in zip(ms, results[node].results, strict=True):
                if not r.successful:
                    refused.append(f"{node}.{m.name}: {r.reason or 'refused'}")
        return self._get(names, time.monotonic() + self.timeout), refused
