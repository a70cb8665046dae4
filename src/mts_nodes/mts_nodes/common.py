"""What every mts node shares: validated parameters, QoS profiles, diagnostics, and main().

Nodes are thin adapters around mts_core. This module is the one place that knows how a
parameter is declared and refused, how diagnostics are published, and how a node process
starts and stops (including the safe-stop hook that runs on SIGINT/SIGTERM *before* the
context is shut down, so a driver can still disable its output and say so).
"""

from __future__ import annotations

import gc
import math
import re
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

# --- QoS -----------------------------------------------------------------------------------
# Device samples, state and commands are all RELIABLE on this rig: on loopback and a lab LAN
# the cost is small, and lockstep simulation must never lose a sample (a lost sample would
# stall the plant). KEEP_LAST deep enough to ride out a scheduling hiccup at 1 kHz.
SAMPLE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=2000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
COMMAND_QOS = SAMPLE_QOS
STATE_QOS = SAMPLE_QOS
# Latched configuration-like topics (e.g. the last state after a node stops).
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def adapted_qos(offered: list[QoSProfile], depth: int = 10000) -> QoSProfile:
    """Subscription QoS compatible with every offer (rosbag2's adapt_request_to_offers):
    RELIABLE only if every publisher is, TRANSIENT_LOCAL only if every publisher keeps one."""
    reliable = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    latched = bool(offered) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


# Levels as ints (DiagnosticStatus.OK etc. are 1-byte ``bytes`` in Jazzy's Python API).
OK = 0
WARN = 1
ERROR = 2
STALE = 3


def _level(level: int | bytes) -> int:
    return level[0] if isinstance(level, (bytes, bytearray)) else int(level)


# --- Parameters ----------------------------------------------------------------------------
@dataclass
class Param:
    """One declared parameter: default, description with unit, range, and optional checks.

    ``lo``/``hi`` become the descriptor's range (inclusive; ROS refuses values outside it on
    its own). ``choices`` restricts a string; ``check`` returns a reason string when a value
    is refused, or None. ``read_only`` is for hardware constants fixed at start-up.
    """

    name: str
    default: Any
    description: str
    lo: float | None = None
    hi: float | None = None
    choices: Sequence[str] | None = None
    check: Callable[[Any], str | None] | None = None
    read_only: bool = False
    dynamic_typing: bool = False
    extra: dict[str, Any] = field(default_factory=dict)

    def descriptor(self) -> ParameterDescriptor:
        desc = self.description
        if self.choices:
            desc += f" (one of: {', '.join(self.choices)})"
        d = ParameterDescriptor(
            description=desc, read_only=self.read_only, dynamic_typing=self.dynamic_typing
        )
        if self.lo is not None or self.hi is not None:
            lo = -math.inf if self.lo is None else self.lo
            hi = math.inf if self.hi is None else self.hi
            if isinstance(self.default, bool):
                pass
            elif isinstance(self.default, int):
                d.integer_range = [
                    IntegerRange(from_value=int(max(lo, -(2**62))), to_value=int(min(hi, 2**62)), step=0)
                ]
            elif isinstance(self.default, float):
                d.floating_point_range = [
                    FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)
                ]
        return d

    def validate(self, value: Any) -> str | None:
        """Reason the value is refused, or None. Also enforced for the initial value."""
        if isinstance(value, float) and not math.isfinite(value):
            return f"{self.name} must be finite, got {value}"
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if self.lo is not None and value < self.lo:
                return f"{self.name} = {value} is below its minimum {self.lo}"
            if self.hi is not None and value > self.hi:
                return f"{self.name} = {value} is above its maximum {self.hi}"
        if self.choices is not None and value not in self.choices:
            return f"{self.name} = {value!r} is not one of {', '.join(self.choices)}"
        if self.check is not None:
            return self.check(value)
        return None


