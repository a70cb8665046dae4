"""foxglove_bridge: relays the rig's topics to the Foxglove app over a WebSocket, live.

The node runs foxglove-sdk's WebSocket server (Foxglove WebSocket protocol,
``foxglove.websocket.v1``) in its own process. Every ``discovery_period`` it lists the ROS
graph's topics; each topic under the node's namespace (plus ``/diagnostics``, ``/tf``, ``/tf_static``) whose name
matches the ``topics`` regex becomes one Foxglove channel, advertised with

- message encoding ``cdr`` (the bytes exactly as they came off DDS), and
- a schema of encoding ``ros2msg`` named ``pkg/msg/Type`` whose text is the complete
  dependent definition as rosbag2 writes it (``mts_core.bag.schema.ros2msg_definition``),

so any Foxglove client decodes the messages itself. Nothing is deserialized here.

/tf and /tf_static (the load cells' frames) are relayed as /diagnostics is, from outside the
namespace, so the app's 3D panel resolves the frames the wrenches are stamped in.

Cheap when nobody is watching: a topic's ROS subscription (raw, serialized CDR bytes) exists
only while at least one WebSocket client is subscribed to its channel; when the last client
unsubscribes or disconnects the subscription is destroyed, so an idle bridge costs the rig's
publishers nothing. The subscriptions are polled (``framework.PolledReaders``, every
``poll_period``), so a watched 500 Hz graph does not wake the bridge once per message. Each
message is logged with its receive time on the node clock (ns; the simulated clock when
``use_sim_time`` is true, so a lockstep run shows simulated time).

Capabilities that act on the rig (their ROS side on one companion node with its own thread,
``mts_nodes.foxglove_ros``):

- Parameters: the Foxglove app's Parameters panel reads and sets the parameters of the nodes
  under the bridge's namespace, named ``<node>.<parameter>``; a value a node refuses keeps its
  old value and its reason shows as an error status (``mts_nodes.foxglove_params``).
- Services: the Service Call panel calls the services under the namespace (enable, e-stop,
  tare, set target speed, lifecycle transitions), request and response in CDR with ros2msg
  schemas (``mts_nodes.foxglove_services``).
- ClientPublish: the Publish panel publishes messages (CDR) on topics under the namespace.
- Time (only with ``use_sim_time``): the server broadcasts the node's clock every
  ``time_period`` s of that clock, so the app's timeline follows simulated time in lockstep.

Parameters: ``port`` (default 8765; 0 = any free port, logged), ``host`` (default 127.0.0.1,
loopback only; the rig's operator sets 0.0.0.0 to serve the lab LAN, knowing the protocol has
no authentication), ``topics`` (regex searched in the absolute topic name), and
``discovery_period`` (s).
"""

from __future__ import annotations

import re
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

import foxglove
from foxglove.websocket import Capability, ServerListener, StatusLevel
from foxglove.websocket import Parameter as FoxParameter
from mts_core.bag.schema import DefinitionNotFoundError, ros2msg_definition
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.subscription import Subscription

from mts_nodes.foxglove_params import GraphParameters, to_python
from mts_nodes.foxglove_ros import RosSide
from mts_nodes.foxglove_services import ClientPublishers, GraphServices
from mts_nodes.framework import (
    Diagnostics,
    Param,
    ParameterError,
    Parameters,
    PolledReaders,
    adapted_qos,
    regex_check,
    run,
    uninterruptible,
)
from mts_nodes.framework import interface_class as message_class

DIAGNOSTICS_TOPIC = "/diagnostics"
ABSOLUTE_TOPICS = (DIAGNOSTICS_TOPIC, "/tf", "/tf_static")  # relayed from outside the namespace too


T = TypeVar("T")


def _fox_parameters(values: Mapping[str, Any]) -> list[Any]:
    """ROS parameter values (node/name -> ParameterValue) as the Foxglove client's, by name."""
    return [FoxParameter(n, value=to_python(v)) for n, v in sorted(values.items())]


def _host_reason(value: str) -> str | None:
    if not value.strip():
        return "host must be an address to bind, e.g. 127.0.0.1 (loopback) or 0.0.0.0 (all interfaces)"
    return None


