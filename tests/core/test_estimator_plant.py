"""The estimator on the plant's own edges (mts_core.plant.Plant open loop, 60 mm/s)."""

from __future__ import annotations

import numpy as np
from mts_core.estimation import Estimator, EstimatorConfig, LineTable
from mts_core.plant.config import load_plant_config
from mts_core.plant.plant import Plant


def test_plant_edges_give_the_plants_sheet_speed() -> None:
    plant = Plant(load_plant_config(), seed=0)
    est = Estimator(EstimatorConfig(table=LineTable.from_pattern(plant.lines)))
    rate = 0.06 / plant.R1 / plant.step_angle
    dt = 2e-3
    for k in range(250):
        plant.step(rate * min(1.0, (k + 1) / 100), True, dt)
    plant.feed_sheet()
    v_est, v_true, pos_err = [], [], []
    for _ in range(2500):
        s = plant.step(rate, True, dt)
        for t, sensor, rising in s.line_edges:
            est.on_edge(t, sensor, rising)
        e = est.predict(s.t)
        if e.sheet_present and 20 < e.line_index < plant.lines.n_lines - 1:
            v_est.append(e.velocity)
            v_true.append(s.truth.sheet_velocity)
            pos_err.append(e.position - (s.truth.sheet_position - plant.config.line_sensors.x_sensor))
    v_est, v_true = np.array(v_est), np.array(v_true)
    assert v_est.size > 1500 and est.edges_rejected == 0
    mean_err = abs(v_est.mean() - v_true.mean()) / v_true.mean()
    rms = float(np.sqrt(np.mean((v_est - v_true) ** 2)) / v_true.mean())
    print(f"plant at 60 mm/s: mean speed error {100 * mean_err:.3f} %, RMS vs the truth {100 * rms:.2f} %, "
          f"truth ripple {100 * v_true.std() / v_true.mean():.2f} %, max position error {1e6 * np.max(np.abs(pos_err)):.1f} um")  # fmt: skip
    assert mean_err < 0.002
    assert rms < 0.0015  # the plant's edges, its jitter, the true table
    assert np.max(np.abs(pos_err)) < 20e-6  # m
