"""The Services and ClientPublish capabilities of foxglove_bridge.

Services: every ROS service under the bridge's namespace (the parameter and type-description
services aside: the Parameters capability covers those) is advertised to Foxglove under its
own name and type, with the request and response definitions as ``ros2msg`` schemas and
``cdr`` encoding, as Foxglove's ROS 2 bridge does. The app's Service Call panel encodes the
request; the bridge calls the ROS service and returns the response's CDR bytes, or fails the
call with the reason (no such service any more, no answer within ``timeout`` s).

ClientPublish: a channel a client advertises (the app's Publish panel) becomes a ROS
publisher of that type on that topic, for topics under the bridge's namespace only and in
``cdr`` only; its messages are published as they come, byte for byte. A refused advertisement
is answered with an error status naming the reason. The publishers go when the client
unadvertises or disconnects. A client that goes silent leaves the motor to the stepper
driver's command watchdog, as any other commander does.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Any

import foxglove
from foxglove.websocket import MessageSchema, Service, ServiceRequest, ServiceSchema
from mts_core.bag.schema import DefinitionNotFoundError, ros2srv_definitions
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message

from mts_nodes.foxglove_ros import RosSide
from mts_nodes.framework import interface_class

# what rclcpp and rclpy add to every node; offered to the app through other capabilities
HIDDEN_SERVICE_SUFFIXES = (
    "/describe_parameters",
    "/get_parameter_types",
    "/get_parameters",
    "/list_parameters",
    "/set_parameters",
    "/set_parameters_atomically",
    "/get_type_description",
)
ENCODING = "cdr"


def service_schema(type_name: str) -> ServiceSchema:
    """The Foxglove schema of a ROS service type: request and response as ros2msg, in cdr."""
    request, response = ros2srv_definitions(type_name)

    def part(suffix: str, text: str) -> MessageSchema:
        schema = foxglove.Schema(name=f"{type_name}_{suffix}", encoding="ros2msg", data=text.encode("utf-8"))
        return MessageSchema(encoding=ENCODING, schema=schema)

    return ServiceSchema(type_name, request=part("Request", request), response=part("Response", response))


@dataclass
class _Offered:
    type_name: str
    srv_class: Any
    client: Any = None
    calls: int = 0
    failed: int = 0


class GraphServices:
    """Offers the graph's services to the Foxglove server; :meth:`update` follows the graph."""

    def __init__(self, ros: RosSide, server: Any, timeout: float = 5.0) -> None:
        self._ros = ros
        self._server = server
        self.timeout = timeout
        self._offered: dict[str, _Offered] = {}
        self._skipped: set[tuple[str, str]] = set()
        self._lock = threading.Lock()

    def wanted(self, name: str, types: list[str]) -> bool:
        return (
            self._ros.inside(name)
            and not self._ros.is_own(name)
            and len(types) == 1
            and not name.endswith(HIDDEN_SERVICE_SUFFIXES)
        )

    def update(self, names_and_types: list[tuple[str, list[str]]]) -> list[str]:
        """Advertise new services, remove those gone; returns the problems of services that
        cannot be offered (each reported once)."""
        graph = {n: t[0] for n, t in names_and_types if self.wanted(n, t)}
        problems: list[str] = []
        with self._lock:
            gone = [n for n, o in self._offered.items() if graph.get(n) != o.type_name]
            for n in gone:
                self._drop(n)
            if gone:
                self._server.remove_services(gone)
            fresh: list[Service] = []
            for name, type_name in sorted(graph.items()):
                if name in self._offered or (name, type_name) in self._skipped:
                    continue
                try:
                    srv_class = interface_class(type_name)
                    schema = service_schema(type_name)
                except (ImportError, AttributeError, ValueError, DefinitionNotFoundError) as e:
                    self._skipped.add((name, type_name))
                    problems.append(
                        f"not offering service {name} ({type_name}): its type is not installed here ({e})"
                    )
                    continue
                self._offered[name] = _Offered(type_name, srv_class)
                fresh.append(Service(name, schema=schema, handler=self._handler(name)))
            if fresh:
                self._server.add_services(fresh)
        return problems

    def _drop(self, name: str) -> None:
        offered = self._offered.pop(name)
        if offered.client is not None:
            client = offered.client
            self._ros.run(lambda: self._ros.node.destroy_client(client))

    def names(self) -> list[str]:
        with self._lock:
            return sorted(self._offered)

    def counts(self) -> tuple[int, int]:
        """(calls answered, calls failed) over every offered service."""
        with self._lock:
            return sum(o.calls for o in self._offered.values()), sum(o.failed for o in self._offered.values())

    def _handler(self, name: str) -> Any:
        def handle(request: ServiceRequest) -> bytes:  # on a server thread
            with self._lock:
                offered = self._offered.get(name)
            if offered is None:
                raise RuntimeError(f"service {name} is no longer offered")
            try:
                return self._call(name, offered, request)
            except Exception:
                offered.failed += 1
                raise

        return handle

    def _call(self, name: str, offered: _Offered, request: ServiceRequest) -> bytes:
        if request.encoding != ENCODING:
            raise ValueError(f"{name}: request encoding {request.encoding!r}; this bridge takes {ENCODING}")
        try:
            msg = deserialize_message(bytes(request.payload), offered.srv_class.Request)
        except Exception as e:  # rclpy raises its own error types on bad CDR
            raise ValueError(f"{name}: the request is not a CDR {offered.type_name} request ({e})") from e

        def start() -> Any:
            if offered.client is None:
                offered.client = self._ros.node.create_client(offered.srv_class, name)
            if not offered.client.service_is_ready():
                return None
            return offered.client.call_async(msg)

        deadline = time.monotonic() + self.timeout
        future = self._ros.run(start)
        while future is None and time.monotonic() < deadline:  # a client discovers its server first
            time.sleep(0.02)
            future = self._ros.run(start)
        if future is None:
            raise TimeoutError(f"{name}: no server answers this service")
        got = RosSide.wait({"r": future}, deadline)
        if "r" not in got:
            raise TimeoutError(f"{name}: no answer within {self.timeout:g} s")
        offered.calls += 1
        return bytes(serialize_message(got["r"]))


