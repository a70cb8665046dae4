"""A fitted plant's 95 % intervals in a Monte Carlo set: each named parameter drawn normal
around the plant's value with sd = (high - low) / 3.92, clipped to its physical limits,
after the set's own draws (which stay what they were)."""

from __future__ import annotations

import numpy as np
import pytest
from mts_core.experiment import Experiment
from mts_core.montecarlo import DRAWN, Uncertain, draw_uncertain, monte_carlo_set, uncertain_parameters
from mts_core.plant import PlantConfig


def test_a_draw_is_normal_around_the_value_with_the_intervals_spread() -> None:
    u = Uncertain(value=0.58, low=0.55, high=0.61)
    assert u.sd == pytest.approx(0.06 / 3.92, rel=1e-3)
    rng = np.random.default_rng(1)
    v = np.array([u.draw(rng) for _ in range(20000)])
    assert v.mean() == pytest.approx(0.58, abs=3 * u.sd / np.sqrt(v.size))
    assert v.std() == pytest.approx(u.sd, rel=0.03)
    assert np.mean((v >= 0.55) & (v <= 0.61)) == pytest.approx(0.95, abs=0.01)  # it is a 95 % interval


def test_a_draw_is_clipped_to_the_parameters_limits() -> None:
    (u,) = uncertain_parameters(PlantConfig(), {"contact.mu_driving": (0.0, 1.9)}).values()
    assert u.value == 0.44 and u.limits == (0.0, 2.0)
    rng = np.random.default_rng(2)
    v = np.array([u.draw(rng) for _ in range(5000)])
    assert v.min() == 0.0 and v.max() <= 2.0 and np.mean(v == 0.0) > 0.05  # the tail below 0 clipped


def test_intervals_are_drawn_around_the_plants_values_in_name_order() -> None:
    cfg = PlantConfig().with_overrides({"contact.creep_coefficient": 0.58})
    intervals = {"testbed.adjuster_stiffness": (1150.0, 1290.0), "contact.creep_coefficient": (0.55, 0.61)}
    u = uncertain_parameters(cfg, intervals)
    assert u["contact.creep_coefficient"].value == 0.58 and u["testbed.adjuster_stiffness"].value == 1000.0
    a = draw_uncertain(np.random.default_rng(3), u)
    b = draw_uncertain(np.random.default_rng(3), dict(reversed(list(u.items()))))
    assert a == b and list(a) == sorted(intervals)


def test_a_set_with_intervals_keeps_every_other_draw_and_labels_the_new_ones() -> None:
    base = Experiment(controller="pi", seconds=1.0)
    cfg = PlantConfig()
    u = uncertain_parameters(
        cfg, {"contact.creep_coefficient": (0.55, 0.61), "contact.mu_driving": (0.4, 0.5)}
    )
    plain, fitted = monte_carlo_set(50, 5, base), monte_carlo_set(50, 5, base, uncertain=u)
    for p, f in zip(plain, fitted, strict=True):
        pp, fp = dict(p.plant), dict(f.plant)
        # the set's own draws are unchanged, but the one the file's interval replaces
        assert {k: v for k, v in fp.items() if k not in u} == {
            k: v for k, v in pp.items() if k != "contact.mu_driving"
        }
        assert (f.normal_force, f.target, f.seed) == (p.normal_force, p.target, p.seed)
        assert f.extra["contact.creep_coefficient"] == fp["contact.creep_coefficient"]
        assert f.extra["mu_roller"] == fp["contact.mu_driving"]  # the label says what ran
    creep = np.array([dict(f.plant)["contact.creep_coefficient"] for f in fitted])
    assert 0.60 < creep.mean() < 0.64 and 0.005 < creep.std() < 0.03  # around 0.62, sd 0.0153
    assert "contact.mu_driving" in DRAWN and "contact.creep_coefficient" not in DRAWN


def test_an_interval_for_the_normal_force_replaces_the_sets_force_draw() -> None:
    cfg = PlantConfig()
    u = uncertain_parameters(cfg, {"contact.normal_force": (0.65, 0.75)})
    sets = monte_carlo_set(40, 1, Experiment(controller="pi", normal_force=0.7), uncertain=u)
    forces = np.array([e.normal_force for e in sets])
    assert "contact.normal_force" not in dict(sets[0].plant)
    assert forces.std() < 0.04 and abs(forces.mean() - 0.7) < 0.01  # not the +-20 % uniform (sd 0.081)
    assert [e.extra["normal_force_n"] for e in sets] == list(forces)