def regex_check(name: str) -> Callable[[Any], str | None]:
    """A ``Param`` check: the value must compile as a regular expression."""

    def check(value: Any) -> str | None:
        try:
            re.compile(value)
        except re.error as e:
            return f"{name} = {value!r} is not a valid regular expression: {e}"
        return None

    return check


def _declare_reason(p: Param, e: Exception) -> str:
    if isinstance(e, InvalidParameterTypeException):
        return f"{p.name} must be of type {type(p.default).__name__} ({e})"
    return f"{p.name}: {e}"


class ParameterError(ValueError):
    """A node's start-up parameter is invalid; the process exits naming it and its limit."""


# Node-level parameters no node may change at runtime, with the reason given on refusal.
START_ONLY = {
    "use_sim_time": "use_sim_time can only be set at start (-p use_sim_time:=...): the node's "
    "timers, watchdogs and stamp checks run on the clock it picked then",
}


class Parameters:
    """Declares a node's parameters and guards every later change.

    A change is applied only if every parameter in the request passes its checks (and the
    node's own ``on_change`` hook accepts it); otherwise the whole request is refused with a
    reason and the old values are kept. Values are available as attributes of ``.values``.
    The node-level parameters in ``start_only`` (default START_ONLY: use_sim_time) are
    refused at runtime with their reason.
    """

    def __init__(
        self,
        node: Node,
        params: Sequence[Param],
        on_change: Callable[[dict[str, Any]], str | None] | None = None,
        start_only: dict[str, str] | None = None,
    ) -> None:
        self._node = node
        self._specs = {p.name: p for p in params}
        self._on_change = on_change
        self._start_only = START_ONLY if start_only is None else start_only
        self.values: dict[str, Any] = {}
        for p in params:
            try:
                node.declare_parameter(p.name, p.default, p.descriptor())
            except (InvalidParameterValueException, InvalidParameterTypeException) as e:
                # the start-up value (-p, a params file) is out of the declared range or of
                # the wrong type: refused like any other bad start-up parameter
                given = getattr(node, "_parameter_overrides", {}).get(p.name)
                value = given.value if given is not None else None
                reason = p.validate(value) if isinstance(e, InvalidParameterValueException) else None
                raise ParameterError(f"{node.get_name()}: {reason or _declare_reason(p, e)}") from None
            value = node.get_parameter(p.name).value
            reason = p.validate(value)
            if reason is not None:
                raise ParameterError(f"{node.get_name()}: {reason}")
            self.values[p.name] = value
        node.add_on_set_parameters_callback(self._on_set)

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        changes: dict[str, Any] = {}
        for param in params:
            spec = self._specs.get(param.name)
            if spec is None:
                if param.name in self._start_only:
                    return SetParametersResult(successful=False, reason=self._start_only[param.name])
                continue  # other node-level parameters
            value = param.value
            if param.type_ == Parameter.Type.NOT_SET:
                return SetParametersResult(successful=False, reason=f"{param.name} cannot be undeclared")
            expected = type(spec.default)
            if not spec.dynamic_typing and not isinstance(value, expected):
                if expected is float and isinstance(value, int) and not isinstance(value, bool):
                    value = float(value)
                else:
                    return SetParametersResult(
                        successful=False,
                        reason=f"{param.name} must be of type {expected.__name__}, got {type(value).__name__}",
                    )
            reason = spec.validate(value)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
            changes[param.name] = value
        if changes and self._on_change is not None:
            reason = self._on_change(changes)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        self.values.update(changes)
        return SetParametersResult(successful=True)


def param_type_name(t: int) -> str:
    return {
        ParameterType.PARAMETER_BOOL: "bool",
        ParameterType.PARAMETER_INTEGER: "int",
        ParameterType.PARAMETER_DOUBLE: "float",
        ParameterType.PARAMETER_STRING: "str",
    }.get(t, str(t))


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


