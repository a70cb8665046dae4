"""stepper_driver: feed/speed_command (roller surface speed, m/s) to the stepper's pulse train.

A lifecycle node owning the stepper drive through one backend (parameter ``backend``):

* ``sim``: publishes sim/stepper (mts_interfaces/StepperOutput) for sim_plant. In lockstep
  (use_sim_time) it answers every command at once, stamped with the command's stamp
  (docs/graph.md), the ramp advanced over the sample interval.
* ``pwm_sysfs``: Linux PWM sysfs for the step pulses, a sysfs GPIO line for direction
  (mts_core.devices.pwm_sysfs).

The behaviour (ramp, speed limit, watchdog, enable, e-stop) is mts_core.devices.stepper.
Lifecycle: configure opens the device, activate starts output, deactivate disables it at once,
cleanup releases the device. ``autostart: true`` configures and activates at start.
Services, private (``~/enable`` is /<ns>/<node name>/enable, so a second driver under another
name has its own): stepper_driver/enable (std_srvs/SetBool), stepper_driver/emergency_stop
(Trigger). The e-stop (that service and the latched topic ``estop``, std_msgs/Bool, true =
pressed) is served by a node of its own, ``stepper_driver_estop``, on a thread and executor of
its own, ahead of the command traffic (_EstopPath). ``stepper_driver/heartbeat``
(DriveHeartbeat, 20 ms, steady clock) tells the power_stage supervisor this process is alive.

Safety invariants (docs/drivers.md):

* the motor moves only on a command stamped after the last activation or enable (an older
  one, queued or replayed, is dropped and counted ``command_before_enable``); enabling starts
  from a target of 0 with the watchdog armed, so without a new command it stops again;
* an enabled output leaves only an active driver: every output path (commands, the tick,
  the backstop, the services) goes through one gate that turns it into the disabled output
  in any other state, so an event queued before a deactivate cannot re-enable the drive
  after it (``output_after_deactivate``);
* an e-stop stays latched through deactivate/activate and cleanup/configure, and through a
  crash of this process (``latch_file``): only stepper_driver/enable true clears it; a driver
  that died while active comes back latched too (the motor it drove stopped without it);
* the watchdog runs on the node's clock, with a backstop on the steady wall clock
  (``wall_timeout``): no command for that long disables the output at once, whatever the
  node's clock does (sim time stalled, system clock stepped back); use_sim_time cannot be
  changed at runtime;
* commands are checked by framework.InputGate (not finite, stamp more than STAMP_HORIZON
  behind the node's clock or AHEAD_HORIZON ahead of it on the wall clock, going backwards; a zero stamp counts as "now"); commands beyond
  max_speed, or below 0 unless ``allow_reverse``, are clipped and counted.
"""

from __future__ import annotations

import functools
import math
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import rclpy
from builtin_interfaces.msg import Time
from mts_core.devices.power_stage import HEARTBEAT_PERIOD, process_identity
from mts_core.devices.pwm_sysfs import PwmStepper
from mts_core.devices.stepper import (
    ACCEL_LIMIT,
    COMMAND_TIMEOUT,
    FULL_STEPS_PER_REV,
    MAX_SPEED,
    MICROSTEPS,
    ROLLER_RADIUS,
    StepperGeometry,
    StepperLogic,
    StepperState,
    valid_microsteps,
)
from mts_core.devices.sysfs import DeviceError
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Bool
from std_srvs.srv import SetBool, Trigger

from mts_interfaces.msg import DriveHeartbeat, SpeedCommand, StepperOutput
from mts_nodes.framework import (
    ERROR,
    LATCHED_QOS,
    OK,
    SAMPLE_QOS,
    WARN,
    DeviceNode,
    InputGate,
    Param,
    autostart_param,
    clock_seconds,
    node_thread,
    run,
    stamp_to_ns,
    stamp_to_sec,
    state_file,
)

BACKENDS = ("sim", "pwm_sysfs")
# Parameters fixed while the device is configured: they pick or describe the hardware.
DEVICE_PARAMS = {
    "backend", "roller_radius", "full_steps_per_rev", "microsteps", "pwm_root", "pwm_chip",
    "pwm_channel", "gpio_root", "direction_gpio", "direction_invert", "allow_reverse",
}  # fmt: skip