PARAMS = [
    Param(
        "port",
        8765,
        "TCP port of the WebSocket server (0 = any free port, logged at start)",
        lo=0,
        hi=65535,
        read_only=True,
    ),
    Param(
        "host",
        "127.0.0.1",
        "address the WebSocket server binds: 127.0.0.1 = this machine only; 0.0.0.0 = every "
        "interface (the protocol has no authentication: set it consciously)",
        check=_host_reason,
        read_only=True,
    ),
    Param(
        "topics",
        ".*",
        "regular expression searched in each absolute topic name under the node's namespace "
        "(and /diagnostics, /tf, /tf_static); matching topics are relayed",
        check=regex_check("topics"),
    ),
    Param(
        "discovery_period",
        1.0,
        "s, period of the ROS graph scan for new or vanished topics",
        lo=0.05,
        hi=60.0,
    ),
    Param("poll_period", 0.01, "s between two passes over the watched topics' readers", lo=0.0005, hi=0.5),
    Param(
        "time_period",
        0.05,
        "s of the node's clock between two time broadcasts (Time capability, use_sim_time only)",
        lo=0.001,
        hi=10.0,
        read_only=True,
    ),
    Param(
        "service_timeout",
        5.0,
        "s a service call from the app waits for the ROS service's answer",
        lo=0.1,
        hi=120.0,
    ),
]


@dataclass
class _Relay:
    """One relayed topic: its Foxglove channel and, while watched, its raw ROS subscription."""

    topic: str
    type_name: str
    channel: foxglove.Channel
    subscription: Subscription | None = None
    messages: int = 0


class _Listener(ServerListener):
    """Foxglove server callbacks (called on the server's own threads).

    They only record who watches which channel and wake the executor, which then creates or
    destroys the ROS subscriptions on its own thread (rclpy entities are not touched here).
    """

    def __init__(self, wake: Any) -> None:
        self._lock = threading.Lock()
        self._watchers: dict[int, set[int]] = {}
        self._wake = wake

    def on_subscribe(self, client: Any, channel: Any) -> None:
        with self._lock:
            self._watchers.setdefault(int(channel.id), set()).add(int(client.id))
        self._wake.trigger()

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        with self._lock:
            watchers = self._watchers.get(int(channel.id))
            if watchers is not None:
                watchers.discard(int(client.id))
                if not watchers:
                    del self._watchers[int(channel.id)]
        self._wake.trigger()

    # --- ClientPublish capability (mts_nodes.foxglove_services) ----------------------------
    publishers: ClientPublishers | None = None

    def on_client_advertise(self, client: Any, channel: Any) -> None:
        if self.publishers is None:
            return
        try:
            reason = self.publishers.advertise(int(client.id), channel)
        except TimeoutError as e:
            reason = f"cannot publish on {channel.topic}: {e}"
        if reason is not None:
            self._status(reason, "Error")

    def on_client_unadvertise(self, client: Any, client_channel_id: int) -> None:
        if self.publishers is not None:
            self.publishers.unadvertise(int(client.id), int(client_channel_id))

    def on_message_data(self, client: Any, client_channel_id: int, data: bytes) -> None:
        if self.publishers is not None and not self.publishers.publish(
            int(client.id), int(client_channel_id), data
        ):
            self._status(f"message on client channel {client_channel_id}, which is not advertised", "Warning")

    # --- Parameters capability (mts_nodes.foxglove_params) ----------------------------------
    params: GraphParameters | None = None
    server: Any = None

    def on_get_parameters(
        self, client: Any, param_names: list[str], request_id: str | None = None
    ) -> list[Any]:
        values = self._ask_graph(lambda params: params.get(list(param_names)))
        return [] if values is None else _fox_parameters(values)

    def on_set_parameters(
        self, client: Any, parameters: list[Any], request_id: str | None = None
    ) -> list[Any]:
        result = self._ask_graph(lambda params: params.set({p.name: p.get_value() for p in parameters}))
        if result is None:
            return []
        after, refused = result
        for reason in refused:
            self._status(f"parameter not set: {reason}", "Error")
        return _fox_parameters(after)

    def _ask_graph(self, request: Callable[[GraphParameters], T]) -> T | None:
        """``request`` on the graph's parameters, or None: the Parameters capability is off,
        or the graph did not answer in time (said to the client as a warning status)."""
        if self.params is None:
            return None
        try:
            return request(self.params)
        except TimeoutError as e:
            self._status(str(e), "Warning")
            return None

    def _status(self, message: str, level: str) -> None:
        if self.server is not None:
            self.server.publish_status(message, getattr(StatusLevel, level))

    def watched(self) -> set[int]:
        with self._lock:
            return set(self._watchers)

    def clients(self) -> int:
        with self._lock:
            return len(set().union(*self._watchers.values())) if self._watchers else 0


