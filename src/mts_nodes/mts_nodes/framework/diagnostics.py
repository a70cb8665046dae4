"""Diagnostic levels and the one DiagnosticStatus per node on /diagnostics."""

import threading
import time
from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from mts_nodes.framework import matching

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

    While the node's clock is a simulated one that has not moved yet (lockstep, the plant
    held), each status also carries the node's matching (:mod:`.matching`): what each of its
    publishers and subscriptions on the graph's topics has matched, the runner's evidence
    that no first sample will be lost. It is looked at every ``MATCH_POLL`` s and a status
    goes out at once when it changed, and every poll while an endpoint is unmatched and for
    ``MATCH_QUIET`` s after the last change; otherwise every ``MATCH_IDLE_POLL`` s it is
    looked at, published with the ``period`` statuses. The first /clock (the run has
    started) ends it for good: no cost in the run itself, and nothing outside lockstep.
    """

    MATCH_POLL = 0.05  # s, between looks at the matching while it changes or is incomplete
    MATCH_IDLE_POLL = 0.25  # s, between looks once it has been complete and unchanged a while
    MATCH_QUIET = 1.0  # s after the last change during which every look is published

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
        # lockstep: the matching, until the node's simulated clock first moves
        self._match: matching.Report | None = None
        self._match_changed = time.monotonic()  # s of its last change (the start is one)
        self._match_looked = 0.0  # monotonic s of the last look
        self._match_timer: Any = None
        if getattr(node.get_clock(), "ros_time_is_active", False):
            self._match = {}
            self._match_timer = node.create_timer(
                self.MATCH_POLL, self._poll_matching, clock=Clock(clock_type=ClockType.STEADY_TIME)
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
            match = self._match
        if match is not None:
            values += [KeyValue(key=k, value=v) for k, v in matching.to_values(match).items()]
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

    # --- matching (lockstep start-up) ----------------------------------------------------
    @property
    def reports_matching(self) -> bool:
        return self._match is not None

    def _started(self) -> bool:
        """The node's simulated clock has moved: the plant was released."""
        return bool(self._node.get_clock().now().nanoseconds > 0)

    def _look(self) -> bool:
        """Look at the matching again (None once the run has started); True when it changed."""
        if self._match is None:
            return False
        if self._started():
            with self._lock:
                self._match = None  # for good; the poll's timer goes at its next tick
            return False
        now = time.monotonic()
        self._match_looked = now
        fresh = matching.report(self._node)
        with self._lock:
            changed = fresh != self._match
            self._match = fresh
        if changed:
            self._match_changed = now
        return changed

    def _unsettled(self, now: float) -> bool:
        """An endpoint is unmatched, or the matching changed within MATCH_QUIET s."""
        match = self._match
        return match is not None and (
            not matching.all_matched(match) or now - self._match_changed < self.MATCH_QUIET
        )

    def _poll_matching(self) -> None:
        now = time.monotonic()
        if (
            self._match is not None
            and not self._unsettled(now)
            and now - self._match_looked < self.MATCH_IDLE_POLL
        ):
            return
        changed = self._look()
        if self._match is None:
            if self._match_timer is not None:
                self._match_timer.cancel()
                self._node.destroy_timer(self._match_timer)
                self._match_timer = None
            return
        if changed or self._unsettled(now):
            self._send()

    def publish(self) -> None:
        if self._match is not None and time.monotonic() - self._match_looked > 0.5 * self.MATCH_POLL:
            self._look()
        self._send()

    def _send(self) -> None:
        msg = DiagnosticArray()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        msg.status = [self.status()]
        try:
            self._pub.publish(msg)
        except Exception:  # context already shut down at exit
            pass