def _microsteps_check(v: Any) -> str | None:
    return None if valid_microsteps(int(v)) else f"microsteps = {v} must be a power of two in 1..256"


PARAMS = [
    Param("backend", "sim", "device backend", choices=BACKENDS),
    Param("roller_radius", ROLLER_RADIUS, "m, driving-roller radius R1", lo=1e-4, hi=0.5),
    Param("full_steps_per_rev", FULL_STEPS_PER_REV, "1, full steps per motor revolution", lo=1, hi=10000),
    Param("microsteps", MICROSTEPS, "1, microsteps per full step (power of two)", lo=1, hi=256,
          check=_microsteps_check),
    Param("accel_limit", ACCEL_LIMIT, "m/s^2, roller-surface acceleration limit of the ramp", lo=0.01, hi=100.0,
          safer="higher"),
    Param("max_speed", MAX_SPEED, "m/s, largest roller surface speed commanded", lo=0.001, hi=2.0, safer="lower"),
    Param("command_timeout", COMMAND_TIMEOUT, "s, watchdog: no command this long ramps to a stop",
          lo=0.005, hi=10.0, safer="lower"),
    Param("wall_timeout", 1.0, "s (steady wall clock), the watchdog's backstop: no command this long "
          "disables the output at once, whatever the node's clock; never sooner than 1.5 x (command_timeout "
          "+ max_speed / accel_limit), when the watchdog's own ramped stop is over", lo=0.01, hi=60.0,
          safer="lower"),
    Param("latch_file", "", "file keeping the drive's safe state across a crash of this process (the e-stop "
          "latch, and a mark while active); '' = <$MTS_STATE_DIR>/<node>.latch under the launcher, which keeps "
          "that directory for the launch's life, else none (in memory only)", read_only=True),
    Param("allow_reverse", False, "accept negative (reverse) speed commands; false clips them to 0"),
    Param("output_period", 0.002, "s, period of the output/watchdog timer (node clock)", lo=0.0005, hi=0.1),
    Param("ready_period", 0.1, "s, wall-clock period of the idle output in lockstep before commands flow",
          lo=0.01, hi=5.0),
    Param("pwm_root", "/sys/class/pwm", "pwm_sysfs: PWM class directory"),
    Param("pwm_chip", 0, "pwm_sysfs: pwmchip index", lo=0, hi=1023),
    Param("pwm_channel", 0, "pwm_sysfs: channel on the chip", lo=0, hi=1023),
    Param("gpio_root", "/sys/class/gpio", "pwm_sysfs: sysfs GPIO directory (direction line)"),
    Param("direction_gpio", -1, "pwm_sysfs: GPIO line of the DIR input (-1 = not set: configure fails)",
          lo=-1, hi=100000),
    Param("direction_invert", False, "pwm_sysfs: true drives DIR low for the feeding direction"),
    autostart_param(),
]  # fmt: skip


# s (wall): an unchanged output is repeated on the tick at least this often
TICK_HEARTBEAT = 0.05


# The e-stop's request queue: every caller of a burst is answered (rclpy's default, 10, left
# 89 of 100 parallel calls unanswered); an e-stop is idempotent, so a deep queue costs nothing.
ESTOP_SERVICE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                               reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)  # fmt: skip

# s: how long a busy thread keeps the interpreter from a waiting one (Python's default 5 ms).
# The e-stop thread gives the interpreter up at each system call and waits this long to get
# it back while the executor's thread is busy: 10-20 hand-overs made an e-stop 60-120 ms.
ESTOP_SWITCH_INTERVAL = 0.0005

F = TypeVar("F", bound=Callable[..., Any])


def _locked(fn: F) -> F:
    """Run a callback under the driver's lock: the e-stop runs on a thread of its own."""

    @functools.wraps(fn)
    def wrapper(self: StepperDriver, *args: Any, **kwargs: Any) -> Any:
        with self._lock:
            return fn(self, *args, **kwargs)

    return wrapper  # type: ignore[return-value]


