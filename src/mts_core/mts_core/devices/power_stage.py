"""The power stage's supervisor, without ROS: who may keep the stepper drive powered.

A step/direction drive keeps doing what it was last told when the process that told it
dies: the PWM peripheral goes on pulsing at the last period with ``enable=1`` (measured:
still so 3 s after a SIGKILL of the driver), and the drive's ENA input stays where it was.
The driver's own watchdog dies with it. The supervisor is a second process that holds the
drive's enable while the driver shows it is alive, and switches the power stage off when

* the driver's process dies (a pidfd, so at once; the heartbeat names the process), or
* its heartbeat stops for ``timeout`` s of steady wall time (a hung or stopped process, an
  executor that no longer runs its timers).

A heartbeat from a live driver process (the same one after a stall, or its respawn) switches
it back on: what the drive then does is the driver's decision, and a driver that died while
active comes back latched off (docs/drivers.md). A heartbeat of a process seen to die (one
still queued when the death was noticed) never switches it back on.

:class:`PowerStageLogic` is the decision; :func:`process_identity` and :func:`open_pidfd` name
and watch a process so that a recycled pid is never mistaken for the driver.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

from mts_core.devices.sysfs import DeviceError, wait_for_path, write_text

HEARTBEAT_TIMEOUT = 0.15  # s: with a 20 ms heartbeat and a 10 ms check, off within 0.18 s
HEARTBEAT_PERIOD = 0.02  # s, how often the driver says it is alive (steady wall clock)
OFF_BUDGET = 0.2  # s, longest time from the driver's death or silence to the stage off
CLEAN_STAGES = ("shutdown", "finalized")  # a driver that said so stopped its output itself


@dataclass(frozen=True)
class ProcessIdentity:
    """A process, named so that a recycled pid does not match: pid, start time (clock ticks
    since boot) and the machine's boot id."""

    pid: int
    start_time: int
    boot_id: str


def boot_id() -> str:
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text(encoding="ascii").strip()
    except OSError:
        return ""


def start_time(pid: int) -> int | None:
    """The process's start time in clock ticks since boot (/proc/<pid>/stat field 22), or None
    when there is no such process."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text(encoding="ascii", errors="replace")
    except OSError:
        return None
    # field 2 (comm) is in parentheses and may hold spaces or parentheses itself
    fields = stat[stat.rfind(")") + 2 :].split()
    try:
        return int(fields[19])  # field 22, counted from field 3
    except (IndexError, ValueError):
        return None


def process_identity(pid: int | None = None) -> ProcessIdentity:
    pid = os.getpid() if pid is None else pid
    return ProcessIdentity(pid, start_time(pid) or 0, boot_id())


def open_pidfd(who: ProcessIdentity) -> int | None:
    """A pidfd of the process ``who`` names (readable once it has exited), or None when it is
    not on this machine, not there any more (or its pid now names another process), or the
    kernel has no pidfd_open (Linux < 5.3)."""
    if not who.boot_id or who.boot_id != boot_id() or who.pid <= 0:
        return None
    try:
        fd = os.pidfd_open(who.pid)
    except (OSError, AttributeError):
        return None
    # checked after opening: the pidfd holds that very process, so a match now is final
    if start_time(who.pid) != who.start_time:
        os.close(fd)
        return None
    return fd


@dataclass(frozen=True)
class Decision:
    """The power stage's state after an event: on or off, why, and whether that changed."""

    on: bool
    reason: str
    changed: bool
    clean: bool = False  # off because the driver stopped itself (said so in its last heartbeat)


