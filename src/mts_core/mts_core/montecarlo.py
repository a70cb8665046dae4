"""Monte Carlo sets of experiments: the spread of real paper and of a built rig (docs/batch.md).

Sample i of a set is drawn from its own random stream, child i of
``numpy.random.SeedSequence(root).spawn(n)``: the set is the same whatever the number of
workers that run it, and sample i is the same sheet for every controller (common random
numbers: the controllers are compared on the same papers). Each draw is one set of plant
parameters (dotted names, SI) and the plant's own noise seed:

=====================  =========================================================  ==========
parameter              distribution                                               unit
=====================  =========================================================  ==========
sheet.grammage         uniform 0.060 .. 0.200 (60-200 g/m^2 office paper to card)  kg/m^2
sheet.thickness        grammage / density, density uniform 700 .. 900              m
                       (0.1 mm at 80 g/m^2, 800 kg/m^3); the plate bending
                       stiffness E t^3 / 12 follows the thickness
contact.mu_driving     uniform 0.30 .. 0.60, the driven roller the same            1
                       (one urethane on one paper)
guide.mu               uniform 0.10 .. 0.30                                        1
normal force           nominal x uniform 0.80 .. 1.20 (adjuster tolerance +-20 %)  N
testbed.runout_*       eccentricity uniform 0 .. 38e-6 each pair (0-76 um TIR),    m
                       phase uniform -pi .. pi (used by the testbed profile only)  rad
target speed           uniform 0.050 .. 0.080                                      m/s
seed                   the plant's noise seed, from the same stream                1
=====================  =========================================================  ==========

A plant known to intervals (a fitted rig twin's ``uncertainty:`` section, load_uncertainty)
adds one draw per named parameter, after those above (so the draws above, and every sample
of a set without intervals, stay what they were): normal around the plant's value with the
interval's spread, sd = (high - low) / 3.92 (a 95 % interval is +-1.96 sd), clipped to the
parameter's physical limits (:class:`Uncertain`). A parameter the table above draws is then
drawn from its interval instead (the normal force too: its interval replaces the +-20 %),
each on its own (an interval for contact.mu_driving leaves contact.mu_driven to the table).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from mts_core.experiment import Experiment
from mts_core.plant.config import PlantConfig, parameter_limits

Z95 = 1.959963984540054  # the standard normal's 97.5 % quantile: a 95 % interval is +-Z95 sd


@dataclass(frozen=True)
class Spread:
    """The ranges of the draws (SI); the defaults are the table above."""

    grammage: tuple[float, float] = (0.060, 0.200)  # kg/m^2
    density: tuple[float, float] = (700.0, 900.0)  # kg/m^3
    mu_roller: tuple[float, float] = (0.30, 0.60)  # 1
    mu_guide: tuple[float, float] = (0.10, 0.30)  # 1
    force_factor: tuple[float, float] = (0.80, 1.20)  # 1, times the nominal normal force
    runout: tuple[float, float] = (0.0, 38.0e-6)  # m, eccentricity (half the TIR)
    target: tuple[float, float] = (0.050, 0.080)  # m/s


def draw(rng: np.random.Generator, spread: Spread, nominal_force: float) -> dict[str, Any]:
    """One sample: plant overrides, normal force, target and seed (the order of the draws is
    fixed: a sample depends on its stream only)."""
    u = rng.uniform
    g = float(u(*spread.grammage))
    rho = float(u(*spread.density))
    mu = float(u(*spread.mu_roller))
    mu_g = float(u(*spread.mu_guide))
    force = nominal_force * float(u(*spread.force_factor))
    e1, e2 = float(u(*spread.runout)), float(u(*spread.runout))
    p1, p2 = float(u(-math.pi, math.pi)), float(u(-math.pi, math.pi))
    target = float(u(*spread.target))
    seed = int(rng.integers(0, 2**31 - 1))
    plant = {
        "sheet.grammage": g,
        "sheet.thickness": g / rho,
        "contact.mu_driving": mu,
        "contact.mu_driven": mu,
        "guide.mu": mu_g,
        "testbed.runout_driving": e1,
        "testbed.runout_driven": e2,
        "testbed.runout_phase_driving": p1,
        "testbed.runout_phase_driven": p2,
    }
    return {"plant": plant, "normal_force": force, "target": target, "seed": seed}


@dataclass(frozen=True)
class Uncertain:
    """A plant parameter known to a 95 % interval: drawn normal around ``value`` with
    sd = (high - low) / (2 x 1.96), clipped to the parameter's physical ``limits`` (SI)."""

    value: float
    low: float
    high: float
    limits: tuple[float, float] = (-math.inf, math.inf)

    @property
    def sd(self) -> float:
        return (self.high - self.low) / (2.0 * Z95)

    def draw(self, rng: np.random.Generator) -> float:
        """One value (one normal draw from ``rng``, whatever the clipping)."""
        v = self.value + self.sd * float(rng.standard_normal())
        return min(max(v, self.limits[0]), self.limits[1])


