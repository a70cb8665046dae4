"""Device models and the stepper: encoders, HX711 load cells, line sensors, micro-stepping,
pull-out torque and lost steps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mts_core.plant import Plant, PlantConfig
from mts_core.plant.devices import encoder_count

DT = 0.002


def feed_rate(plant: Plant, speed: float) -> float:
    m = plant.config.motor
    return speed / (2 * math.pi * plant.R1) * m.full_steps_per_rev * m.microsteps


def test_encoder_counts_x4_and_wraps_modulo_2_32() -> None:
    assert encoder_count(2 * math.pi, 10000) == 10000  # 2500 ppr x4
    assert encoder_count(-2 * math.pi / 10000, 10000) == 2**32 - 1  # one count backwards wraps


def test_half_a_revolution_of_microsteps_turns_the_rotor_half_a_turn() -> None:
    """1600 microsteps (half a rev at 200 x 16) at 800 microsteps/s, then hold: the rotor
    ends within a tenth of a microstep of pi, the encoder reads 5000 counts."""
    plant = Plant(PlantConfig())
    for _ in range(1000):  # 2 s at 800/s = 1600 microsteps
        sample = plant.step(800.0, True, DT)
    for _ in range(250):
        sample = plant.step(0.0, True, DT)
    microstep = 2 * math.pi / 3200
    assert plant.theta1 == pytest.approx(math.pi, abs=0.1 * microstep)
    assert sample.encoder_counts[0] == pytest.approx(5000, abs=1)
    assert sample.truth.lost_steps == 0


def ramp_to(plant: Plant, rate: float, seconds: float = 1.0) -> None:
    n = int(seconds / DT)
    for k in range(n):
        plant.step(rate * (k + 1) / n, True, DT)


def test_pull_out_torque_falls_with_step_rate_and_overload_loses_steps() -> None:
    """A 0.25 N m load is carried at 200 full steps/s (pull-out ~0.40 N m) but not at
    3000 full steps/s (pull-out 0.40 / sqrt(1 + 4) = 0.18 N m): steps are lost."""
    load = -0.25  # N m, against the feeding direction
    slow = Plant(PlantConfig().with_overrides({"contact.normal_force": 0.0}))
    ramp_to(slow, 200 * 16)
    for _ in range(500):
        s = slow.step(200 * 16, True, DT, load_torque=load)
    assert s.truth.lost_steps == 0
    assert abs(s.truth.load_angle) < math.pi / 2
    fast = Plant(PlantConfig().with_overrides({"contact.normal_force": 0.0}))
    ramp_to(fast, 3000 * 16)
    before = fast.truth().lost_steps
    for _ in range(500):
        s = fast.step(3000 * 16, True, DT, load_torque=load)
    assert before == 0
    assert s.truth.lost_steps > 0
    assert s.truth.lost_steps % 4 == 0  # an electrical cycle is 4 full steps


def test_load_cells_convert_at_80_hz_and_read_half_the_normal_force() -> None:
    cfg = PlantConfig().with_overrides({"contact.normal_force": 0.7})
    plant = Plant(cfg, seed=1)
    readings = [s.load_cells for s in (plant.step(0.0, False, DT) for _ in range(1000)) if s.load_cells]
    assert len(readings) == pytest.approx(80 * 2.0, abs=1)
    lc = cfg.load_cells
    left = np.array([r[0] for r in readings])
    right = np.array([r[1] for r in readings])
    assert np.mean(left) == pytest.approx(lc.offset_left + lc.scale * 0.35, abs=3 * lc.noise)
    assert np.mean(right) == pytest.approx(lc.offset_right + lc.scale * 0.35, abs=3 * lc.noise)
    assert np.std(left) == pytest.approx(lc.noise, rel=0.3)


def run_sheet(
    cfg: PlantConfig, seed: int = 0
) -> tuple[Plant, list[tuple[float, int, bool]], list[tuple[float, float]]]:
    plant = Plant(cfg, seed=seed)
    rate = feed_rate(plant, 0.06)
    ramp_to(plant, rate, 0.2)
    plant.feed_sheet()
    edges: list[tuple[float, int, bool]] = []
    track: list[tuple[float, float]] = [(plant.t, plant.s)]
    while plant.s < cfg.sheet.length:
        sample = plant.step(rate, True, DT)
        edges += sample.line_edges
        track.append((plant.t, plant.s))
    return plant, edges, track


def test_line_sensors_see_every_line_edge_for_about_4_6_s_at_60_mm_s() -> None:
    plant, edges, track = run_sheet(PlantConfig())
    n = plant.lines.n_lines
    for sensor in (0, 1):
        mine = [e for e in edges if e[1] == sensor]
        assert len(mine) == 2 * n
        assert [e[2] for e in mine] == [True, False] * n  # dark line entered, then left
        duration = mine[-1][0] - mine[0][0]
        assert duration == pytest.approx(4.6, abs=0.25)


def test_edge_times_place_the_true_line_positions_within_the_jitter() -> None:
    """s(t_edge) - x_sensor = the line edge position (spot centre on the edge, threshold 1/2),
    within the timestamp jitter times the speed."""
    plant, edges, track = run_sheet(PlantConfig())
    t, s = np.array(track).T
    lead = [e[0] for e in edges if e[1] == 0 and e[2]]
    u = np.interp(lead, t, s) - plant.config.line_sensors.x_sensor
    err = u - plant.lines.leading
    assert np.max(np.abs(err)) < 6 * plant.config.line_sensors.jitter * 0.06 + 2e-6


def test_sheet_skew_shifts_the_second_sensor() -> None:
    skew = 0.01
    plant, edges, track = run_sheet(PlantConfig().with_overrides({"line_sensors.sheet_skew": skew,
                                                                    "line_sensors.jitter": 0.0}))  # fmt: skip
    t, s = np.array(track).T
    t0 = np.array([e[0] for e in edges if e[1] == 0 and e[2]])
    t1 = np.array([e[0] for e in edges if e[1] == 1 and e[2]])
    shift = np.interp(t1, t, s) - np.interp(t0, t, s)
    assert np.mean(shift) == pytest.approx(0.050 * math.tan(skew), rel=0.01)


def test_line_pattern_and_noise_are_reproducible_by_seed() -> None:
    a = run_sheet(PlantConfig(), seed=5)[1]
    b = run_sheet(PlantConfig(), seed=5)[1]
    c = run_sheet(PlantConfig(), seed=6)[1]
    assert a == b
    assert a != c


def test_the_plants_gauss_draws_the_librarys_stream_to_the_bit() -> None:
    """devices.gauss (the line edges' jitter, the load cells' noise) is CPython's algorithm
    compiled: the same draws, interleaved with the library's own gauss and random calls on
    one generator (where it would not be, the check at import falls back to the library's
    method, and this test says so)."""
    import random

    from mts_core.plant import devices

    assert devices.gauss is devices._gauss  # this CPython: the compiled path is the one used
    ours, lib = random.Random("mts-plant-noise-3"), random.Random("mts-plant-noise-3")
    for k in range(5000):
        if k % 7 == 3:
            assert ours.gauss(0.0, 2.0) == lib.gauss(0.0, 2.0)
        elif k % 11 == 5:
            assert ours.random() == lib.random()
        else:
            assert devices.gauss(ours, 1e-4, 2e-5) == lib.gauss(1e-4, 2e-5)