class PowerStageLogic:
    """Heartbeats and deaths in, the power stage's state out (times: steady wall s).

    Before the first heartbeat nothing is supervised (``on`` with reason "waiting"): there
    is no driver whose output could be running.
    """

    def __init__(self, timeout: float = HEARTBEAT_TIMEOUT) -> None:
        if not (math.isfinite(timeout) and timeout > 0.0):
            raise ValueError(f"heartbeat timeout must be > 0 s, got {timeout}")
        self.timeout = timeout
        self.on = True
        self.reason = "waiting for the driver's heartbeat"
        self.cuts = 0  # off for a fault (death or silence), not a clean stop
        self.stale = 0  # heartbeats older than the timeout when they arrived, ignored
        self.driver: ProcessIdentity | None = None
        self.last_heartbeat = -math.inf
        self.last_stage = ""
        self._dead: set[ProcessIdentity] = set()

    def _set(self, on: bool, reason: str, clean: bool = False) -> Decision:
        changed = on != self.on
        self.on, self.reason = on, reason
        if changed and not on and not clean:
            self.cuts += 1
        return Decision(on, reason, changed, clean)

    def heartbeat(self, t: float, who: ProcessIdentity, stage: str, age: float | None = None) -> Decision:
        """A heartbeat arrived at t from the process ``who``, in lifecycle state ``stage``,
        ``age`` s after it was sent (None: not known, a driver on another machine).

        One older than the timeout is no sign of life: it was queued (the supervisor's
        process descheduled, DDS retrying) while the driver may already have gone silent, and
        taking it would switch a stage cut for that silence back on. It is ignored, and
        counted in ``stale``."""
        if who in self._dead:
            return Decision(self.on, self.reason, False)  # sent before it died, read only now
        if age is not None and age > self.timeout:
            self.stale += 1
            return Decision(self.on, self.reason, False)
        self.driver = who
        self.last_heartbeat = t
        self.last_stage = stage
        return self._set(True, f"driver alive (pid {who.pid}, {stage})")

    def died(self, who: ProcessIdentity) -> Decision:
        """The process ``who`` has exited."""
        self._dead.add(who)
        if who != self.driver:
            return Decision(self.on, self.reason, False)
        clean = self.last_stage in CLEAN_STAGES
        return self._set(
            False, f"driver process {who.pid} exited" + (" after its stop" if clean else ""), clean
        )

    def check(self, t: float) -> Decision:
        """At t: a driver silent for longer than the timeout switches the stage off."""
        if self.on and self.driver is not None and t - self.last_heartbeat > self.timeout:
            if self.last_stage in CLEAN_STAGES:  # it said it stopped, and fell silent
                return self._set(False, f"driver (pid {self.driver.pid}) stopped", clean=True)
            silent = (t - self.last_heartbeat) * 1e3
            return self._set(
                False, f"no heartbeat from the driver (pid {self.driver.pid}) for {silent:.0f} ms"
            )
        return Decision(self.on, self.reason, False)


class PwmCut:
    """The PWM channel's ``enable`` file, which the supervisor writes 0 to: the only thing
    that stops a PWM peripheral's pulses once the process that started them is gone."""

    def __init__(self, pwm_root: str | Path, chip: int, channel: int) -> None:
        self.enable = Path(pwm_root) / f"pwmchip{chip}" / f"pwm{channel}" / "enable"

    def off(self) -> bool:
        """Write enable=0; False when the channel is not exported (nothing is pulsing)."""
        if not self.enable.exists():
            return False
        write_text(self.enable, 0)
        return True


class EnableLine:
    """A sysfs GPIO line wired to the drive's ENA (or safe-torque-off) input, held by the
    supervisor: the drive is powered only while the line is at its enabling level."""

    def __init__(self, gpio_root: str | Path, line: int, active_low: bool = False) -> None:
        self.root = Path(gpio_root)
        self.line = line
        self.dir = self.root / f"gpio{line}"
        self.active_low = active_low

    def open(self, timeout: float = 1.0) -> None:
        if not self.dir.is_dir():
            write_text(self.root / "export", self.line)
            if not wait_for_path(self.dir / "value", timeout):
                raise DeviceError(f"exported GPIO {self.line} but {self.dir} did not appear")
        write_text(self.dir / "direction", "out")

    def set(self, on: bool) -> None:
        write_text(self.dir / "value", int(on != self.active_low))
