"""The controller's per-sample job, ROS-free: the one wiring of the law that the
fuzzy_controller node and the core loop (mts_core.simulation.closed_loop) both run.

Per sample: the scenario's target changes due by then (their times count from ``origin``:
0 on sim time, the lockstep graph's and the core loop's clock; the first sample's time in
real time), then :meth:`Controller.step` on the sheet and roller samples. A sheet sample
older than a command already sent is :meth:`late` (real time: the backlog of an estimator
that was paused while the keepalives ran): the moment it answers has passed, and answered,
its old stamp would make the driver drop the command as backwards.
"""

from __future__ import annotations

import math

from mts_core.control.config import ControlStep, RollersLike, SheetLike
from mts_core.control.controller import Controller
from mts_core.scenarios import Timeline


class ControllerStage:
    def __init__(self, ctl: Controller, targets: Timeline | None = None, origin: float | None = 0.0) -> None:
        self.ctl = ctl
        self.targets = targets if targets is not None else Timeline([])
        self.origin = origin  # s; None: the first sample's time
        self.last_command_t = -math.inf  # s, the latest sample a command answered

    def late(self, t: float) -> bool:
        """A sample at ``t`` (s) is older than a command already sent: answer it with none."""
        return t < self.last_command_t

    def on_sample(
        self, t: float, sheet: SheetLike | None, rollers: RollersLike | None
    ) -> tuple[float, ControlStep]:
        """The command (m/s) and the step's record for the samples at ``t`` (s)."""
        if self.origin is None:
            self.origin = t
        for v in self.targets.due(t - self.origin):
            self.ctl.set_target(v)  # the scenario's target change (within the node's limits)
        cmd, st = self.ctl.step(t, sheet, rollers)
        self.last_command_t = max(self.last_command_t, t)
        return cmd, st
