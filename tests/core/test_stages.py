"""The per-sample stages the nodes and the core loop share (mts_core.estimation.stage,
mts_core.control.stage): their rules, as pure functions of their inputs."""

from __future__ import annotations

import math

import pytest
from mts_core.control import Controller, ControllerConfig, SheetSample
from mts_core.control.stage import ControllerStage
from mts_core.estimation.estimator import Estimate
from mts_core.estimation.stage import EstimatorStage
from mts_core.scenarios import Timeline


def _estimate(t: float) -> Estimate:
    # a real Estimate: the stage is compiled (mts_core.compiled), which checks what it is given
    return Estimate(t, 0.0, 0.0, 0.0, 0.0, True, 1.0, False, -1, 0, 0)


class _Est:
    """An estimator that accepts edges of sensor 0 and records the hints it was given."""

    def __init__(self) -> None:
        self.hints: list[int | None] = []
        self.edges: list[float] = []

    def on_edge(self, t: float, sensor: int, rising: bool) -> Estimate | None:
        self.edges.append(t)
        return _estimate(t) if sensor == 0 else None

    def predict(self, t: float) -> Estimate:
        return _estimate(t)

    def set_direction(self, d: int | None) -> None:
        self.hints.append(d)


def test_estimator_stage_feeds_the_edges_in_order_and_flags_a_sample_without_an_accepted_one() -> None:
    est = _Est()
    stage = EstimatorStage(est, check_table=False)  # a stand-in without a line table
    e = stage.on_sample(1.0, [(0.9991, 0, True), (0.9995, 1, False)])
    assert est.edges == [0.9991, 0.9995] and e.t == 1.0 and e.extrapolated is False
    assert stage.on_sample(1.002, [(1.0011, 1, True)]).extrapolated is True  # only a refused edge
    assert stage.on_sample(1.004, []).extrapolated is True
    stage.on_rollers(0.06)
    stage.on_rollers(-0.06)
    stage.direction_from_rollers = False
    stage.on_rollers(0.06)
    assert est.hints == [1, -1, None]


def test_the_real_time_path_per_edge_and_at_the_output_rate_is_the_sampled_path() -> None:
    """The gpio backend's path (an estimate per accepted edge, a prediction at the output
    rate) through the same stage and a real estimator gives the sampled path's states."""
    from mts_core.estimation.counting import make_estimator
    from mts_core.estimation.estimator import EstimatorConfig
    from mts_core.estimation.lut import LineTable
    from mts_core.lines import generate

    table = LineTable.from_pattern(generate(seed=0))
    v = 0.06  # m/s; both sensors see every line's leading (rising) and trailing (falling) edge
    edges = sorted(
        (float(x) / v + 0.05, sensor, rising)
        for lead, trail in zip(table.leading[:40], table.trailing[:40], strict=True)
        for x, rising in ((lead, True), (trail, False))
        for sensor in (0, 1)
    )
    sampled = EstimatorStage(make_estimator(EstimatorConfig(table=table)))
    live = EstimatorStage(make_estimator(EstimatorConfig(table=table)))
    t, i, seen = 0.0, 0, 0
    while i < len(edges):
        t = round(t + 0.002, 9)
        batch = []
        while i < len(edges) and edges[i][0] <= t:
            batch.append(edges[i])
            i += 1
        a = sampled.on_sample(t, batch)
        accepted = [x for x in (live.on_edge(*edge) for edge in batch) if x is not None]
        b = live.predict(t)
        seen += len(accepted)
        assert (a.position, a.velocity, a.sheet_present) == (b.position, b.velocity, b.sheet_present)
    assert seen > 20 and abs(b.velocity - v) < 1e-3 * v, (seen, b.velocity)


def _sheet(t: float, v: float = 0.058) -> SheetSample:
    return SheetSample(t, v, 0.0, True, 1.0)


def test_controller_stage_applies_the_targets_from_its_origin_and_refuses_late_samples() -> None:
    ctl = Controller(ControllerConfig(controller="pi", target_speed=0.06))
    on_sim_time = ControllerStage(ctl, Timeline([(1.0, 0.08)]), origin=0.0)
    on_sim_time.on_sample(0.998, _sheet(0.998), None)
    assert ctl.config.target_speed == pytest.approx(0.06)
    on_sim_time.on_sample(1.000, _sheet(1.000), None)
    assert ctl.config.target_speed == pytest.approx(0.08)  # due at t = 1.0 on sim time
    assert on_sim_time.late(0.999) and not on_sim_time.late(1.000) and not on_sim_time.late(1.002)

    ctl2 = Controller(ControllerConfig(controller="pi", target_speed=0.06))
    real_time = ControllerStage(ctl2, Timeline([(1.0, 0.08)]), origin=None)
    real_time.on_sample(5000.0, _sheet(5000.0), None)  # wall time: the origin is the first sample
    real_time.on_sample(5000.998, _sheet(5000.998), None)
    assert ctl2.config.target_speed == pytest.approx(0.06)
    real_time.on_sample(5001.0, _sheet(5001.0), None)
    assert ctl2.config.target_speed == pytest.approx(0.08)
    assert ControllerStage(ctl2).last_command_t == -math.inf
