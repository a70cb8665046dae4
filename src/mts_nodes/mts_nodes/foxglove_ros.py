"""The ROS side of foxglove_bridge's capabilities (parameters, services, client publishing).

foxglove-sdk calls the bridge back on its own threads, and the bridge's executor is busy
relaying. :class:`RosSide` is one companion node of the bridge (``<bridge>_ros``) with an
executor on a thread of its own: a server callback hands it the rclpy work (start service
calls, create a publisher) with :meth:`RosSide.run`, then waits for the answers with
:meth:`RosSide.wait`, so rclpy entities are only touched on that thread and a slow node never
blocks the relay.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any, TypeVar

from rclpy.node import Node

from mts_nodes.framework import SpunCompanion

T = TypeVar("T")


class RosSide(SpunCompanion):
    """A companion node of ``node`` spun on its own thread; ``timeout`` (s) bounds every wait."""

    def __init__(self, node: Node, timeout: float = 3.0) -> None:
        super().__init__(node, "ros", "foxglove_ros")
        self.timeout = timeout
        self.namespace = node.get_namespace().rstrip("/")
        # the bridge and its helper nodes: never offered to the app as the graph's own
        self.own = {node.get_fully_qualified_name(), self.node.get_fully_qualified_name()}
        self.own_prefix = node.get_fully_qualified_name() + "_"

    def is_own(self, name: str) -> bool:
        """True for the bridge's node, its helper nodes and anything under their names."""
        return (
            name in self.own
            or name.startswith(self.own_prefix)
            or any(name.startswith(o + "/") for o in self.own)
        )

    def inside(self, name: str) -> bool:
        """True for a name under the bridge's namespace."""
        return name.startswith(self.namespace + "/")

    def run(self, work: Callable[[], T]) -> T:
        """Run ``work`` on the companion's executor thread and return its result (its
        exception is raised here); TimeoutError when the thread did not get to it in time."""
        done = threading.Event()
        box: dict[str, Any] = {}

        async def task() -> None:
            try:
                box["result"] = work()
            except Exception as e:  # handed to the caller's thread
                box["error"] = e
            finally:
                done.set()

        self.executor.create_task(task)
        self.executor.wake()
        if not done.wait(self.timeout):
            raise TimeoutError(f"the bridge's ROS side did not run within {self.timeout:g} s")
        if "error" in box:
            raise box["error"]
        result: T = box["result"]
        return result

    @staticmethod
    def wait(futures: dict[str, Any], deadline: float) -> dict[str, Any]:
        """The results of the futures done by ``deadline`` (monotonic s); one that does not
        answer in time is left out rather than holding up the others."""
        while time.monotonic() < deadline and not all(f.done() for f in futures.values()):
            time.sleep(0.005)
        return {k: f.result() for k, f in futures.items() if f.done() and f.result() is not None}
