"""power_stage: the supervisor outside the stepper driver that can switch the motor's power off.

The driver's watchdog and e-stop live in the driver's process; when that process dies or
hangs, the drive goes on doing what it was last told (a PWM peripheral keeps pulsing at the
last period). This node, in a process of its own (never composed with the driver: it must
outlive it), watches the driver's heartbeat (``<driver>/heartbeat``, DriveHeartbeat, every
20 ms on the steady clock) and the driver's process (a pidfd, from the pid, start time and
boot id the heartbeat names), and switches the power stage off

* at once when the driver's process exits, and
* when no heartbeat came for ``heartbeat_timeout`` s (0.15) of steady wall time,

within 200 ms in both cases (docs/drivers.md, "Power stage"). A heartbeat from a live driver
process switches it back on, unless it is older than the timeout when it arrives (judged on
this machine's wall clock, which stamped it; ``stale_heartbeats`` on /diagnostics counts them):
one queued while this process was descheduled is no sign of life; the drive's output is then the driver's again (a respawned
driver that died while active comes back latched off until enable).

Backends (``backend``):

* ``sim``: publishes sim/power_stage (std_msgs/Bool, latched), which sim_plant's model of the
  power stage obeys: false cuts the drive whatever its last output said (without it the
  simulated drive keeps its last output, as the rig's does);
* ``pwm_sysfs``: writes 0 to the PWM channel's ``enable`` (``pwm_root``, ``pwm_chip``,
  ``pwm_channel``: the driver's).

On either, ``enable_gpio`` >= 0 names a sysfs GPIO line wired to the drive's ENA (or STO)
input, held at its enabling level only while the driver is alive. The watch runs on a thread
of its own, so a busy executor delays neither the pidfd nor the timeout, at the process's
real-time priority when it has one (``watch_thread`` on /diagnostics); a stop of this node
leaves the stage off. Software cannot stand in for a hardware interlock: docs/drivers.md says
what a rig adds (a heartbeat-fed enable, safe torque off) and why.
"""

from __future__ import annotations

import os
import select
import threading
import time
from typing import Any

from mts_core.devices.power_stage import (
    HEARTBEAT_TIMEOUT,
    Decision,
    EnableLine,
    PowerStageLogic,
    ProcessIdentity,
    PwmCut,
    boot_id,
    open_pidfd,
    start_time,
)
from mts_core.devices.sysfs import DeviceError
from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import Bool

from mts_interfaces.msg import DriveHeartbeat
from mts_nodes.framework import (
    ERROR,
    LATCHED_QOS,
    OK,
    SAMPLE_QOS,
    Diagnostics,
    Param,
    ParameterError,
    Parameters,
    node_thread,
    run,
    stamp_to_sec,
)

BACKENDS = ("sim", "pwm_sysfs")

PARAMS = [
    Param("backend", "sim", "what switches the power stage off: sim (sim/power_stage for sim_plant) or "
          "pwm_sysfs (the PWM channel's enable file)", choices=BACKENDS, read_only=True),
    Param("driver", "stepper_driver", "the driver node whose heartbeat (<driver>/heartbeat) is watched",
          read_only=True),
    Param("heartbeat_timeout", HEARTBEAT_TIMEOUT, "s (steady wall clock): no heartbeat this long switches the "
          "power stage off", lo=0.02, hi=0.18, safer="lower"),
    Param("check_period", 0.01, "s, how often the watch thread looks at the heartbeat's age", lo=0.001, hi=0.02,
          read_only=True),
    Param("pwm_root", "/sys/class/pwm", "pwm_sysfs: PWM class directory (the driver's)", read_only=True),
    Param("pwm_chip", 0, "pwm_sysfs: pwmchip index (the driver's)", lo=0, hi=1023, read_only=True),
    Param("pwm_channel", 0, "pwm_sysfs: channel on the chip (the driver's)", lo=0, hi=1023, read_only=True),
    Param("gpio_root", "/sys/class/gpio", "sysfs GPIO directory (enable_gpio)", read_only=True),
    Param("enable_gpio", -1, "GPIO line wired to the drive's ENA/STO input, held enabling while the driver is "
          "alive (-1 = none)", lo=-1, hi=100000, read_only=True),
    Param("enable_active_low", False, "enable_gpio: the drive is enabled with the line low", read_only=True),
]  # fmt: skip