# --- Values --------------------------------------------------------------------------------
def finite(*values: float) -> bool:
    """True when every value is a finite float (NaN and inf are sensor faults here)."""
    return all(math.isfinite(v) for v in values)


# s: a stamp further than this from the node's clock, ahead or behind, is not a measurement of
# now (a wrong clock, a corrupt or hostile message). Wide enough for a lockstep graph whose
# /clock runs up to clock_period (<= 1 s) behind the sample stamps.
STAMP_HORIZON = 2.0
# s (wall): a stream whose every sample has been "backwards" this long is taken up again.
RESYNC_AFTER = 0.5


class InputGate:
    """One input topic's guard. A sample is dropped and counted on the node's diagnostics when

    * its values are not all finite (``nonfinite``);
    * with ``clock`` (the node's rclpy Clock, or a function giving now in s): its stamp t (s)
      is more than ``horizon`` from the clock's now, far future or far past (``far``; default
      name: ``backwards`` with "backwards" replaced by "far"). Skipped while the clock reads 0
      (sim time before the first /clock). Such a stamp never becomes ``last_t``;
    * its stamp is earlier than the last one accepted (``backwards``). A stream that stays
      backwards, every sample dropped so for ``resync_after`` wall seconds, is taken up
      again at its current stamp (counted ``resync``, default "backwards" -> "resync"): a
      stamp accepted a little ahead cannot hold the input off for longer than that.

    ``last_t`` is the newest accepted stamp."""

    def __init__(
        self,
        diag: Diagnostics,
        nonfinite: str,
        backwards: str,
        far: str = "",
        resync: str = "",
        clock: Clock | Callable[[], float] | None = None,
        horizon: float = STAMP_HORIZON,
        resync_after: float = RESYNC_AFTER,
    ) -> None:
        self.diag = diag
        self.nonfinite = nonfinite
        self.backwards = backwards
        self.far = far or backwards.replace("backwards", "far")
        self.resync = resync or backwards.replace("backwards", "resync")
        self.clock = clock
        self.horizon = horizon
        self.resync_after = resync_after
        self.last_t = -math.inf
        self._backwards_since: float | None = None  # monotonic s of the first drop in a row

    def off_clock(self, t: float) -> bool:
        """True when stamp t (s) is more than ``horizon`` from the clock's now."""
        if self.clock is None:
            return False
        now = self.clock.now().nanoseconds * 1e-9 if isinstance(self.clock, Clock) else self.clock()
        return now != 0 and abs(t - now) > self.horizon

    def accept(self, t: float, *values: float) -> bool:
        if not finite(t, *values):
            self.diag.count(self.nonfinite)
            return False
        if self.off_clock(t):
            self.diag.count(self.far)
            return False
        if t < self.last_t:
            now = time.monotonic()
            if self._backwards_since is None:
                self._backwards_since = now
            if now - self._backwards_since < self.resync_after:
                self.diag.count(self.backwards)
                return False
            self.diag.count(self.resync)
        self._backwards_since = None
        self.last_t = t
        return True

    def reset(self) -> None:
        """Forget the last stamp (a restart: the next finite, on-clock sample is accepted)."""
        self.last_t = -math.inf
        self._backwards_since = None


def stamp_to_sec(stamp: Any) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def sec_to_stamp(t: float) -> Time:
    """Seconds (float) to builtin_interfaces/Time, nanoseconds rounded."""
    sec = math.floor(t)
    nsec = int(round((t - sec) * 1e9))
    if nsec >= 1_000_000_000:
        sec += 1
        nsec -= 1_000_000_000
    return Time(sec=int(sec), nanosec=nsec)