@dataclass
class _Publication:
    topic: str
    type_name: str
    publisher: Any
    messages: int = 0


class ClientPublishers:
    """ROS publishers for the channels clients advertise."""

    def __init__(self, ros: RosSide) -> None:
        self._ros = ros
        self._pubs: dict[tuple[int, int], _Publication] = {}
        self._lock = threading.Lock()

    def advertise(self, client_id: int, channel: Any) -> str | None:
        """Create the channel's publisher; the reason when it is refused."""
        topic = str(channel.topic)
        type_name = str(channel.schema_name or "")
        if not topic.startswith("/"):
            topic = f"{self._ros.namespace}/{topic}"
        if channel.encoding != ENCODING:
            return f"cannot publish on {topic}: encoding {channel.encoding!r}; this bridge takes {ENCODING}"
        if not self._ros.inside(topic):
            return f"cannot publish on {topic}: only topics under {self._ros.namespace}/ may be published"
        try:
            msg_class = interface_class(type_name)
            if "/srv/" in type_name:
                raise ValueError("a service type is not a message type")
        except (ImportError, AttributeError, ValueError) as e:
            return f"cannot publish on {topic}: message type {type_name!r} is not installed here ({e})"
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        publisher = self._ros.run(lambda: self._ros.node.create_publisher(msg_class, topic, qos))
        with self._lock:
            old = self._pubs.pop((client_id, int(channel.id)), None)
            self._pubs[(client_id, int(channel.id))] = _Publication(topic, type_name, publisher)
        if old is not None:
            self._destroy(old)
        return None

    def unadvertise(self, client_id: int, channel_id: int) -> None:
        with self._lock:
            pub = self._pubs.pop((client_id, channel_id), None)
        if pub is not None:
            self._destroy(pub)

    def _destroy(self, pub: _Publication) -> None:
        self._ros.run(lambda: self._ros.node.destroy_publisher(pub.publisher))

    def publish(self, client_id: int, channel_id: int, data: bytes) -> bool:
        """Publish one client message (its CDR bytes as they came); False for an unknown channel."""
        with self._lock:
            pub = self._pubs.get((client_id, channel_id))
        if pub is None:
            return False
        pub.publisher.publish(bytes(data))
        pub.messages += 1
        return True

    def topics(self) -> list[str]:
        with self._lock:
            return sorted({p.topic for p in self._pubs.values()})

    def messages(self) -> int:
        with self._lock:
            return sum(p.messages for p in self._pubs.values())

    def close(self) -> None:
        with self._lock:
            pubs, self._pubs = list(self._pubs.values()), {}
        for p in pubs:
            self._destroy(p)
