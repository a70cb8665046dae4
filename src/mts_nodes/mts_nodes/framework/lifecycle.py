"""Lifecycle nodes: the answer to invalid transitions, the device-node base the drivers share
(device parameters locked while configured, autostart, a failed configure or device read
reported with its reason), and the sensor-driver base on it (configure opens the device,
activate publishes)."""

from collections.abc import Callable
from typing import Any, TypeVar

from mts_core.devices.sysfs import DeviceError
from rclpy._rclpy_pybind11 import RCLError
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from mts_nodes.framework.diagnostics import ERROR, OK, Diagnostics
from mts_nodes.framework.inputs import InputGate
from mts_nodes.framework.params import ParameterError, Parameters
from mts_nodes.framework.qos import SAMPLE_QOS

T = TypeVar("T")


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


# --- Device nodes ---------------------------------------------------------------------------
class DeviceNode(LifecycleNode):
    """What every node that owns a device shares (stepper_driver, and the sensor drivers below).

    Invalid transitions are answered (success=false, logged). Parameters in
    ``device_params`` change only while unconfigured (``_on_change``). ``autostart()``
    configures and activates, or stops start-up with the reason. ``_configure_failed`` and
    ``_configured`` end ``on_configure``; ``_read`` polls a device, counting, throttling the
    log of and reporting a failed read until one succeeds. A subclass sets ``params`` and
    ``diag`` before it calls these."""

    device_params: frozenset[str] = frozenset()

    def __init__(self, name: str) -> None:
        super().__init__(name)
        answer_invalid_transitions(self)
        self._stage = "unconfigured"
        self._read_errors: int = 0
        self.params: Parameters
        self.diag: Diagnostics

    def _on_change(self, changes: dict[str, Any]) -> str | None:
        fixed = sorted(set(changes) & self.device_params)
        if fixed and self._stage != "unconfigured":
            return f"{', '.join(fixed)} can only change while unconfigured (cleanup first); node is {self._stage}"
        return None

    def autostart(self) -> None:
        """With the ``autostart`` parameter: configure and activate now; a failed configure
        stops the node's start-up (ParameterError, exit status 2) with the reason."""
        if not self.params["autostart"]:
            return
        if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
            raise ParameterError(f"{self.get_name()}: configure failed: {self.diag.message}")
        self.trigger_activate()

    def _configure_failed(self, e: Exception) -> TransitionCallbackReturn:
        self.get_logger().error(f"configure failed: {e}")
        self.diag.set(ERROR, f"configure failed: {e}")
        return TransitionCallbackReturn.FAILURE

    def _configured(self, hardware_id: str) -> TransitionCallbackReturn:
        self._stage = "inactive"
        self.diag.hardware_id = hardware_id
        self.diag.set(OK, "inactive")
        return TransitionCallbackReturn.SUCCESS

    # deactivate stops what activate started (``_stop``), cleanup also closes the devices
    # (``_close_devices``); shutdown and error clean up. A node with more to do overrides them.
    def _stop(self) -> None:
        pass

    def _close_devices(self) -> None:
        pass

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

    The ``sim`` backend answers the plant's samples (a subscription made on activate); a
    hardware backend polls its devices on a timer at ``rate``. Deactivating stops either;
    cleaning up also closes the devices. Parameters in ``device_params`` change only while
    unconfigured. A subclass sets ``params`` and ``diag``, and provides ``_on_sim``,
    ``_on_poll`` and ``_close_devices``; its ``on_activate`` resets what it needs and ends
    with ``_start_input``; it may extend ``_stop``."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self._sub: Any = None
        self._timer: Any = None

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
