"""The line velocity estimator's per-sample job, ROS-free: the one wiring of the estimator that
the node (mts_nodes.line_velocity_estimator, its lockstep and sim paths) and the core loop
(mts_core.simulation.closed_loop) both run.

Per sample: the sample's line edges go to the estimator in order, then the state at the
sample's instant is predicted, flagged ``extrapolated`` when no edge of the sample was
accepted. Between samples the driving roller's speed gives the direction hint (the sheet moves
the way the driving roller turns: an overdue edge after a stall of the samples is not the
sheet turning back); it reaches the estimator after the sample's edges, in the graph (the
encoder reader's message comes after the plant's edges) as here.

The fused method's fast channel, the driven roller's encoder (``on_encoder``), comes as the
direction hint does, after the sample's edges: a sample's edges enter the fit once the encoder
sample after them has come (their shaft angles interpolated), in both wirings.

Every edge of a sheet (those the method drops too) also goes to the line table's check
(:mod:`mts_core.estimation.tablecheck`: does the table's spacing fingerprint match the sheet's
edges?), whatever the method: ``table_check.verdict``.

On the rig's real-time path (the node's gpio backend) there are no samples: each edge is
estimated as it comes (:meth:`EstimatorStage.on_edge`) and the state is predicted at the
node's fixed output rate (:meth:`EstimatorStage.predict`), through the same stage.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

from mts_core.estimation.estimator import Estimate, direction_hint
from mts_core.estimation.tablecheck import TableCheck


class EstimatorStage:
    """``est``: the estimator (kalman, counting or fused: mts_core.estimation.counting.make_estimator);
    ``direction_from_rollers``: take the direction hint from the driving roller (the node's
    parameter of that name); ``check_table``: run the line table's check (off only where the
    table is the simulated sheet's true one, which it cannot fail)."""

    def __init__(self, est: Any, direction_from_rollers: bool = True, check_table: bool = True) -> None:
        self.est = est
        self.direction_from_rollers = direction_from_rollers
        # None: not checked (the core loop on the plant's true line positions)
        self.table_check = TableCheck(est.config.table) if check_table else None

    def on_sample(self, t: float, edges: Iterable[tuple[float, int, bool]]) -> Estimate:
        """One sample: its edges (time s, sensor, rising), then the state at ``t`` (s)."""
        accepted = False
        for te, sensor, rising in edges:
            if self.on_edge(te, sensor, rising) is not None:
                accepted = True
        e = self.predict(t)
        e.extrapolated = not accepted
        return e

    def on_edge(self, t: float, sensor: int, rising: bool) -> Estimate | None:
        """One edge (time s, sensor 0|1, rising) as it comes: the estimate it gives, or None
        when the estimator does not accept it."""
        est = self.est
        e: Estimate | None = est.on_edge(t, int(sensor), bool(rising))
        if self.table_check is not None and (e is not None or est.present):  # every edge of a sheet
            self.table_check.on_edge(t, sensor, rising, est.sheets, est.joined_sheets)
        return e

    def predict(self, t: float) -> Estimate:
        """The state at ``t`` (s) from what the estimator holds (a sheet that has gone: the
        table check's verdict over all of it)."""
        e: Estimate = self.est.predict(t)
        if self.table_check is not None:
            if self._present and not e.sheet_present:
                self.table_check.finish()
            self._present = e.sheet_present
        return e

    _present = False  # the sheet present at the last prediction

    def on_rollers(self, driving: float) -> None:
        """The driving roller's surface speed (m/s) of the sample: the direction hint."""
        self.est.set_direction(direction_hint(driving) if self.direction_from_rollers else None)

    def on_encoder(
        self, t: float, driven_angle: float, driven_rate: float, driving_angle: float = math.nan
    ) -> None:
        """The driven roller's shaft angle (rad) and rate (rad/s) latched at ``t`` (s), with the
        driving shaft's angle (rad; nan: not known): the fused method's fast channel (the
        line-only methods ignore it)."""
        self.est.on_encoder(t, driven_angle, driven_rate, driving_angle)
