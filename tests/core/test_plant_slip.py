"""Open-loop slip of the plant over the paper's grid (normal force x roller speed, Fig. 5):
slip falls as the force rises and grows with speed, for both sheet models; it is a few
percent at 0.7 N and 60 mm/s; the paper's Coulomb law gives no steady slip."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mts_core.plant import Plant, PlantConfig

FORCES = (0.1, 0.3, 0.7, 1.0)  # N
SPEEDS = (0.030, 0.060, 0.120, 0.150)  # m/s
WINDOW = (0.06, 0.10)  # m, leading-edge positions over which the steady slip is averaged


def step_rate(plant: Plant, speed: float) -> float:
    """microsteps/s for a roller surface speed in m/s."""
    m = plant.config.motor
    return speed / (2 * math.pi * plant.R1) * m.full_steps_per_rev * m.microsteps


def steady_slip(model: str, force: float, speed: float, law: str = "creep", seed: int = 0) -> float:
    """Mean truth slip (m/s) while the leading edge is in WINDOW, open loop."""
    cfg = PlantConfig().with_overrides(
        {"sheet.model": model, "contact.normal_force": force, "contact.law": law}
    )
    plant = Plant(cfg, seed=seed)
    rate = step_rate(plant, speed)
    plant.feed_sheet()
    slips = []
    while plant.s < WINDOW[1]:
        truth = plant.step(rate, True, 0.002).truth
        if truth.sheet_position > WINDOW[0]:
            slips.append(truth.slip)
        assert plant.t < 10.0, "sheet did not reach the window"
    return float(np.mean(slips))


@pytest.mark.parametrize("model", ["rigid", "flexible"])
def test_slip_falls_with_force_and_grows_with_speed(model: str) -> None:
    grid = np.array([[steady_slip(model, f, v) for v in SPEEDS] for f in FORCES])
    assert np.all(grid > 0.0)
    assert np.all(np.diff(grid, axis=0) < 0.0), f"slip not strictly decreasing with force:\n{grid}"
    assert np.all(np.diff(grid, axis=1) > 0.0), f"slip not strictly increasing with speed:\n{grid}"


@pytest.mark.parametrize("model", ["rigid", "flexible"])
def test_slip_at_the_control_point_is_a_few_percent(model: str) -> None:
    slip = steady_slip(model, 0.7, 0.060)
    assert 0.01 < slip / 0.060 < 0.06  # 1 % .. 6 % of the roller speed


def test_open_loop_slip_is_reproducible_by_seed() -> None:
    a = steady_slip("rigid", 0.7, 0.060, seed=7)
    b = steady_slip("rigid", 0.7, 0.060, seed=7)
    assert a == b


def test_coulomb_law_gives_no_steady_slip() -> None:
    """The paper's sgn() law: the load is far below mu N, so the sheet sticks to the roller."""
    slip = steady_slip("rigid", 0.7, 0.060, law="coulomb")
    assert abs(slip) < 2e-4  # m/s: within the sgn() regularisation band, 15x below the creep slip
