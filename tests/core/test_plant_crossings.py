"""The line sensor's crossings along a sample's path (LineSensorModel.crossings_path, what the
plant's step calls) against the per-substep reference (LineSensorModel.crossings): the same
edges, times and order, forward, backward and turning within a sample."""

from __future__ import annotations

import random

import pytest
from mts_core.plant.devices import LineSensorModel

from mts_core import lines


def reference(
    sens: LineSensorModel, u: list[float], t0: float, h: float, sensor: int
) -> list[tuple[float, int, bool]]:
    out = []
    for k in range(len(u) - 1):
        for frac, rising in sens.crossings(u[k], u[k + 1]):
            out.append((t0 + h * (k + frac), sensor, rising))
    return out


@pytest.mark.parametrize("seed", range(6))
def test_path_crossings_equal_the_substep_reference(seed: int) -> None:
    rng = random.Random(seed)
    pattern = lines.generate(seed=seed)
    sens = LineSensorModel(pattern, 0.5e-3, 0.5, 0.2e-3 * seed)
    found = 0
    for _ in range(400):
        n = rng.randint(2, 12)
        u = [rng.uniform(-0.01, 0.3)]
        step = rng.choice([1e-5, 1e-4, 1e-3])
        for _ in range(n - 1):
            # mostly forward, sometimes back (a sheet held back, a racing rotor's rebound)
            u.append(u[-1] + rng.gauss(0.3 * step, step))
        if rng.random() < 0.1:
            u[rng.randrange(1, n)] = u[0]  # a substep that does not move
        got = sens.crossings_path(u, 1.5, 2.5e-4, 1)
        assert got == reference(sens, u, 1.5, 2.5e-4, 1)
        found += len(got)
    assert found > 50  # the trajectories do cross edges, both ways


def test_an_edge_crossed_back_and_forth_is_reported_each_time() -> None:
    sens = LineSensorModel(lines.generate(seed=0), 0.5e-3, 0.5)
    e = sens.positions[10]
    u = [e - 1e-5, e + 1e-5, e - 1e-5, e + 2e-5]
    got = sens.crossings_path(u, 0.0, 1.0, 0)
    assert [r for _, _, r in got] == [sens.starts[10], not sens.starts[10], sens.starts[10]]
    assert got == reference(sens, u, 0.0, 1.0, 0)
