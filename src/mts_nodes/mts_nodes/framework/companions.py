"""Companion nodes: small helper nodes beside a node (``<node>_<suffix>``), for services
that wait (:class:`WaitingServices`) and subscriptions that are polled (:class:`PolledReaders`)."""

import threading
import time
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from mts_nodes.framework.process import node_thread

# --- Companion nodes ------------------------------------------------------------------------
READERS = "readers"  # suffix of a node's polled-readers companion (PolledReaders)


def companion_name(node_name: str, suffix: str) -> str:
    return f"{node_name}_{suffix}"


def companion_node(node: Node, suffix: str) -> Node:
    """A helper node of ``node``: ``<node>_<suffix>`` in its namespace and context, without
    the process's global arguments (a ``__node`` remap meant for ``node`` must not rename it
    too), without parameter services, and on the wall clock: its own clock is never read
    (times come from ``node``), so it keeps no /clock subscription to feed in lockstep."""
    return rclpy.create_node(
        companion_name(node.get_name(), suffix),
        namespace=node.get_namespace(),
        context=node.context,
        use_global_arguments=False,
        start_parameter_services=False,
    )


# --- A companion spun on a thread of its own ------------------------------------------------
class SpunCompanion:
    """A companion node (``<node>_<suffix>``) spun by its own executor on a daemon thread, so
    what it serves or waits for never holds up the node's own executor; :meth:`destroy` stops
    the thread and destroys the companion."""

    def __init__(self, node: Node, suffix: str, thread_name: str) -> None:
        self.node = companion_node(node, suffix)
        self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name=thread_name, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set() and self.node.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.1)
            except (ExternalShutdownException, rclpy.executors.ShutdownException):
                return

    def destroy(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.executor.remove_node(self.node)
        self.node.destroy_node()


# --- Services that wait -------------------------------------------------------------------
class WaitingServices(SpunCompanion):
    """Services whose callbacks block until the node's own callbacks deliver something (a
    tare waits for its samples). They live on a small companion node, ``<node>_services``
    in the node's namespace, spun by its own executor on a daemon thread, so the node itself
    keeps the single-threaded EventsExecutor of :func:`run` (a multi-threaded executor would
    cost every sample several times the CPU) and goes on receiving while a service waits.
    Service names are resolved as the node's own would be: in its namespace, and a private
    name (``~/tare``) under the node's own name, not the companion's."""

    def __init__(self, node: Node) -> None:
        self._owner = node.get_fully_qualified_name()
        super().__init__(node, "services", "waiting-services")

    def create_service(self, srv_type: Any, name: str, callback: Callable[[Any, Any], Any]) -> Any:
        if name.startswith("~/"):
            name = self._owner + name[1:]
        return self.node.create_service(srv_type, name, callback)


# --- Readers that are polled ---------------------------------------------------------------
class PolledReaders:
    """Raw subscriptions that no executor spins, drained by a thread every ``period()`` s:
    each pass takes every message each reader holds (``take_message`` until None) and hands
    it to the reader's sink as ``sink(data, info)`` (serialized CDR bytes; info has
    ``source_timestamp`` and ``received_timestamp``, ns). A consumer of many topics (the
    recorder, the live view) then wakes a few hundred times a second whatever the message
    rate, instead of once per message; the readers' QoS depth holds what arrives in
    between. The subscriptions belong to a companion node ``<node>_<suffix>`` in the node's
    namespace (:func:`companion_node`)."""

    def __init__(
        self,
        node: Node,
        period: Callable[[], float],
        suffix: str = READERS,
        after_pass: Callable[[int], None] | None = None,
    ) -> None:
        self.node = companion_node(node, suffix)
        self._period = period
        self._after_pass = after_pass
        self._lock = threading.Lock()
        self._readers: list[tuple[Any, Any, Callable[[bytes, dict[str, int]], None]]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name=f"{suffix}-poll", daemon=True)
        self._thread.start()

    def add(self, msg_type: Any, topic: str, qos: Any, sink: Callable[[bytes, dict[str, int]], None]) -> Any:
        # the callback is never called: no executor spins this node
        sub = self.node.create_subscription(msg_type, topic, lambda *_: None, qos, raw=True)
        with self._lock:
            self._readers = [*self._readers, (sub, msg_type, sink)]
        return sub

    def remove(self, sub: Any) -> None:
        with self._lock:  # not while a pass takes from it
            self._readers = [r for r in self._readers if r[0] is not sub]
            self.node.destroy_subscription(sub)

    def _loop(self) -> None:
        # the thread that takes the samples, at the process's real-time priority when it has
        # one (the recorder's 20): started before run_nodes makes the executor's thread
        # real-time, it would keep the normal scheduler, which is what the recorder's priority
        # is there to escape (ordinary processes starving it into a full history)
        node_thread()
        while not self._stop.is_set() and self.node.context.ok():
            t0 = time.monotonic()
            n = 0
            with self._lock:
                for sub, msg_type, sink in self._readers:
                    handle = sub.handle
                    while True:
                        try:
                            taken = handle.take_message(msg_type, True)
                        except Exception:  # the context is going down
                            return
                        if taken is None:
                            break
                        sink(taken[0], taken[1])
                        n += 1
            if n and self._after_pass is not None:
                self._after_pass(n)
            self._stop.wait(max(0.0, self._period() - (time.monotonic() - t0)))

    def drain(self) -> None:
        """Wait for one more full pass (what the readers hold now reaches the sinks)."""
        time.sleep(2.0 * self._period())

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        with self._lock:
            for sub, _t, _s in self._readers:
                self.node.destroy_subscription(sub)
            self._readers = []
        self.node.destroy_node()