# --- Lifecycle ------------------------------------------------------------------------------
def answer_invalid_transitions(node: LifecycleNode) -> None:
    """rclpy's lifecycle change_state service raises on a transition the current state does
    not have (a retried or out-of-order request): the caller got no reply and the node logged
    a traceback. Wrap it so such a request is answered success=false, the reason logged."""
    from lifecycle_msgs.srv import ChangeState

    for srv in node.services:
        if srv.srv_type is not ChangeState:
            continue
        inner = srv.callback

        def change_state(req: Any, resp: Any, inner: Callable[[Any, Any], Any] = inner) -> Any:
            try:
                return inner(req, resp)
            except RCLError as e:
                label = getattr(node, "_stage", "?")
                node.get_logger().warning(
                    f"lifecycle transition {req.transition.id} {req.transition.label!r} refused in "
                    f"state {label}: {str(e).splitlines()[0]}"
                )
                resp.success = False
                return resp

        srv.callback = change_state


# --- Sensor drivers -------------------------------------------------------------------------
class SensorDriver(LifecycleNode):
    """The lifecycle the sensor drivers share (encoder_reader, load_cell_reader).

    The ``sim`` backend answers the plant's samples (a subscription made on activate); a
    hardware backend polls its devices on a timer at ``rate``. Deactivating stops either;
    cleaning up also closes the devices. Parameters in ``device_params`` change only while
    unconfigured. A subclass sets ``params`` and ``diag``, and provides ``_on_sim``,
    ``_on_poll`` and ``_close_devices``; its ``on_activate`` resets what it needs and ends
    with ``_start_input``; it may extend ``_stop``."""

    device_params: frozenset[str] = frozenset()

    def __init__(self, name: str) -> None:
        super().__init__(name)
        answer_invalid_transitions(self)
        self._stage = "unconfigured"
        self._sub: Any = None
        self._timer: Any = None
        self._read_errors: int = 0
        self.params: Parameters
        self.diag: Diagnostics

    def _on_change(self, changes: dict[str, Any]) -> str | None:
        fixed = sorted(set(changes) & self.device_params)
        if fixed and self._stage != "unconfigured":
            return f"{', '.join(fixed)} can only change while unconfigured (cleanup first); node is {self._stage}"
        return None

    def _on_sim(self, msg: Any) -> None:
        raise NotImplementedError

    def _on_clock(self, t: float) -> bool:
        """A sim sample's stamp t (s) is within STAMP_HORIZON of the node's clock; if not, it
        is dropped and counted (``far_stamp``): one far-future sample would otherwise make
        every later one "backwards" for good."""
        if not hasattr(self, "_clock_gate"):
            self._clock_gate = InputGate(self.diag, "nonfinite_stamp", "backwards", far="far_stamp",
                                         clock=self.get_clock())  # fmt: skip
        if self._clock_gate.off_clock(t):
            self.diag.count(self._clock_gate.far)
            return False
        return True

    def _on_poll(self) -> None:
        raise NotImplementedError

    def _close_devices(self) -> None:
        raise NotImplementedError

    def _start_input(self, msg_type: Any, topic: str) -> TransitionCallbackReturn:
        self._read_errors = 0
        if self.params["backend"] == "sim":
            self._sub = self.create_subscription(msg_type, topic, self._on_sim, SAMPLE_QOS)
        else:
            self._timer = self.create_timer(1.0 / self.params["rate"], self._on_poll)
        self._stage = "active"
        self.diag.set(OK, "active")
        return TransitionCallbackReturn.SUCCESS

    def _stop(self) -> None:
        if self._sub is not None:
            self.destroy_subscription(self._sub)
            self._sub = None
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop()
        self._stage = "inactive"
        self.diag.set(OK, "inactive")
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop()
        self._close_devices()
        self._stage = "unconfigured"
        self.diag.set(OK, "unconfigured")
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.on_cleanup(state)
        self._stage = "finalized"
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self.on_cleanup(state)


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


