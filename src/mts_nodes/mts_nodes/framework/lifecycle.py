"""Lifecycle nodes: the answer to invalid transitions, the device-node base the drivers share
(device parameters locked while configured, autostart, a failed configure or device read
reported with its reason), and the sensor-driver base on it (configure opens the device,
activate publishes)."""

from collections.abc import Callable, Iterable
from contextlib import AbstractContextManager, nullcontext
from typing import Any, Protocol, TypeVar

from mts_core.devices.sysfs import DeviceError
from rclpy._rclpy_pybind11 import RCLError  # a failed rcl call: rclpy exports it from nowhere else
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from mts_nodes.framework.diagnostics import ERROR, OK, Diagnostics
from mts_nodes.framework.inputs import InputGate
from mts_nodes.framework.params import Param, ParameterError, Parameters
from mts_nodes.framework.process import uninterruptible
from mts_nodes.framework.qos import SAMPLE_QOS

T = TypeVar("T")


class Device(Protocol):
    def open(self) -> None: ...
    def close(self) -> None: ...


D = TypeVar("D", bound=Device)


def open_all(devices: dict[str, D]) -> dict[str, D]:
    """Opens every device in turn and returns them; if one fails, the ones already open are
    closed again before the DeviceError goes on (a failed configure holds no device)."""
    opened: list[D] = []
    try:
        for d in devices.values():
            d.open()
            opened.append(d)
    except BaseException:
        close_all(opened)
        raise
    return devices


def close_all(devices: Iterable[Device]) -> None:
    """Closes every device (a close does not raise: the sysfs devices log and go on)."""
    for d in devices:
        d.close()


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
                label = node._state_machine.current_state[1]
                node.get_logger().warning(
                    f"lifecycle transition {req.transition.id} {req.transition.label!r} refused in "
                    f"state {label}: {str(e).splitlines()[0]}"
                )
                resp.success = False
                return resp

        srv.callback = change_state


# the primary state each transition state of the ROS 2 lifecycle leads to on success
_LEADS_TO = {
    "configuring": "inactive",
    "activating": "active",
    "deactivating": "inactive",
    "cleaningup": "unconfigured",
    "shuttingdown": "finalized",
    "errorprocessing": "unconfigured",
}


def autostart_param(default: bool = False) -> Param:
    """The ``autostart`` parameter that ``DeviceNode.autostart()`` reads, for a device
    node's table. Fixed at start-up: it acts once, when run_nodes has built the process's
    nodes (framework.process.AutoStart), never from the node's constructor."""
    return Param("autostart", default, "configure and activate at start (false: wait for lifecycle transitions)",
                 read_only=True)  # fmt: skip


def poll_rate_param(default: float, hi: float, backend: str, note: str = "", lo: float = 1.0) -> Param:
    """The ``rate`` parameter at which ``SensorDriver`` polls a hardware ``backend`` (Hz)."""
    return Param("rate", default, f"Hz, {backend} polling rate{note}", lo=lo, hi=hi)