class _EstopPath:
    """The e-stop, served ahead of everything else the driver is asked: a node of its own
    (``<driver>_estop``, in the driver's namespace) on an executor of its own, spun by a
    thread of its own. The driver's executor takes events in arrival order, so an e-stop
    request used to wait behind every queued command (170 ms behind a 2.2 kHz two-publisher
    flood here, 5 s in the issue's probe) and every queued parameter request. Here it waits
    only for the driver's lock (one callback) and the interpreter's lock (its switch interval,
    ESTOP_SWITCH_INTERVAL). It serves ``<driver>/emergency_stop`` (std_srvs/Trigger; the service keeps the
    driver's name) and the latched topic ``estop`` (std_msgs/Bool: true = pressed)."""

    def __init__(self, driver: StepperDriver) -> None:
        ctx = driver.context
        self.node = rclpy.create_node(f"{driver.get_name()}_estop", namespace=driver.get_namespace(), context=ctx,
                                      use_global_arguments=False, start_parameter_services=False)  # fmt: skip
        self.node.create_service(Trigger, f"{driver.get_fully_qualified_name()}/emergency_stop", driver._on_estop,
                                 qos_profile=ESTOP_SERVICE_QOS)  # fmt: skip
        self.node.create_subscription(Bool, "estop", driver._on_estop_topic, LATCHED_QOS)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, name="estop", daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        node_thread()  # this thread, like the executor's, under SCHED_FIFO if asked
        while not self._stop.is_set() and self.node.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except (ExternalShutdownException, KeyboardInterrupt):
                break
            except Exception:  # the context shut down under us
                if not self.node.context.ok():
                    break
                raise

    def close(self) -> None:
        self._stop.set()
        if self.thread is not threading.current_thread():
            self.thread.join(timeout=1.0)
        try:
            self.executor.remove_node(self.node)
            self.node.destroy_node()
        except Exception:
            pass


class _SimBackend:
    """Publishes the drive output on sim/stepper for sim_plant."""

    def __init__(self, node: StepperDriver) -> None:
        self._node = node
        # one publisher for the node's lifetime: destroying it right after the final
        # "disabled" message could lose that message. A plain publisher, not a lifecycle
        # one: the "disabled" output must reach the plant from every state, inactive too.
        if node._sim_pub is None:
            node._sim_pub = node.create_publisher(StepperOutput, "sim/stepper", SAMPLE_QOS)
        self._pub = node._sim_pub

    def apply(self, state: StepperState, command_stamp: Time, microsteps: int) -> None:
        msg = StepperOutput()
        msg.header.stamp = self._node._stamp  # the instant the logic was updated to
        msg.command_stamp = command_stamp
        msg.step_rate = float(state.step_rate) if state.enabled else 0.0
        msg.microsteps = microsteps
        msg.enabled = bool(state.enabled)
        self._pub.publish(msg)

    def close(self) -> None:
        pass


class _PwmBackend:
    """Step pulses on PWM sysfs, direction on a sysfs GPIO line."""

    def __init__(self, node: StepperDriver, p: dict[str, Any]) -> None:
        if p["direction_gpio"] < 0:
            raise DeviceError("direction_gpio is not set (the GPIO line wired to the drive's DIR input)")
        self._dev = PwmStepper(p["pwm_root"], p["pwm_chip"], p["pwm_channel"], p["gpio_root"],
                               p["direction_gpio"], p["direction_invert"])  # fmt: skip
        self._dev.open()

    def apply(self, state: StepperState, command_stamp: Time, microsteps: int) -> None:
        self._dev.apply(state.step_rate, state.enabled)

    def reassert(self) -> None:
        self._dev.reassert()

    def close(self) -> None:
        self._dev.close()