# --- Services that wait -------------------------------------------------------------------
class WaitingServices:
    """Services whose callbacks block until the node's own callbacks deliver something (a
    tare waits for its samples). They live on a small companion node, ``<node>_services``
    in the node's namespace, spun by its own executor on a daemon thread, so the node itself
    keeps the single-threaded EventsExecutor of :func:`run` (a multi-threaded executor would
    cost every sample several times the CPU) and goes on receiving while a service waits.
    Service names are resolved as the node's own would be: in its namespace, and a private
    name (``~/tare``) under the node's own name, not the companion's."""

    def __init__(self, node: Node) -> None:
        self._owner = node.get_fully_qualified_name()
        self._node = companion_node(node, "services")
        self._executor = SingleThreadedExecutor(context=node.context)
        self._executor.add_node(self._node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name="waiting-services", daemon=True)
        self._thread.start()

    def create_service(self, srv_type: Any, name: str, callback: Callable[[Any, Any], Any]) -> Any:
        if name.startswith("~/"):
            name = self._owner + name[1:]
        return self._node.create_service(srv_type, name, callback)

    def _spin(self) -> None:
        while not self._stop.is_set() and self._node.context.ok():
            try:
                self._executor.spin_once(timeout_sec=0.1)
            except (ExternalShutdownException, rclpy.executors.ShutdownException):
                return

    def destroy(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._executor.remove_node(self._node)
        self._node.destroy_node()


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


# --- main() --------------------------------------------------------------------------------
class _Exit:
    """An exit a node asked for (``exit_process``), which ``run_nodes`` carries out."""

    code: int | None = None


def exit_process(code: int, reason: str) -> None:
    """End this node process with exit status ``code``, from any thread: ``reason`` goes to
    stderr at once (the launcher shows it), then the spin loop stops and the nodes' safe
    stops run as on SIGINT. For a failure the node cannot carry on after (its recorder
    cannot write), where staying up would only look healthy."""
    print(f"error: {reason}", file=sys.stderr, flush=True)
    _Exit.code = code


class _Stop:
    def __init__(self) -> None:
        self.requested = False
        self.signum = 0

    def __call__(self, signum: int, _frame: Any) -> None:
        self.requested = True
        self.signum = signum


def default_executor() -> Any:
    """The executor a node process spins: rclpy's EventsExecutor when available (it costs a
    fraction of the CPU per callback of the wait-set executors, which matters in a lockstep
    graph where every sample crosses five processes), else SingleThreadedExecutor.
    ``MTS_EXECUTOR=single`` forces the latter. The EventsExecutor is only ever driven with
    ``spin_once`` (its ``spin()`` is unreliable in this rclpy: ENVIRONMENT.md)."""
    import os

    if os.environ.get("MTS_EXECUTOR", "events") != "single":
        try:
            from rclpy.experimental import EventsExecutor

            return EventsExecutor()
        except Exception:  # not built into this rclpy
            pass
    return SingleThreadedExecutor()


def run(
    node_factory: Callable[[], Node],
    args: list[str] | None = None,
    executor_factory: Callable[[], Any] = default_executor,
) -> int:
    """Run one node in its own process until SIGINT/SIGTERM or shutdown (see run_nodes)."""
    return run_nodes([node_factory], args, executor_factory)


SCHED_ENV = "MTS_SCHED_FIFO"  # real-time priority (1-99) the launcher asks a process to run at


def apply_realtime_scheduling(environ: Mapping[str, str] | None = None) -> str:
    """Put this process under SCHED_FIFO at the priority ``MTS_SCHED_FIFO`` names, before
    any thread exists (DDS's threads, created by rclpy.init, inherit it). A loop process
    then wakes within microseconds of its message however busy the machine's ordinary
    processes keep the cores. Where the OS refuses (no root or CAP_SYS_NICE, an RLIMIT_RTPRIO
    of 0, a container without the capability) the process runs under the normal scheduler
    and says so once on stderr: the graph works, only its latency under load is worse.
    The kernel's real-time throttling (sched_rt_runtime_us, 95 % by default) still leaves
    ordinary processes their share. Returns what was done, for the log."""
    import os

    value = (environ if environ is not None else os.environ).get(SCHED_ENV, "").strip()
    if not value:
        return ""
    try:
        priority = int(value)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (ValueError, OSError, AttributeError) as e:
        reason = getattr(e, "strerror", None) or str(e)
        print(
            f"warning: SCHED_FIFO priority {value} refused ({reason}): running under the normal "
            "scheduler (grant CAP_SYS_NICE or an rtprio limit to get real-time scheduling)",
            file=sys.stderr,
            flush=True,
        )
        return "normal scheduler"
    # and no page fault in the loop: memory mapped now and later stays resident
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        locked = libc.mlockall(1 | 2) == 0  # MCL_CURRENT | MCL_FUTURE
    except (OSError, AttributeError):
        locked = False
    return f"SCHED_FIFO {priority}" + (", memory locked" if locked else "")


def wait_until_delivered(nodes: Sequence[Node], budget: float = 5.0) -> bool:
    """Wait (at most ``budget`` s in all) until every reliable reader has acknowledged
    everything these nodes published. A process that exits sooner takes with it the samples
    a lagging reader has not fetched yet (DDS resends a lost sample from the writer's
    history, which ends with the writer): on a loaded machine the recorder, stopped last,
    would miss the run's last second. True when everything was delivered in time."""
    from rclpy.duration import Duration

    end = time.monotonic() + budget
    done = True
    for node in nodes:
        for pub in list(node.publishers):
            if pub.qos_profile.reliability != ReliabilityPolicy.RELIABLE:
                continue
            left = end - time.monotonic()
            try:
                ok = left > 0 and pub.wait_for_all_acked(Duration(seconds=left))
            except Exception:  # a publisher already destroyed
                continue
            done = done and bool(ok)
    return done


def run_nodes(
    node_factories: Sequence[Callable[[], Node]],
    args: list[str] | None = None,
    executor_factory: Callable[[], Any] = default_executor,
) -> int:
    """Run nodes in this process, on one executor, until SIGINT/SIGTERM or shutdown.

    On a stop signal each node's ``safe_stop()`` (if it has one) runs while the context is
    still alive (a driver disables its output and publishes that), then the nodes are
    destroyed in reverse order and the context shut down. A ParameterError at start-up
    exits with status 2 and the reason on stderr. ``MTS_SCHED_FIFO`` in the environment
    asks for real-time scheduling (``apply_realtime_scheduling``).
    """
    apply_realtime_scheduling()
    rclpy.init(args=args if args is not None else sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    stop = _Stop()
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    nodes: list[Node] = []
    try:
        try:
            for factory in node_factories:
                nodes.append(factory())
        except ParameterError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        executor = executor_factory()
        for node in nodes:
            executor.add_node(node)
        # what start-up allocated (modules, numba, the plant) lives as long as the process:
        # keep it out of the collector, whose full passes would otherwise walk all of it
        # between two samples
        gc.collect()
        gc.freeze()
        while rclpy.ok() and not stop.requested and _Exit.code is None:
            try:
                executor.spin_once(timeout_sec=0.05)
            except RCLError as e:
                # rclpy's lifecycle service raises on a transition the state machine does
                # not have (a duplicate request): refuse it, do not let it end the process
                if "lifecycle" not in str(e):
                    raise
                print(f"error: lifecycle request refused: {e}", file=sys.stderr)
        stopped = False
        for node in nodes:
            safe_stop = getattr(node, "safe_stop", None)
            if callable(safe_stop) and rclpy.ok():
                safe_stop()
                stopped = True
        if stopped:
            # give the last messages a moment on the wire
            for _ in range(5):
                executor.spin_once(timeout_sec=0.01)
        wait_until_delivered(nodes)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in reversed(nodes):
            try:
                node.destroy_node()
            except Exception:
                pass
        rclpy.try_shutdown()
    return _Exit.code or 0
