"""A calibration run on the simulated rig: one sheet past the line sensors, open loop.

``mts calibrate lut --sim`` builds a table from it; the tests check the table against the
plant's true line positions, which the run also returns.
"""

from __future__ import annotations

import math

from mts_core.estimation.calibration import CalibrationError, Edge
from mts_core.estimation.lut import LineTable


def simulate_run(
    speed: float, seed: int, sample_period: float = 2e-3, settle: float = 0.3
) -> tuple[list[Edge], LineTable]:
    """Run the plant core open loop at a constant roller surface speed (m/s) and return the
    edges of one whole sheet and the plant's true line table."""
    from mts_core.plant.config import load_plant_config
    from mts_core.plant.plant import Plant

    if not (math.isfinite(speed) and 0.0 < speed <= 0.5):
        raise CalibrationError(f"speed must be in (0, 0.5] m/s, got {speed}")
    plant = Plant(load_plant_config(), seed=seed)
    rate = speed / plant.R1 / plant.step_angle  # microsteps/s
    t_ramp = 0.2
    t = 0.0
    while t < t_ramp + settle:  # ramp the stepper up, let the rollers settle
        plant.step(rate * min(1.0, (t + sample_period) / t_ramp), True, sample_period)
        t += sample_period
    plant.feed_sheet()
    edges: list[Edge] = []
    length = plant.config.sheet.length
    t_max = t + 3.0 * (length + 0.02) / speed
    while t < t_max:
        sample = plant.step(rate, True, sample_period)
        t += sample_period
        edges.extend(sample.line_edges)
        if plant.s - plant.config.line_sensors.x_sensor > float(plant.lines.trailing[-1]) + 1e-3:
            break
    else:
        raise CalibrationError(f"the simulated sheet did not pass the sensors within {t_max:.1f} s")
    return edges, LineTable.from_pattern(plant.lines)