# --- Device nodes ---------------------------------------------------------------------------
class DeviceNode(LifecycleNode):
    """What every node that owns a device shares (stepper_driver, and the sensor drivers below).

    Invalid transitions are answered (success=false, logged). Parameters in
    ``device_params`` change only while unconfigured (``_on_change``). ``autostart()``
    configures and activates, or stops start-up with the reason: run_nodes calls it once
    the process's nodes are built (the node's constructor never drives its own transitions). The transitions are
    template methods over the hooks ``_open``, ``_start``, ``_stop`` and ``_close_devices``
    (a sensor driver fills them and never overrides ``on_*``); ``_read`` polls a device,
    counting, throttling the log of and reporting a failed read until one succeeds. ``stage`` is the lifecycle state,
    from rclpy's state machine. Data publishers are lifecycle publishers
    (``create_lifecycle_publisher``): enabled on activate, silent once deactivated. A subclass
    passes its parameter table and hardware id to the constructor."""

    device_params: frozenset[str] = frozenset()

    def __init__(self, name: str, params: list[Param], hardware_id: str) -> None:
        """Declares ``params`` (a bad start-up value stops here, ParameterError naming it;
        later changes go through ``_on_change``) and the node's diagnostics (``hardware_id``)."""
        super().__init__(name)
        answer_invalid_transitions(self)
        self._read_errors: int = 0
        self.params = Parameters(self, params, on_change=self._on_change)
        self.diag = Diagnostics(self, hardware_id=hardware_id)

    @property
    def stage(self) -> str:
        """The lifecycle state this node is in ("unconfigured", "inactive", "active",
        "finalized"), read from rclpy's state machine. Inside a transition callback it is the
        state the transition leads to: what the callback reports (diagnostics, refusals) is
        what holds once it returns success."""
        # rclpy's LifecycleNode keeps its state machine as _state_machine, with no public
        # accessor for the current state's label short of a service call to ourselves
        label: str = self._state_machine.current_state[1]
        return _LEADS_TO.get(label, label)

    def _on_change(self, changes: dict[str, Any]) -> str | None:
        fixed = sorted(set(changes) & self.device_params)
        if fixed and self.stage != "unconfigured":
            return (
                f"{', '.join(fixed)} can only change while unconfigured (cleanup first); node is {self.stage}"
            )
        return None

    def autostart(self) -> None:
        """With the ``autostart`` parameter: configure and activate now; a failed configure
        stops the node's start-up (ParameterError, exit status 2) with the reason."""
        if not self.params["autostart"]:
            return
        with uninterruptible():  # a stop signal now is acted on once the node is built
            if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                raise ParameterError(f"{self.get_name()}: configure failed: {self.diag.message}")
            self.trigger_activate()

    def _configure_failed(self, e: Exception) -> TransitionCallbackReturn:
        self.get_logger().error(f"configure failed: {e}")
        self.diag.set(ERROR, f"configure failed: {e}")
        return TransitionCallbackReturn.FAILURE

    # --- the transitions, as template methods --------------------------------------------
    # configure opens the devices (``_open``), activate starts the node's work (``_start``),
    # deactivate stops it (``_stop``), cleanup also closes the devices (``_close_devices``);
    # shutdown and error stop and close. A device node fills those hooks and never
    # overrides ``on_*``. The diagnostics of the state a transition leads to are set before
    # its hooks run, so what a hook reports stands (the estimator's "no look-up table", the
    # driver's latched e-stop); cleanup's after them (a cleaned-up node is "unconfigured").
    # Each transition runs under ``_guard()`` (the driver's lock: its e-stop has a thread).

    #: what a failed ``_open`` raises: configure fails with the reason, nothing held open
    open_errors: tuple[type[Exception], ...] = (DeviceError, ValueError)

    def _open(self) -> str:
        """Configure: open the devices and build what a configuration holds; returns the
        hardware id the diagnostics name. Raises one of ``open_errors`` to fail (what it
        had opened is closed again, ``_close_devices``)."""
        raise NotImplementedError

    def _start(self) -> None:
        """Activate: start what the node does while active (its input, its timers)."""
        raise NotImplementedError

    def _stop(self, reason: str = "inactive") -> None:
        """Stop what ``_start`` started. ``reason``: the transition's, "inactive"
        (deactivate), "unconfigured" (cleanup), "shutdown" or "error"."""

    def _close_devices(self) -> None:
        """Close what ``_open`` opened (a close does not raise)."""

    def _guard(self) -> AbstractContextManager[Any]:
        return nullcontext()

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        with self._guard():
            self.diag.set(OK, "inactive")
            try:
                hardware_id = self._open()
            except self.open_errors as e:
                self._close_devices()
                return self._configure_failed(e)
            self.diag.hardware_id = hardware_id
            return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        with self._guard():
            LifecycleNode.on_activate(self, state)  # the lifecycle publishers publish from now on
            self._read_errors = 0
            self.diag.set(OK, "active")
            self._start()
            return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        with self._guard():
            self.diag.set(OK, "inactive")
            self._stop("inactive")
            LifecycleNode.on_deactivate(self, state)  # the lifecycle publishers stop publishing
            return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        with self._guard():
            self._stop("unconfigured")
            self._close_devices()
            self.diag.set(OK, "unconfigured")
            return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        with self._guard():
            self.diag.set(OK, "unconfigured")
            self._stop("shutdown")
            self._close_devices()
            return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        with self._guard():
            LifecycleNode.on_deactivate(self, state)  # an error from active silences them too
            self.diag.set(OK, "unconfigured")
            self._stop("error")
            self._close_devices()
            return TransitionCallbackReturn.SUCCESS

    def _read(self, read: Callable[[], T], what: str, log_every: int) -> T | None:
        """``read()``, or None after a DeviceError: counted (``read_error``), logged on the
        first and every ``log_every``-th in a row, and diagnostics ERROR "<what> failed"
        until a read succeeds again (then OK "active")."""
        try:
            value = read()
        except DeviceError as e:
            self.diag.count("read_error")
            self._read_errors += 1
            if self._read_errors == 1 or self._read_errors % log_every == 0:
                self.get_logger().error(str(e))
            self.diag.set(ERROR, f"{what} failed: {e}")
            return None
        if self._read_errors:
            self._read_errors = 0
            self.diag.set(OK, "active")
        return value


