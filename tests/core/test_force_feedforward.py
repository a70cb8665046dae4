"""The nip force's feed-forward (``force_feedforward``): the slip map read at the force the
load cells measure, carried from the adjuster's setting by the map's local power law; which
reading a step may use (the graph's order of delivery must not matter); and closed loop on
the test-bed, where the adjuster's spring swings the force with the rollers' run-out."""

from __future__ import annotations

import math

import pytest
from mts_core.control import Controller, ControllerConfig, SheetSample
from mts_core.control.slipmap import SlipMap
from mts_core.data import data_file


def _map() -> SlipMap:
    return SlipMap.load(data_file("slip_map.csv"))


def test_the_shipped_map_s_slip_falls_about_as_the_creep_law_s_one_over_sqrt_n() -> None:
    """slip ~ N^-p with p from the map's two forces about the set force: the creep law's
    contact stiffness grows as sqrt N (docs/plant.md), so p is near 1/2 wherever the map is a
    creep; the 0.1 N row (stick-slip on the test-bed: 18-36 % slip) is not read at 0.2 N."""
    m = _map()
    for f in (0.2, 0.3, 0.5, 0.7, 1.0):
        for v in (0.03, 0.06, 0.09, 0.12, 0.15):
            assert 0.45 <= m.force_exponent(f, v) <= 0.62, (f, v)
    # between two forces the power law passes through both of the map's rows
    for v in (0.06, 0.12):
        assert m.roller_speed_at_force(0.2, 0.3, v) == pytest.approx(m.roller_speed(0.3, v), rel=1e-9)
        assert m.roller_speed_at_force(0.5, 0.7, v) == pytest.approx(m.roller_speed(0.7, v), rel=1e-9)
    # at the set force it is the map's own value, exactly; a lighter nip needs a faster roller
    assert m.roller_speed_at_force(0.2, 0.2, 0.12) == m.roller_speed(0.2, 0.12)
    lo, hi = m.roller_speed_at_force(0.2, 0.16, 0.12), m.roller_speed_at_force(0.2, 0.24, 0.12)
    assert lo > m.roller_speed(0.2, 0.12) > hi
    # a map of one force cannot tell: the force changes nothing
    one = SlipMap([(0.7, 0.06, 0.057), (0.7, 0.12, 0.113)])
    assert one.force_exponent(0.7, 0.06) == 0.0
    assert one.roller_speed_at_force(0.7, 0.5, 0.06) == one.roller_speed(0.7, 0.06)


def _ctl(**kw: object) -> Controller:
    cfg = dict(controller="fuzzy4", slip_feedforward=True, force_feedforward=True, slip_map_force=0.2,
               target_speed=0.12)  # fmt: skip
    cfg.update(kw)
    return Controller(ControllerConfig(**cfg))  # type: ignore[arg-type]


def test_a_step_reads_the_newest_force_stamped_before_the_previous_step() -> None:
    """A conversion within the sample's own period arrives with the sample (one on a sample
    instant, with either: a float's drift), and in the graph it may reach the controller before
    or after the sample's sheet state: a step reads only what was stamped before the step
    before it, so a run is the same whatever the order (and the core loop is the lockstep
    graph's twin)."""
    m = _map()
    ctl = _ctl()
    sheet = lambda t: SheetSample(t, 0.12)  # noqa: E731
    ctl.observe_force(0.0, 0.16)
    _, st = ctl.step(0.002, sheet(0.002), None)  # the first step: no previous step, the set force
    assert st.feedforward == m.roller_speed(0.2, 0.12) and math.isnan(ctl.nip_force)
    ctl.observe_force(0.003, 0.24)  # within the next sample's period
    _, st = ctl.step(0.004, sheet(0.004), None)  # reads 0.16 N (stamped before 0.002 s), not 0.24
    assert ctl.nip_force == 0.16
    assert st.feedforward == pytest.approx(m.roller_speed_at_force(0.2, 0.16, 0.12), rel=1e-12)
    ctl.observe_force(0.004, 0.18)  # on the previous step's instant: not before it
    _, st = ctl.step(0.006, sheet(0.006), None)
    assert ctl.nip_force == 0.24
    _, st = ctl.step(0.008, sheet(0.008), None)
    assert ctl.nip_force == 0.18
    # no reading for longer than force_timeout (0.25 s): the set force again
    _, st = ctl.step(0.4, sheet(0.4), None)
    assert math.isnan(ctl.nip_force) and st.feedforward == m.roller_speed(0.2, 0.12)
    assert ctl.force_missing == 2  # the first step and the stale one: what /diagnostics warns of
    # a step whose time went back holds the last command: it reads nothing and misses nothing
    ctl.step(0.3, sheet(0.3), None)
    assert ctl.force_missing == 2 and ctl.backwards == 1


def test_a_bad_or_absurd_reading_is_dropped_counted_or_bounded() -> None:
    m = _map()
    ctl = _ctl()
    sheet = lambda t: SheetSample(t, 0.12)  # noqa: E731
    ctl.step(0.0, sheet(0.0), None)
    ctl.observe_force(0.0, math.nan)
    assert ctl.invalid_inputs == 1
    ctl.step(0.002, sheet(0.002), None)
    assert math.isnan(ctl.nip_force)  # the NaN was never a reading
    ctl.observe_force(0.001, 5.0)  # the nip can not be at 25 times its setting: bounded at twice
    ctl.step(0.004, sheet(0.004), None)
    assert ctl.nip_force == 0.4 and ctl.nip_force_beyond == 5.0 and ctl.force_clamped == 1
    ctl.observe_force(0.003, 0.0)  # opened, or untared: half the setting
    ctl.step(0.006, sheet(0.006), None)
    assert ctl.nip_force == 0.1 and ctl.nip_force_beyond == 0.0 and ctl.force_clamped == 2
    ctl.observe_force(0.001, 0.21)  # before the newest: counted, and the history starts again
    assert ctl.backwards == 1
    ctl.step(0.008, sheet(0.008), None)
    assert ctl.nip_force == 0.21 and math.isnan(ctl.nip_force_beyond)
    # off (or without the slip map's feed-forward) the reading changes nothing
    for kw, ff in (
        ({"force_feedforward": False}, m.roller_speed(0.2, 0.12)),
        ({"slip_feedforward": False}, 0.12),
    ):
        c = _ctl(**kw)
        c.step(0.0, sheet(0.0), None)
        c.observe_force(0.0, 0.16)
        c.step(0.002, sheet(0.002), None)
        _, st = c.step(0.004, sheet(0.004), None)
        assert math.isnan(c.nip_force) and st.feedforward == ff, kw