class StepperDriver(DeviceNode):
    device_params = frozenset(DEVICE_PARAMS)

    def __init__(self) -> None:
        self._lock = threading.RLock()  # before anything can call back
        sys.setswitchinterval(ESTOP_SWITCH_INTERVAL)
        super().__init__("stepper_driver", PARAMS, hardware_id="stepper")
        self._t0_ns = self.get_clock().now().nanoseconds
        self.backend: _SimBackend | _PwmBackend | None = None
        self._sim_pub: Any = None
        self._fault: str | None = None
        self.logic: StepperLogic | None = None
        self._last_state = StepperState(0.0, 0.0, False, "unconfigured")
        self._command_stamp = Time()
        self._stamp = Time()
        self._commanded = False
        self._estop_latched = False  # survives deactivate/activate and cleanup/configure
        self._estop_pressed = False  # the latched estop topic says true: enable is refused
        self._pending_log: list[str] = []  # warnings of the e-stop thread, logged by the heartbeat
        self._armed_stamp = -math.inf  # s, node clock at the last activation or enable
        self._last_cmd_wall = -math.inf  # monotonic s of the last accepted command (or enable)
        self._gate = InputGate(self.diag, "nonfinite_command", "command_stamp_backwards",
                               far="command_stamp_off_clock", resync="command_stamp_resync",
                               clock=self.get_clock())  # fmt: skip
        self._sub: Any = None
        self._timer: Any = None
        self._ready_timer: Any = None
        self._backstop_timer: Any = None
        self.backstop_trips = 0
        self._last_tick_output = -math.inf
        # the power-stage supervisor's sign of life, in every state, on the steady clock
        self._identity = process_identity()
        self._heartbeat_pub = self.create_publisher(DriveHeartbeat, "~/heartbeat", SAMPLE_QOS)
        self.create_timer(HEARTBEAT_PERIOD, self._heartbeat, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.create_service(SetBool, "~/enable", self._on_enable)
        self.diag.set(OK, "unconfigured")
        self._latch = _latch_path(self.params["latch_file"], self.get_fully_qualified_name())
        restart_reason = self._read_latch()
        if restart_reason:
            self._estop_latched = True
            self.get_logger().warning(
                f"{restart_reason}: output latched off until stepper_driver/enable true"
            )
        # a start-up that fails after this (a configure refused at autostart: exit 2) still
        # reaches destroy_node, which stops the e-stop path's thread (run_nodes destroys
        # every node it built)
        self._estop_path = _EstopPath(self)

    def destroy_node(self) -> Any:
        self._estop_path.close()
        return super().destroy_node()

    # -- helpers -----------------------------------------------------------------------
    def _read_latch(self) -> str:
        """Why an earlier process of this driver left the drive latched off ('' if it did not)."""
        if self._latch is None:
            return ""
        try:
            mark = self._latch.read_text(encoding="utf-8").strip()
        except OSError:
            return ""
        if mark == "estop":
            return "an e-stop latched before this driver process restarted"
        if mark == "running":
            return "the previous driver process died while the drive was active"
        return ""

    def _write_latch(self, running: bool) -> None:
        """Keep the drive's safe state where a respawn of this process reads it: "estop" while
        the e-stop is latched, else "running" while the drive is active, else nothing (stopped
        cleanly)."""
        if self._latch is None:
            return
        mark = "estop" if self._estop_latched else "running" if running else None
        try:
            if mark is None:
                self._latch.unlink(missing_ok=True)
            else:
                tmp = self._latch.with_name(self._latch.name + ".tmp")
                tmp.write_text(mark + "\n", encoding="utf-8")
                tmp.replace(self._latch)  # whole or not at all
        except OSError as e:
            self.get_logger().error(f"latch_file {self._latch}: {e.strerror or e}")

    @property
    def lockstep(self) -> bool:
        return bool(self.get_parameter("use_sim_time").value)

    def _now(self) -> float:
        """Node-clock time in s since the node started (epoch seconds as a float resolve
        only 0.24 us, 1e-4 of a 2 ms period); also sets the stamp of the next output."""
        now = self.get_clock().now()
        self._stamp = now.to_msg()
        return (now.nanoseconds - self._t0_ns) * 1e-9

    @_locked
    def _on_change(self, changes: dict[str, Any]) -> str | None:
        locked = super()._on_change(changes)
        if locked is not None:
            return locked
        if "output_period" in changes and self._timer is not None:
            return "output_period can only change while inactive"
        if self.logic is not None:
            self.logic.accel_limit = changes.get("accel_limit", self.logic.accel_limit)
            self.logic.max_speed = changes.get("max_speed", self.logic.max_speed)
            self.logic.command_timeout = changes.get("command_timeout", self.logic.command_timeout)
        return None

    def _output(self, state: StepperState) -> None:
        """Every output path ends here: whatever computed it (a command, the tick, the
        backstop, a service), an enabled output leaves only an active driver. An event queued
        before a deactivate and run after it (a timer tick, a command taken from the queue)
        gets the disabled output instead, counted (``output_after_deactivate``)."""
        if state.enabled and self.stage != "active":
            self.diag.count("output_after_deactivate")
            state = StepperState(0.0, 0.0, False, self.stage)
        self._last_state = state
        if self.backend is None:
            return
        try:
            self.backend.apply(state, self._command_stamp, self.params["microsteps"])
        except DeviceError as e:
            self.diag.count("device_write_error")
            if self._fault is None:
                self.get_logger().error(str(e))
            self._fault = str(e)
            self.diag.set(ERROR, f"device error: {e}")
            return
        self._report(state)

    def _report(self, state: StepperState) -> None:
        self.diag.kv.update(state=self.stage, reason=state.reason, speed=f"{state.speed:.6f}",
                            step_rate=f"{state.step_rate:.3f}", enabled=str(state.enabled),
                            watchdog_trips=str(self.logic.watchdog_trips if self.logic else 0),
                            backstop_trips=str(self.backstop_trips),
                            estop_latched=str(self._estop_latched))  # fmt: skip
        if self._fault is not None:
            return  # a device error stays reported until the node is configured again
        if state.reason == "estop":
            self.diag.set(ERROR, "emergency stop latched (call stepper_driver/enable true to clear)")
        elif state.reason == "watchdog":
            t = self.params["command_timeout"]
            self.diag.set(WARN, f"watchdog: no feed/speed_command for {t * 1000:.0f} ms, motor stopped")
        elif state.reason == "disabled":
            self.diag.set(OK, "disabled by request")
        else:
            self.diag.set(OK, f"{self.stage}, {state.reason}")

    # -- lifecycle ---------------------------------------------------------------------
    def _guard(self) -> threading.RLock:
        return self._lock

    def _open(self) -> str:
        p = self.params.values
        geometry = StepperGeometry(p["roller_radius"], p["full_steps_per_rev"], p["microsteps"])
        self.backend = _SimBackend(self) if p["backend"] == "sim" else _PwmBackend(self, p)
        self.logic = StepperLogic(geometry, p["accel_limit"], p["max_speed"], p["command_timeout"],
                                  allow_reverse=p["allow_reverse"])  # fmt: skip
        self.logic.estopped = self._estop_latched
        self._fault = None
        self._now()
        self._output(StepperState(0.0, 0.0, False, "inactive"))
        return f"stepper/{p['backend']}"

    def _start(self) -> None:
        assert self.logic is not None
        self.logic.reset(self._now())
        self.logic.estopped = self._estop_latched
        self._arm()
        self._commanded = False
        self._gate.reset()
        self._command_stamp = Time()
        self._sub = self.create_subscription(SpeedCommand, "feed/speed_command", self._on_command, SAMPLE_QOS)
        self._timer = self.create_timer(self.params["output_period"], self._on_tick)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._backstop_timer = self.create_timer(
            min(0.01, self.params["wall_timeout"] / 10.0), self._on_backstop, clock=steady
        )
        if self.lockstep:
            # sim time does not run before the plant starts, and the plant starts on our output
            self._ready_timer = self.create_timer(self.params["ready_period"], self._on_ready, clock=steady)
        self._output(self.logic.update(self._now()))
        self._write_latch(running=True)

    def _stop(self, reason: str = "inactive") -> None:
        """The output disabled, naming the transition; a deactivate or a shutdown also
        records that the drive stopped cleanly (the latch file: not running), an error does
        not (a driver that failed while active comes back latched off)."""
        self._stop_output(reason)
        if reason in ("inactive", "shutdown"):
            self._write_latch(running=False)

    def _stop_output(self, reason: str) -> None:
        for attr in ("_timer", "_ready_timer", "_backstop_timer"):
            t = getattr(self, attr)
            if t is not None:
                self.destroy_timer(t)
                setattr(self, attr, None)
        if self._sub is not None:
            self.destroy_subscription(self._sub)
            self._sub = None
        self._now()
        self._output(StepperState(0.0, 0.0, False, reason))

    def _close_devices(self) -> None:
        if self.backend is not None:
            try:
                self.backend.close()
            except DeviceError as e:
                self.get_logger().error(str(e))
            self.backend = None
        self.logic = None

    @_locked
    def safe_stop(self) -> None:
        """SIGINT/SIGTERM: disable the output at once (no ramp), then release the device."""
        if self.logic is not None:
            self.logic.estop()
        # the process ends on a stop signal: the drive stopped cleanly; an e-stop latched
        # before stays latched for the next process of this launch
        self._write_latch(running=False)
        self._stop_output("shutdown")
        self._heartbeat("shutdown")  # the supervisor then reads this process's exit as a clean stop
        if self._sim_pub is not None:
            # the process exits next: make sure the plant got the "disabled" output
            self._sim_pub.wait_for_all_acked(Duration(seconds=0.5))
        self._close_devices()
        self.get_logger().info("output disabled (stop signal)")

    # -- callbacks ---------------------------------------------------------------------
    @_locked
    def _heartbeat(self, stage: str | None = None) -> None:
        """Tell the power-stage supervisor (power_stage) this process is alive, and in what
        state its output is; on the PWM backend also write the enable again, which the
        supervisor switched off if this process went silent."""
        while self._pending_log:
            self.get_logger().warning(self._pending_log.pop(0))
        msg = DriveHeartbeat()
        msg.header.stamp = Clock(clock_type=ClockType.SYSTEM_TIME).now().to_msg()
        msg.pid = self._identity.pid
        msg.start_time = self._identity.start_time
        msg.boot_id = self._identity.boot_id
        msg.stage = stage or self.stage
        msg.enabled = bool(self._last_state.enabled)
        msg.step_rate = float(self._last_state.step_rate)
        self._heartbeat_pub.publish(msg)
        if stage is None and isinstance(self.backend, _PwmBackend) and self.stage == "active":
            try:
                self.backend.reassert()
            except DeviceError as e:
                self.diag.count("device_write_error")
                self.get_logger().error(str(e))

    @property
    def backstop_timeout(self) -> float:
        """s of steady wall time without a command after which the backstop disables."""
        p = self.params
        return max(p["wall_timeout"], 1.5 * (p["command_timeout"] + p["max_speed"] / p["accel_limit"]))

    def _arm(self) -> None:
        """Activation or enable: only commands stamped from now on may move the motor."""
        self._armed_stamp = clock_seconds(self.get_clock().now())
        self._last_cmd_wall = time.monotonic()

    @_locked
    def _on_command(self, msg: SpeedCommand) -> None:
        if self.logic is None or self.stage != "active":
            return
        if msg.header.stamp.sec == 0 and msg.header.stamp.nanosec == 0:
            msg.header.stamp = self.get_clock().now().to_msg()  # unstamped: now
        stamp = stamp_to_sec(msg.header.stamp)
        if not self._gate.accept(stamp, msg.speed):
            return
        if stamp < self._armed_stamp:
            self.diag.count("command_before_enable")
            return
        t = self._now()
        if self.lockstep:
            # the ramp runs on the sample instants themselves, not on when /clock happened to
            # be processed here: a lockstep run must not depend on callback order
            t = (stamp_to_ns(msg.header.stamp) - self._t0_ns) * 1e-9
        self.logic.command(msg.speed, t)
        if self.logic.last_clip:
            self.diag.count(f"command_clipped_{self.logic.last_clip}")
        self._last_cmd_wall = time.monotonic()
        self._command_stamp = msg.header.stamp
        self._commanded = True
        self._output(self.logic.update(t))

    @_locked
    def _on_backstop(self) -> None:
        """Steady wall clock: no command for wall_timeout disables the output at once."""
        lg = self.logic
        if (
            lg is None
            or self.stage != "active"
            or lg.last_command_time is None
            or lg.estopped
            or lg.watchdog_tripped
        ):
            return
        if time.monotonic() - self._last_cmd_wall <= self.backstop_timeout:
            return
        lg.trip()
        self.backstop_trips += 1
        self.get_logger().warning(
            f"no feed/speed_command for {self.backstop_timeout:.3f} s of wall time: output disabled"
        )
        self._now()
        self._output(lg.update(self._now()))

    @_locked
    def _on_tick(self) -> None:
        if self.logic is None or self.stage != "active":
            return  # a tick queued before a deactivate: the output is already off
        t = self._now()
        if self.lockstep and not (self.logic.watchdog_tripped or self.logic.watchdog_expired(t)):
            # lockstep: the ramp advances only with commands, so a run is deterministic;
            # this timer only watches for silence (on sim time)
            return
        state = self.logic.update(t)
        last = self._last_state
        if (
            last is not None
            and state.enabled == last.enabled
            and state.step_rate == last.step_rate
            and time.monotonic() - self._last_tick_output < TICK_HEARTBEAT
        ):
            # nothing changed since the last output (commands drive the output while they
            # flow): repeat it only as a heartbeat, not at every tick
            self._last_state = state
            return
        self._last_tick_output = time.monotonic()
        self._output(state)

    @_locked
    def _on_ready(self) -> None:
        # lockstep, wall clock: repeat the output until commands flow, so the plant can start
        if self.logic is not None and self.stage == "active" and not self._commanded:
            self._output(self._last_state)

    @_locked
    def _on_enable(self, req: SetBool.Request, resp: SetBool.Response) -> SetBool.Response:
        if self.logic is None or self.stage != "active":
            resp.success, resp.message = False, f"stepper_driver is {self.stage}, not active"
            return resp
        if req.data and self._estop_pressed:
            resp.success = False
            resp.message = (
                f"the e-stop is pressed ({self.get_namespace().rstrip('/')}/estop is true): release it first"
            )
            return resp
        self.logic.set_enabled(bool(req.data), self._now())
        if req.data:
            self._estop_latched = False
            self._write_latch(running=True)
            self._arm()
        resp.success = True
        resp.message = (
            "enabled (e-stop cleared), from 0 m/s: the motor moves on the next command"
            if req.data
            else "ramping to a stop, then disabling the output"
        )
        self._output(self.logic.update(self._now()))
        return resp

    def _on_estop(self, req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        self._estop("stepper_driver/emergency_stop")
        resp.success = True
        resp.message = "output disabled; latched until stepper_driver/enable true"
        return resp

    def _on_estop_topic(self, msg: Bool) -> None:
        """The latched estop topic: true (pressed) stops at once and latches, and enable is
        refused while it stays true; false (released) allows enable again, enabling nothing."""
        pressed = bool(msg.data)
        with self._lock:
            self._estop_pressed = pressed
            self.diag.kv["estop_pressed"] = str(pressed)
        if pressed:
            self._estop("the estop topic")

    @_locked
    def _estop(self, source: str) -> None:
        """(e-stop thread) Disable at once, no ramp, and latch until enable."""
        already = self._estop_latched
        self._estop_latched = True
        # the output first: all that follows may give the interpreter to the other thread
        if self.logic is not None:
            self.logic.estop()
            self._output(self.logic.update(self._now()))
        else:
            self._now()
            self._output(StepperState(0.0, 0.0, False, "estop"))
        self._write_latch(running=False)  # the latch set above: "estop"
        if not already:
            # logged by the executor's thread (the heartbeat): a log call here waits for
            # rclpy's logging lock, which under a command flood delayed the answer 60 ms
            self._pending_log.append(f"emergency stop ({source})")


def _latch_path(param: str, fqn: str) -> Path | None:
    """latch_file, or the launch's state directory's file for this node, or None."""
    return Path(param) if param else state_file(fqn, ".latch")


def main(args: list[str] | None = None) -> int:
    return run(StepperDriver, args)


if __name__ == "__main__":
    raise SystemExit(main())
