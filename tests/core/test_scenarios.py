"""Scenarios: each event happens at its time, in the core loop as the graph's nodes apply it."""

from __future__ import annotations

import numpy as np
import pytest
from mts_core.plant import Plant, PlantConfig
from mts_core.scenarios import SCENARIOS, PlantEvents, Timeline, scenario
from mts_core.simulation.closed_loop import run_closed_loop


def test_timeline_hands_out_each_event_once_at_or_after_its_time() -> None:
    tl = Timeline([(0.5, "b"), (0.1, "a")])
    assert tl.due(0.0) == []
    assert tl.due(0.1) == ["a"]
    assert tl.due(0.4) == []
    assert tl.due(2.0) == ["b"]
    assert tl.due(3.0) == []


def test_unknown_scenario_names_the_known_ones() -> None:
    with pytest.raises(ValueError, match="constant, target_step"):
        scenario("nope")


def test_target_step_resolves_against_the_runs_target() -> None:
    sc = scenario("target_step", 0.06)
    assert sc.target_at(2.4, 0.06) == 0.06
    assert sc.target_at(2.5, 0.06) == pytest.approx(0.09)


def test_plant_events_feed_change_force_and_push_at_their_times() -> None:
    sc = SCENARIOS["sheet_train"]
    plant = Plant(PlantConfig())
    plant.feed_sheet()
    ev = PlantEvents(sc)
    ids = []
    while plant.t < 11.0:
        f = ev.apply(plant)
        assert f == 0.0
        plant.step(0.0, False, 0.002)
        ids.append((plant.t, plant.sheet_id))
    first = {sid: t for t, sid in reversed(ids)}
    assert first[2] == pytest.approx(5.3 + 0.002, abs=1e-9)
    assert first[3] == pytest.approx(10.6 + 0.002, abs=1e-9)
    fs = PlantEvents(SCENARIOS["force_step"])
    plant = Plant(PlantConfig())
    for _ in range(1300):
        fs.apply(plant)
        plant.step(0.0, False, 0.002)
    assert plant.normal_force == pytest.approx(0.4)
    assert SCENARIOS["load_pulse"].sheet_force_at(2.7) == -0.05
    assert SCENARIOS["load_pulse"].sheet_force_at(3.0) == 0.0


def test_a_downstream_pull_against_the_sheet_raises_the_slip_while_it_lasts() -> None:
    """Holding the sheet back with F adds F to the load the driving nip carries: the slip
    during the pulse exceeds the slip before it (open loop, ideal plant)."""
    run = run_closed_loop("open_loop", seconds=3.2, scenario="load_pulse")
    t, v = np.array(run.estimated_t), np.array(run.truth_all)
    before = v[(t > 2.2) & (t < 2.5)].mean()
    during = v[(t > 2.8) & (t < 3.0)].mean()
    assert during < before - 1e-4
