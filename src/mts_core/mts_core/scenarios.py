"""Scenarios: what happens to the rig during a run, on one timeline (docs/scenarios.md).

A scenario is data: when sheets are fed, when the target speed or the normal force changes,
when a downstream pair pulls or holds the sheet, and which paper grade runs. The simulated
plant (``sim_plant``), the controller (``fuzzy_controller``) and the core-only loop
(:func:`mts_core.simulation.closed_loop.run_closed_loop`) read the same definition by name and
apply its events at the first sample stamped at or after each event's time (s of simulated
time since the run started), so a lockstep graph run and a core run see the same scenario
sample for sample.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from mts_core.values import frozen_reduce

EPS = 1e-9  # s: an event at t applies to the sample stamped t


def _value_at(changes: tuple[tuple[float, float], ...], t: float, base: float) -> float:
    """The value in force at ``t`` (s) under the step changes ``(t_change, value)``: the value
    of the last change, in the order listed, at or before ``t`` (an event at t applies to the
    sample stamped t); ``base`` before any."""
    value = base
    for t_change, v in changes:
        if t + EPS >= t_change:
            value = v
    return value


@dataclass(frozen=True)
class Scenario:
    """One run's timeline (SI units; times in s since the run started).

    Attributes:
        name: the name ``--scenario`` takes.
        description: one line for ``--help`` and the docs.
        seconds: simulated time a run lasts (enough for the last sheet to leave the nip).
        feeds: times sheets are fed (the first at 0 is the run's own sheet).
        targets: (t, m/s) changes of the target sheet speed.
        forces: (t, N) changes of the total normal force (the adjuster was moved).
        sheet_forces: (t_start, t_end, N) a force on the sheet from a downstream pair
            (negative: it holds the sheet back), while the sheet is in the nip.
        plant: dotted plant parameters (SI) for the whole run, e.g. a paper grade.
    """

    name: str
    description: str
    seconds: float
    feeds: tuple[float, ...] = (0.0,)
    targets: tuple[tuple[float, float], ...] = ()
    forces: tuple[tuple[float, float], ...] = ()
    sheet_forces: tuple[tuple[float, float, float], ...] = ()
    plant: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))

    def seconds_at(self, target: float) -> float:
        """s, the run's length at the target ``target`` (m/s): ``seconds`` is for
        REFERENCE_SPEED; a slower sheet takes proportionally longer through the nip (a
        single-sheet run lasts until its tail has left at every speed; a train's feeds are
        timed, its length is its own)."""
        if len(self.feeds) > 1 or not (math.isfinite(target) and target > 0.0):
            return self.seconds
        return self.seconds * max(1.0, REFERENCE_SPEED / target)

    def target_at(self, t: float, base: float) -> float:
        """m/s, the target at ``t`` (``base`` before the first change)."""
        return _value_at(self.targets, t, base)

    def force_at(self, t: float, base: float) -> float:
        """N, the normal force at ``t`` (``base`` before the first change)."""
        return _value_at(self.forces, t, base)

    def sheet_force_at(self, t: float) -> float:
        """N, the downstream pair's force on the sheet at ``t``."""
        return sum(f for t0, t1, f in self.sheet_forces if t0 - EPS <= t < t1 - EPS)

    def feeds_between(self, t0: float, t1: float) -> int:
        """Number of sheets fed in (t0, t1] (the sheet at 0 is fed by the run itself)."""
        return sum(1 for tf in self.feeds if tf > 0.0 and t0 + EPS < tf <= t1 + EPS)

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        return frozen_reduce(self)  # pickled and copied compiled as interpreted


# m/s: the speed the scenarios' lengths are for (Scenario.seconds_at scales them to a run's)
REFERENCE_SPEED = 0.06

# Sheet at 60 mm/s: 294 mm take about 4.9 s through the nip; the line sensors read it for
# about 4.5 s. Events mid-sheet are at 2.5 s, inside the steady part of the first sheet at
# 60 mm/s (a slower run lasts longer, Scenario.seconds_at, but its events keep their times).
SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("constant", "one sheet at a constant target (the paper's experiments)", 5.5),
        Scenario(
            "target_step",
            "one sheet; the target steps from its value to 1.5 times it at t = 2.5 s (60 -> 90 mm/s)",
            5.0,
            targets=((2.5, math.nan),),  # nan: 1.5 x the run's target (resolved by with_target)
        ),
        Scenario(
            "sheet_train",
            "three sheets fed 5.3 s apart (a gap of about 20 mm at 60 mm/s between them)",
            16.0,
            feeds=(0.0, 5.3, 10.6),
        ),
        Scenario(
            "force_step",
            "one sheet; the normal force drops from its value to 0.4 N at t = 2.5 s (the adjuster moved)",
            5.5,
            forces=((2.5, 0.4),),
        ),
        Scenario(
            "heavy_paper",
            "one sheet of 160 g/m^2 coated card: 0.16 mm thick (and as stiff as its plate reading "
            "gives), roller friction 0.35 (coated paper runs smoother; assumption)",
            5.5,
            plant=MappingProxyType(
                {
                    "sheet.grammage": 0.160,
                    "sheet.thickness": 1.6e-4,
                    "contact.mu_driving": 0.35,
                    "contact.mu_driven": 0.35,
                }
            ),  # fmt: skip
        ),
        Scenario(
            "load_pulse",
            "one sheet; a downstream pair holds it back with 0.05 N from t = 2.5 s to 3.0 s",
            5.5,
            sheet_forces=((2.5, 3.0, -0.05),),
        ),
    )
}


def scenario(name: str, target: float | None = None) -> Scenario:
    """The scenario called ``name``; relative targets resolved against ``target`` (m/s).
    Raises ValueError naming the known scenarios."""
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r} (one of {', '.join(SCENARIOS)})")
    sc = SCENARIOS[name]
    if target is not None and any(math.isnan(v) for _, v in sc.targets):
        from dataclasses import replace

        sc = replace(sc, targets=tuple((t, 1.5 * target if math.isnan(v) else v) for t, v in sc.targets))
    return sc


class Timeline:
    """Events (t, value) handed out once each, by the first ``due(t)`` at or after their time."""

    def __init__(self, events: tuple[tuple[float, Any], ...] | list[tuple[float, Any]]) -> None:
        self._events = sorted(events, key=lambda e: e[0])
        self._next = 0

    def due(self, t: float) -> list[Any]:
        out = []
        while self._next < len(self._events) and self._events[self._next][0] <= t + EPS:
            out.append(self._events[self._next][1])
            self._next += 1
        return out


class PlantEvents:
    """What a scenario does to the plant, applied before each step from ``plant.t``: feeds
    (after the run's first sheet), normal-force changes and the downstream pair's force."""

    def __init__(self, sc: Scenario) -> None:
        self.scenario = sc
        self._feeds = Timeline([(t, None) for t in sc.feeds if t > 0.0])
        self._forces = Timeline(list(sc.forces))

    def apply(self, plant: Any) -> float:
        """Apply the events due at ``plant.t``; returns the sheet force (N) for the next step."""
        t = plant.t
        for _ in self._feeds.due(t):
            plant.feed_sheet()
        for n in self._forces.due(t):
            plant.set_normal_force(n)
        return self.scenario.sheet_force_at(t)
