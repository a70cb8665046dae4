"""Diagnostic levels and the one DiagnosticStatus per node on /diagnostics."""

import threading
from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

OK = 0
WARN = 1
ERROR = 2
STALE = 3


def _level(level: int | bytes) -> int:
    return level[0] if isinstance(level, (bytes, bytearray)) else int(level)


# --- Diagnostics ---------------------------------------------------------------------------
class Diagnostics:
    """Publishes one DiagnosticStatus for the node on /diagnostics at a fixed rate.

    ``count(name)`` counts dropped/invalid inputs; any count that grew since the last
    publication raises the level to WARN with a message naming it. ``set(level, message)``
    sets the node's own condition (e.g. watchdog tripped); ``kv`` holds extra values.
    ``refresh``, when given, returns values computed only when a status is published
    (statistics a hot path should not recompute per sample); they update ``kv``.
    """

    def __init__(
        self,
        node: Node,
        period: float = 1.0,
        hardware_id: str = "",
        refresh: Callable[[], dict[str, Any]] | None = None,
    ) -> None:
        self._node = node
        self._refresh = refresh
        self._pub = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.level = OK
        self.message = "ok"
        self.kv: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        self._reported: dict[str, int] = {}
        self.hardware_id = hardware_id
        self._lock = threading.Lock()
        # wall clock: diagnostics keep coming when a lockstep clock stalls
        self._timer = node.create_timer(period, self.publish, clock=Clock(clock_type=ClockType.STEADY_TIME))
        # one status as soon as the node spins: its constructor (subscriptions included) is done,
        # which is what `mts launch` waits for before it starts a lockstep plant
        self._first = node.create_timer(
            0.02, self._publish_first, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )

    def set(self, level: int | bytes, message: str) -> None:
        with self._lock:
            self.level = _level(level)
            self.message = message

    def count(self, name: str, n: int = 1) -> None:
        with self._lock:
            self.counts[name] = self.counts.get(name, 0) + n

    def status(self) -> DiagnosticStatus:
        if self._refresh is not None:
            fresh = self._refresh()
            with self._lock:
                self.kv.update(fresh)
        with self._lock:
            level, message = _level(self.level), self.message
            grown = [k for k, v in self.counts.items() if v > self._reported.get(k, 0)]
            if grown and level == OK:
                level = WARN
                message = "dropped input: " + ", ".join(f"{k} ({self.counts[k]} total)" for k in grown)
            self._reported = dict(self.counts)
            values = [KeyValue(key=k, value=str(v)) for k, v in self.kv.items()]
            values += [KeyValue(key=f"dropped.{k}", value=str(v)) for k, v in self.counts.items()]
        return DiagnosticStatus(
            level=bytes([level]),
            name=f"{self._node.get_namespace().rstrip('/')}/{self._node.get_name()}",
            message=message,
            hardware_id=self.hardware_id,
            values=values,
        )

    def _publish_first(self) -> None:
        self._first.cancel()
        self._node.destroy_timer(self._first)
        self.publish()

    def publish(self) -> None:
        msg = DiagnosticArray()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        msg.status = [self.status()]
        try:
            self._pub.publish(msg)
        except Exception:  # context already shut down at exit
            pass
