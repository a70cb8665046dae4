"""Stamped inputs: the drop-and-count gate every stamped input passes (non-finite values,
stamps going backwards or off the clock), and the one stamp <-> seconds (and ns) conversion."""

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from builtin_interfaces.msg import Time
from mts_core.values import finite
from rclpy.clock import Clock

from mts_nodes.framework.diagnostics import Diagnostics

# s: a stamp further than this from the node's clock, ahead or behind, is not a measurement of
# now (a wrong clock, a corrupt or hostile message). Wide enough for a lockstep graph whose
# /clock runs up to clock_period (<= 1 s) behind the sample stamps.
STAMP_HORIZON = 2.0
# s: on the wall clock (real time, the rig) a stamp further than this ahead of the node's
# clock is not obeyed either. Sender and receiver read one clock (one host, or hosts kept in
# step by chrony/PTP to well under a millisecond) and a message only ages in transit, so a
# stamp from the future is a wrong clock or a forged message: one stamped +1.9 s used to take
# the drive over (0.25 m/s) and lock the real commander out, edges stamped +1.9 s blinded
# the estimator. 20 ms is 10 periods of the 500 Hz loop. On sim time the samples may run up
# to clock_period ahead of /clock, and STAMP_HORIZON bounds both sides.
AHEAD_HORIZON = 0.02
# s (wall): a stream whose every sample has been "backwards" this long is taken up again.
RESYNC_AFTER = 0.5


@dataclass(eq=False)
class InputGate:
    """One input topic's guard. A sample is dropped and counted on the node's diagnostics when

    * its values are not all finite (``nonfinite``);
    * with ``clock`` (the node's rclpy Clock, or a function giving now in s): its stamp t (s)
      is more than ``horizon`` behind the clock's now, or ahead of it by more than ``ahead``
      (default: AHEAD_HORIZON on an rclpy clock not on sim time, else ``horizon``) (``far``;
      default name: ``backwards`` with "backwards" replaced by "far"). Skipped while the
      clock reads 0 (sim time before the first /clock). Such a stamp never becomes ``last_t``;
    * its stamp is earlier than the last one accepted (``backwards``). A stream that stays
      backwards, every sample dropped so for ``resync_after`` wall seconds, is taken up
      again at its current stamp (counted ``resync``, default "backwards" -> "resync"): a
      stamp accepted a little ahead cannot hold the input off for longer than that.

    ``last_t`` is the newest accepted stamp."""

    diag: Diagnostics
    nonfinite: str
    backwards: str
    far: str = ""
    resync: str = ""
    clock: Clock | Callable[[], float] | None = None
    horizon: float = STAMP_HORIZON
    ahead: float | None = None
    resync_after: float = RESYNC_AFTER
    last_t: float = field(default=-math.inf, init=False)
    _backwards_since: float | None = field(default=None, init=False)  # monotonic s of the first drop in a row

    def __post_init__(self) -> None:
        self.far = self.far or self.backwards.replace("backwards", "far")
        self.resync = self.resync or self.backwards.replace("backwards", "resync")

    def ahead_limit(self) -> float:
        """s a stamp may be ahead of the clock's now (see the class)."""
        if self.ahead is not None:
            return self.ahead
        if isinstance(self.clock, Clock) and not getattr(self.clock, "ros_time_is_active", False):
            return AHEAD_HORIZON
        return self.horizon

    def off_clock(self, t: float) -> bool:
        """True when stamp t (s) is more than ``horizon`` behind the clock's now or more than
        ``ahead_limit()`` ahead of it."""
        if self.clock is None:
            return False
        now = clock_seconds(self.clock.now()) if isinstance(self.clock, Clock) else self.clock()
        return now != 0 and (now - t > self.horizon or t - now > self.ahead_limit())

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
    """builtin_interfaces/Time to seconds (float)."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def clock_seconds(now: Any) -> float:
    """An rclpy Time (a clock's ``now()``) in seconds (float)."""
    return float(now.nanoseconds * 1e-9)


def stamp_to_ns(stamp: Any) -> int:
    """builtin_interfaces/Time to integer nanoseconds: an exact key (lockstep pairs samples by it)."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(t: int) -> Time:
    """Integer nanoseconds to builtin_interfaces/Time."""
    sec, nsec = divmod(int(t), 1_000_000_000)
    return Time(sec=sec, nanosec=nsec)


def sec_to_stamp(t: float) -> Time:
    """Seconds (float) to builtin_interfaces/Time, nanoseconds rounded."""
    sec = math.floor(t)
    nsec = int(round((t - sec) * 1e9))
    if nsec >= 1_000_000_000:
        sec += 1
        nsec -= 1_000_000_000
    return Time(sec=int(sec), nanosec=nsec)