class FoxgloveBridge(Node):
    def __init__(self) -> None:
        super().__init__("foxglove_bridge")
        self._stopped = False
        self.params = Parameters(self, PARAMS, on_change=self._on_change)
        self._topic_re = re.compile(self.params["topics"])
        self._relays: dict[str, _Relay] = {}
        self._unsupported: set[tuple[str, str]] = set()
        self._fox_context = foxglove.Context()
        self.diagnostics = Diagnostics(self)
        self._readers = PolledReaders(self, lambda: float(self.params["poll_period"]))
        self._wake = self.create_guard_condition(self._sync_subscriptions)
        self._listener = _Listener(self._wake)
        host, port = self.params["host"], self.params["port"]
        sim_time = bool(self.get_parameter("use_sim_time").value)
        capabilities = [Capability.Parameters, Capability.Services, Capability.ClientPublish]
        if sim_time:
            capabilities.append(Capability.Time)
        # from the server's start on, a stop signal waits until the node is built, so that
        # its safe stop closes the server (clients see the connection close)
        with uninterruptible():
            try:
                self._server: Any = foxglove.start_server(
                    name=f"mts {self.get_namespace()}",
                    host=host,
                    port=port,
                    context=self._fox_context,
                    server_listener=self._listener,
                    capabilities=capabilities,
                    supported_encodings=["cdr"],
                )
            except RuntimeError as e:
                raise ParameterError(f"cannot serve WebSocket on host {host} port {port}: {e}") from e
            self._ros = RosSide(self)
            self._listener.params = GraphParameters(self._ros)
            self._graph_services = GraphServices(
                self._ros, self._server, timeout=float(self.params["service_timeout"])
            )
            self._listener.publishers = ClientPublishers(self._ros)
            self._listener.server = self._server
            self._time_timer = (
                self.create_timer(self.params["time_period"], self._broadcast_time) if sim_time else None
            )
            self.port = int(self._server.port)
            self.url = f"ws://{host}:{self.port}"
            self.diagnostics.kv["url"] = self.url
            self.get_logger().info(f"Foxglove WebSocket server on {self.url}")
            self._discovery_timer = self.create_timer(self.params["discovery_period"], self.discover)
            self.discover()

    # --- parameters ------------------------------------------------------------------------
    def _on_change(self, changes: dict[str, Any]) -> str | None:
        if "topics" in changes:
            self._topic_re = re.compile(changes["topics"])  # checked by Param already
        if "service_timeout" in changes and hasattr(self, "_graph_services"):
            self._graph_services.timeout = float(changes["service_timeout"])
        if "discovery_period" in changes:
            self.destroy_timer(self._discovery_timer)
            self._discovery_timer = self.create_timer(changes["discovery_period"], self.discover)
        return None

    # --- discovery -------------------------------------------------------------------------
    def wanted(self, topic: str) -> bool:
        """True for a topic this bridge relays: under the namespace (or /diagnostics), matching."""
        ns = self.get_namespace().rstrip("/")
        inside = topic in ABSOLUTE_TOPICS or topic.startswith(ns + "/")
        return inside and self._topic_re.search(topic) is not None

    def discover(self) -> None:
        """Advertise new topics and close channels of topics gone, changed or unwanted."""
        if self._stopped:
            return
        graph: dict[str, str] = {}
        for topic, types in self.get_topic_names_and_types():
            if not self.wanted(topic):
                continue
            if len(types) != 1:
                self._skip(topic, "|".join(types), "the topic has more than one type")
                continue
            if self.count_publishers(topic) == 0:
                continue  # only our own (or other) subscriptions left: nothing to relay
            graph[topic] = types[0]
        for topic, relay in list(self._relays.items()):
            if graph.get(topic) != relay.type_name:
                self._close(relay)
        for topic, type_name in graph.items():
            if topic not in self._relays and (topic, type_name) not in self._unsupported:
                self._open(topic, type_name)
        for problem in self._graph_services.update(self.get_service_names_and_types()):
            self.diagnostics.count("unsupported_service")
            self.get_logger().warning(problem)
        self._sync_subscriptions()

    def _broadcast_time(self) -> None:
        self._server.broadcast_time(self.get_clock().now().nanoseconds)

    def _skip(self, topic: str, type_name: str, reason: str) -> None:
        if (topic, type_name) in self._unsupported:
            return
        self._unsupported.add((topic, type_name))
        self.diagnostics.count("unsupported_topic")
        self.get_logger().warning(f"not relaying {topic} ({type_name}): {reason}")

    def _open(self, topic: str, type_name: str) -> None:
        try:
            message_class(type_name)
            definition = ros2msg_definition(type_name)
        except (ImportError, AttributeError, ValueError, DefinitionNotFoundError) as e:
            self._skip(topic, type_name, f"its message type is not installed here ({e})")
            return
        schema = foxglove.Schema(name=type_name, encoding="ros2msg", data=definition.encode("utf-8"))
        channel = foxglove.Channel(
            topic,
            message_encoding="cdr",
            schema=schema,
            context=self._fox_context,
            metadata={"ros_type": type_name},
        )
        self._relays[topic] = _Relay(topic, type_name, channel)
        self.get_logger().info(f"advertising {topic} ({type_name})")

    def _close(self, relay: _Relay) -> None:
        if relay.subscription is not None:
            self._readers.remove(relay.subscription)
            relay.subscription = None
        relay.channel.close()
        del self._relays[relay.topic]
        self.get_logger().info(f"closed {relay.topic}")

    # --- subscriptions ---------------------------------------------------------------------
    def _qos(self, topic: str) -> QoSProfile:
        """A profile every current publisher of the topic can serve.

        RELIABLE only when every publisher is reliable; TRANSIENT_LOCAL (so a latched value
        shows at once) only when every publisher keeps one.
        """
        return adapted_qos([p.qos_profile for p in self.get_publishers_info_by_topic(topic)], depth=100)

    def _sync_subscriptions(self) -> None:
        """Subscribe to exactly the topics some client watches (runs on the executor thread)."""
        if self._stopped:
            return
        watched = self._listener.watched()
        for relay in self._relays.values():
            want = relay.channel.id() in watched
            if want and relay.subscription is None:
                relay.subscription = self._readers.add(
                    message_class(relay.type_name),
                    relay.topic,
                    self._qos(relay.topic),
                    self._relay_sink(relay),
                )
            elif not want and relay.subscription is not None:
                self._readers.remove(relay.subscription)
                relay.subscription = None
        kv = self.diagnostics.kv
        kv["channels"] = len(self._relays)
        kv["subscribed_topics"] = sum(r.subscription is not None for r in self._relays.values())
        kv["clients"] = self._listener.clients()
        kv["messages_relayed"] = sum(r.messages for r in self._relays.values())
        kv["services"] = len(self._graph_services.names())
        kv["service_calls"], kv["service_calls_failed"] = self._graph_services.counts()
        publishers = self._listener.publishers
        if publishers is not None:
            kv["client_topics"] = ",".join(publishers.topics())
            kv["client_messages"] = publishers.messages()

    def _relay_sink(self, relay: _Relay) -> Any:
        channel, clock = relay.channel, self.get_clock()

        def relay_message(data: bytes, _info: dict[str, int]) -> None:  # on the readers' thread
            channel.log(data, log_time=clock.now().nanoseconds)
            relay.messages += 1

        return relay_message

    # --- shutdown --------------------------------------------------------------------------
    def safe_stop(self) -> None:
        """Stop the WebSocket server (clients see the connection close) and drop the channels."""
        if self._stopped:
            return
        self._stopped = True
        self._server.stop()
        self._listener.params = None
        if self._listener.publishers is not None:
            self._listener.publishers.close()
            self._listener.publishers = None
        self._ros.destroy()
        for relay in list(self._relays.values()):
            self._close(relay)
        self._readers.close()
        self.get_logger().info("Foxglove WebSocket server stopped")

    def destroy_node(self) -> None:
        self.safe_stop()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    # the client-watch guard condition needs the wait-set executor (the EventsExecutor has
    # no guard conditions); the messages themselves are polled, not executed
    return run(FoxgloveBridge, args, executor_factory=SingleThreadedExecutor)


if __name__ == "__main__":
    raise SystemExit(main())