# --- Sensor drivers -------------------------------------------------------------------------
class SensorDriver(DeviceNode):
    """The lifecycle the sensor drivers share (encoder_reader, load_cell_reader, line_velocity_estimator).

    The ``sim`` backend answers the plant's samples (``sim_input``: the message type and
    topic, a subscription made on activate); a hardware backend polls its devices on a timer
    at ``rate``. Deactivating stops either; cleaning up also closes the devices. Parameters in
    ``device_params`` change only while unconfigured. A subclass provides ``_open``,
    ``_on_sim``, ``_on_poll`` and ``_close_devices``, and ``_on_activate`` to reset what it
    needs before the input starts; it may extend ``_stop``."""

    sim_input: tuple[Any, str]

    def __init__(self, name: str, params: list[Param], hardware_id: str) -> None:
        super().__init__(name, params, hardware_id)
        self._sub: Any = None
        self._timer: Any = None
        # a sim sample stamped off the node's clock is dropped (``_on_clock``)
        self._clock_gate = InputGate(self.diag, "nonfinite_stamp", "backwards", far="far_stamp",
                                     clock=self.get_clock())  # fmt: skip

    def _on_sim(self, msg: Any) -> None:
        raise NotImplementedError

    def _on_clock(self, t: float) -> bool:
        """A sim sample's stamp t (s) is within STAMP_HORIZON of the node's clock; if not, it
        is dropped and counted (``far_stamp``): one far-future sample would otherwise make
        every later one "backwards" for good."""
        if self._clock_gate.off_clock(t):
            self.diag.count(self._clock_gate.far)
            return False
        return True

    def _on_poll(self) -> None:
        raise NotImplementedError

    def _close_devices(self) -> None:
        raise NotImplementedError

    def _on_activate(self) -> None:
        """Activate, before the input starts: reset what a new activation starts from."""

    def _start(self) -> None:
        """The input: the sim subscription or the polling timer."""
        self._on_activate()
        if self.params["backend"] == "sim":
            msg_type, topic = self.sim_input
            self._sub = self.create_subscription(msg_type, topic, self._on_sim, SAMPLE_QOS)
        else:
            self._timer = self.create_timer(1.0 / self.params["rate"], self._on_poll)

    def _stop(self, reason: str = "inactive") -> None:
        if self._sub is not None:
            self.destroy_subscription(self._sub)
            self._sub = None
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None