def uncertain_parameters(
    config: PlantConfig, intervals: Mapping[str, tuple[float, float]]
) -> dict[str, Uncertain]:
    """The parameters of ``intervals`` (dotted SI name -> (low, high), as load_uncertainty
    returns them) around their values in ``config``, each with its physical limits."""
    return {
        key: Uncertain(float(config.value(key)), float(lo), float(hi), parameter_limits(key))
        for key, (lo, hi) in intervals.items()
    }


def draw_uncertain(rng: np.random.Generator, uncertain: Mapping[str, Uncertain]) -> dict[str, float]:
    """One value of each uncertain parameter, in sorted name order (a sample depends on its
    stream and on which parameters are named, not on the order they were given in)."""
    return {key: uncertain[key].draw(rng) for key in sorted(uncertain)}


# the plant parameters each sample draws (the keys of draw()'s "plant"), besides the force
DRAWN = tuple(draw(np.random.default_rng(0), Spread(), 1.0)["plant"])


def monte_carlo_set(
    n: int,
    root: int = 0,
    base: Experiment | None = None,
    spread: Spread | None = None,
    uncertain: Mapping[str, Uncertain] | None = None,
) -> list[Experiment]:
    """``n`` experiments like ``base`` (its controller, profile, scenario, seconds, period,
    table, controller parameters) over the spread, and ``uncertain``'s parameters each
    drawn from its interval (uncertain_parameters); ``extra`` carries ``sample`` (its
    index) and the drawn values (an uncertain one under its dotted name), so a result row
    says which paper and rig it ran."""
    base = base or Experiment(controller="fuzzy4", seconds=5.0)
    spread = spread or Spread()
    out = []
    for i, child in enumerate(np.random.SeedSequence(root).spawn(n)):
        rng = np.random.default_rng(child)
        d = draw(rng, spread, base.normal_force)
        fitted = draw_uncertain(rng, uncertain or {})
        if "contact.normal_force" in fitted:  # the run's force, not a plant value under it
            d["normal_force"] = fitted.pop("contact.normal_force")
        d["plant"].update(fitted)
        plant = {**dict(base.plant), **d["plant"]}
        labels = {
            "sample": i,
            "controller": base.controller,
            "grammage_kg_m2": d["plant"]["sheet.grammage"],
            "thickness_m": d["plant"]["sheet.thickness"],
            "mu_roller": d["plant"]["contact.mu_driving"],
            "mu_guide": d["plant"]["guide.mu"],
            "normal_force_n": d["normal_force"],
            "runout_driving_m": d["plant"]["testbed.runout_driving"],
            "runout_driven_m": d["plant"]["testbed.runout_driven"],
            "target_speed_set_mps": d["target"],
            "seed": d["seed"],
            **fitted,
        }
        out.append(
            replace(
                base,
                normal_force=d["normal_force"],
                target=d["target"],
                seed=d["seed"],
                plant=tuple(sorted(plant.items())),
                extra={**base.extra, **labels},
            )
        )
    return out
