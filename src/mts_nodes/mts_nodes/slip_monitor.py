"""slip_monitor: rollers/surface_speeds and sheet/state to sheet/slip (mts_interfaces/Slip).

Input choice: rollers/surface_speeds (RollerSpeeds, already R1 * omega1 in m/s, from the same
encoder_reader that publishes rollers/joint_states), so no radius is duplicated here. One Slip
is published for every sheet/state, stamped with it, using the newest roller speed: slip =
R1 omega1 - v_sheet (m/s) and 100 slip / (R1 omega1) (%). valid = false when the estimator
sees no sheet or either input is older than ``max_age`` at that instant.
"""

from __future__ import annotations

import math

from mts_core.estimation.slip import slip
from rclpy.node import Node

from mts_interfaces.msg import RollerSpeeds, SheetState, Slip
from mts_nodes.framework import (
    SAMPLE_QOS,
    STATE_QOS,
    Diagnostics,
    InputGate,
    Mirror,
    Param,
    Parameters,
    run,
    stamp_to_sec,
)

# the core's SlipSample mirrors the message, field by field
SLIP = Mirror(Slip)

PARAMS = [
    Param("max_age", 0.05, "s, an input older than this makes the slip invalid", lo=1e-4, hi=60.0),
]


class SlipMonitor(Node):
    def __init__(self) -> None:
        super().__init__("slip_monitor")
        self.params = Parameters(self, PARAMS)
        self.diag = Diagnostics(self)
        self._roller: tuple[float, float] | None = None  # (stamp s, m/s)
        clock = self.get_clock()
        self._roller_gate = InputGate(
            self.diag, "nonfinite_roller_speed", "backwards_roller_stamp", clock=clock
        )
        self._sheet_gate = InputGate(self.diag, "nonfinite_sheet_speed", "backwards_sheet_stamp", clock=clock)
        self.pub = self.create_publisher(Slip, "sheet/slip", STATE_QOS)
        self.create_subscription(RollerSpeeds, "rollers/surface_speeds", self._on_rollers, SAMPLE_QOS)
        self.create_subscription(SheetState, "sheet/state", self._on_sheet, SAMPLE_QOS)

    def _on_rollers(self, msg: RollerSpeeds) -> None:
        t = stamp_to_sec(msg.header.stamp)
        if not self._roller_gate.accept(t, msg.driving):
            return
        self._roller = (t, float(msg.driving))

    def _on_sheet(self, msg: SheetState) -> None:
        if not math.isfinite(msg.quality):  # no measurement: never a valid slip
            self.diag.count("nonfinite_sheet_quality")
            return
        t = stamp_to_sec(msg.header.stamp)
        if not self._sheet_gate.accept(t, msg.velocity):
            return
        if self._roller is None:
            rt, rv, age = t, 0.0, math.inf
        else:
            rt, rv = self._roller
            age = abs(t - rt)
        s = slip(rv, float(msg.velocity), bool(msg.sheet_present), age, 0.0, self.params["max_age"])
        self.pub.publish(SLIP(s, msg.header.stamp))
        self.diag.kv["valid"] = s.valid
        self.diag.kv["slip_percent"] = round(s.slip_percent, 3)


def main(args: list[str] | None = None) -> int:
    return run(SlipMonitor, args)


if __name__ == "__main__":
    raise SystemExit(main())