class PowerStage(Node):
    def __init__(self) -> None:
        super().__init__("power_stage")
        self.params = Parameters(self, PARAMS)
        p = self.params.values
        self.diag = Diagnostics(self, hardware_id=f"power_stage/{p['backend']}")
        self.logic = PowerStageLogic(p["heartbeat_timeout"])
        self._lock = threading.Lock()
        self._pidfd: int | None = None
        self._watched: ProcessIdentity | None = None
        self._boot_id = boot_id()
        self._published: bool | None = None  # the state last made so (None: none yet)
        self._pwm = (
            PwmCut(p["pwm_root"], p["pwm_chip"], p["pwm_channel"]) if p["backend"] == "pwm_sysfs" else None
        )
        self._line: EnableLine | None = None
        if p["enable_gpio"] >= 0:
            self._line = EnableLine(p["gpio_root"], p["enable_gpio"], p["enable_active_low"])
            try:
                self._line.open()  # "out" starts the line low: disabled until a heartbeat
                self._line.set(False)
            except DeviceError as e:
                raise ParameterError(f"enable_gpio = {p['enable_gpio']}: {e}") from e
        self._pub = (
            self.create_publisher(Bool, "sim/power_stage", LATCHED_QOS) if p["backend"] == "sim" else None
        )
        self.create_subscription(DriveHeartbeat, f"{p['driver']}/heartbeat", self._on_heartbeat, SAMPLE_QOS)
        self.diag.set(OK, self.logic.reason)
        self._report()
        self._stop = threading.Event()
        # (the key exists before the thread writes it: the executor's thread iterates kv)
        self.diag.kv["watch_thread"] = "starting"
        self._thread = threading.Thread(target=self._watch, name="stage_watch", daemon=True)
        self._thread.start()

    # -- the watch ---------------------------------------------------------------------
    def _on_heartbeat(self, msg: DriveHeartbeat) -> None:
        who = ProcessIdentity(int(msg.pid), int(msg.start_time), str(msg.boot_id))
        if who != self._watched and who.boot_id == self._boot_id and start_time(who.pid) != who.start_time:
            # names a process of this machine that is not there (or whose pid another one now
            # has): not a driver's sign of life, whatever sent it
            self.diag.count("heartbeat_of_no_process")
            return
        with self._lock:
            if self._stop.is_set():
                return
            stage = self.logic.last_stage
            # its age on this machine's wall clock, the one it was stamped with (a step of that
            # clock makes a heartbeat look stale: the stage is cut, the safe side)
            age = time.time() - stamp_to_sec(msg.header.stamp) if who.boot_id == self._boot_id else None
            stale = self.logic.stale
            self._apply(self.logic.heartbeat(time.monotonic(), who, str(msg.stage), age))
            if self.logic.stale != stale:
                self.diag.kv["stale_heartbeats"] = str(self.logic.stale)
            if who != self._watched and self.logic.driver == who:
                self._watch_process(who)
            if self.logic.on and (stage != self.logic.last_stage or self._published is None):
                self._apply(Decision(True, self.logic.reason, True))  # the latched state, and the driver's

    def _watch_process(self, who: ProcessIdentity) -> None:
        """(lock held) Watch ``who``'s exit from now on, instead of the one watched before."""
        if self._pidfd is not None:
            os.close(self._pidfd)
        self._watched = who
        self._pidfd = open_pidfd(who)
        self.diag.kv["watching"] = f"pid {who.pid}" + ("" if self._pidfd is not None else " (heartbeat only)")
        self.get_logger().info(f"watching the driver: {self.diag.kv['watching']}, "
                               f"heartbeat timeout {self.logic.timeout * 1e3:.0f} ms")  # fmt: skip
        if self._pidfd is None and who.boot_id == self._boot_id and start_time(who.pid) != who.start_time:
            # on this machine, and gone (or its pid reused) before we could watch it: exited
            self._apply(self.logic.died(who))

    def _watch(self) -> None:
        # this thread is the one that cuts: it runs at the priority the executor's thread
        # gets (MTS_SCHED_FIFO, graph.yaml's 46 on the rig), never below the loop it guards.
        # It starts before run_nodes makes the executor's thread real-time, and a thread keeps
        # the policy it started with: left so, it ran under the normal scheduler, where the
        # loop's SCHED_FIFO threads on a busy rig could starve it for up to 0.95 s a second
        # (the kernel's real-time throttling) while the driver it watches had gone silent
        sched = node_thread() or "normal scheduler"
        self.diag.kv["watch_thread"] = f"tid {threading.get_native_id()}, {sched}"
        self.get_logger().info(f"watch thread: {self.diag.kv['watch_thread']}")
        period = self.params["check_period"]
        poller = select.poll()
        polled: int | None = None
        while not self._stop.is_set():
            with self._lock:
                fd = self._pidfd
            if fd != polled:
                if polled is not None:
                    try:
                        poller.unregister(polled)
                    except (KeyError, ValueError, OSError):
                        pass
                if fd is not None:
                    poller.register(fd, select.POLLIN)
                polled = fd
            events = poller.poll(period * 1e3)
            with self._lock:
                if self._stop.is_set():
                    break
                if (
                    events
                    and self._pidfd is not None
                    and self._watched is not None
                    and events[0][0] == self._pidfd
                ):
                    who = self._watched
                    poller.unregister(self._pidfd)
                    polled = None
                    os.close(self._pidfd)
                    self._pidfd = None
                    self._apply(self.logic.died(who))
                self._apply(self.logic.check(time.monotonic()))

    # -- the stage ---------------------------------------------------------------------
    def _apply(self, d: Decision) -> None:
        """(lock held) Make the power stage what the decision says, if that changed."""
        if not d.changed:
            return
        self._published = d.on
        try:
            if self._pub is not None:
                self._pub.publish(Bool(data=d.on))
            if not d.on and self._pwm is not None:
                self._pwm.off()
            if self._line is not None:
                self._line.set(d.on)
        except DeviceError as e:
            self.diag.count("device_write_error")
            self.diag.set(ERROR, f"could not switch the power stage {'on' if d.on else 'off'}: {e}")
            self.get_logger().error(str(e))
            return
        if d.on:
            self.diag.set(OK, d.reason)
            self.get_logger().info(f"power stage on: {d.reason}")
        elif d.clean:
            self.diag.set(OK, f"power stage off: {d.reason}")
            self.get_logger().info(f"power stage off: {d.reason}")
        else:
            self.diag.set(ERROR, f"power stage off: {d.reason}")
            self.get_logger().error(f"power stage off: {d.reason}")
        self._report()

    def _report(self) -> None:
        self.diag.kv.update(power_stage="on" if self.logic.on else "off", cuts=str(self.logic.cuts),
                            reason=self.logic.reason)  # fmt: skip

    def safe_stop(self) -> None:
        """A stop of the supervisor leaves the power stage off: without it nothing would
        switch it off if the driver died next."""
        with self._lock:
            self._stop.set()
            if self.logic.on:
                self.logic.on = False
                self.logic.reason = "the supervisor stopped"
                try:
                    if self._pub is not None:
                        self._pub.publish(Bool(data=False))
                    if self._pwm is not None:
                        self._pwm.off()
                    if self._line is not None:
                        self._line.set(False)
                except DeviceError as e:
                    self.get_logger().error(str(e))
        self._thread.join(timeout=1.0)
        if self._pub is not None:
            self._pub.wait_for_all_acked(Duration(seconds=0.5))
        self.get_logger().info("power stage off (supervisor stopped)")

    def destroy_node(self) -> Any:
        self._stop.set()
        return super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run(PowerStage, args)


if __name__ == "__main__":
    raise SystemExit(main())
