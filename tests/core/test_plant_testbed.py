"""The test-bed profile, one effect at a time, against closed forms (docs/plant.md,
"The test-bed profile"). Each test switches on a single effect and switches the others off."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mts_core.devices.stepper import StepperGeometry
from mts_core.plant import Plant, PlantConfig
from mts_core.plant.contact import creep_coefficient, steady_creep_slip_ratio

NONE = {
    "testbed.daq_rate": 0.0,
    "testbed.sensor_response": 0.0,
    "testbed.runout_driving": 0.0,
    "testbed.runout_driven": 0.0,
    "testbed.adjuster_stiffness": 0.0,
    "testbed.encoder_torque": 0.0,
    "testbed.encoder_inertia": 0.0,
    "testbed.detent_torque": 0.0,
    "line_sensors.jitter": 0.0,
    "load_cells.noise": 0.0,
}
T = 0.002  # s, sample period
RATE = StepperGeometry().step_rate(0.06)  # microsteps/s for 60 mm/s


def only(**effect: float) -> PlantConfig:
    over: dict[str, float | str] = {"profile": "testbed", **NONE}
    over.update({f"testbed.{k}": v for k, v in effect.items()})
    return PlantConfig().with_overrides(over)


def ideal() -> PlantConfig:
    return PlantConfig().with_overrides({"line_sensors.jitter": 0.0, "load_cells.noise": 0.0})


def run(plant: Plant, seconds: float, sheet: bool = True) -> list:
    if sheet:
        plant.feed_sheet()
    return [plant.step(RATE, True, T) for _ in range(round(seconds / T))]


def test_the_ideal_profile_ignores_the_testbed_section() -> None:
    a = Plant(PlantConfig().with_overrides({"testbed.runout_driving": 1e-4, "testbed.daq_rate": 50.0}))
    b = Plant(PlantConfig())
    sa, sb = run(a, 1.0), run(b, 1.0)
    assert [s.truth for s in sa] == [s.truth for s in sb]
    assert [s.line_edges for s in sa] == [s.line_edges for s in sb]


def test_testbed_with_every_effect_off_is_the_ideal_plant() -> None:
    sa, sb = run(Plant(only()), 1.0), run(Plant(ideal()), 1.0)
    assert [s.truth for s in sa] == [s.truth for s in sb]


def test_runout_modulates_the_surface_speed_by_e_over_r_at_the_shaft_rate() -> None:
    """An eccentricity e on radius R: contact radius R + e cos(theta), so at a steady shaft speed
    the surface speed swings by +-e/R once per revolution (38 um on 10 mm: +-0.38 %)."""
    e, R = 38e-6, 0.010
    plant = Plant(only(runout_driving=e))
    samples = run(plant, 3.0, sheet=False)[500:]  # no sheet, after the start-up ramp
    v = np.array([s.truth.driving_roller_speed for s in samples])
    t = np.array([s.t for s in samples])
    amp = 0.5 * (v.max() - v.min()) / v.mean()
    assert amp == pytest.approx(e / R, rel=0.03)
    # one cycle per revolution: the fundamental of the spectrum is at omega / (2 pi)
    spec = np.abs(np.fft.rfft(v - v.mean()))
    f = np.fft.rfftfreq(v.size, T)
    f_shaft = v.mean() / R / (2 * math.pi)
    assert f[np.argmax(spec)] == pytest.approx(f_shaft, abs=1.0 / (t[-1] - t[0]))


def test_adjuster_force_follows_the_runout_as_k_e() -> None:
    """Position-set adjuster of stiffness k: N = N_set + k (e1 cos(th1 + p1) + e2 cos(th2 + p2))."""
    k, e1, e2 = 1000.0, 38e-6, 20e-6
    plant = Plant(only(adjuster_stiffness=k, runout_driving=e1, runout_driven=e2))
    for th1, th2 in [(0.0, 0.0), (1.0, 2.5), (3.0, -1.0)]:
        want = 0.7 + k * (e1 * math.cos(th1 + 0.0) + e2 * math.cos(th2 + 2.0))
        assert plant.nip_force(th1, th2, sheet_in_nip=True) == pytest.approx(want, rel=1e-12)


def test_adjuster_force_steps_by_k_t_when_the_sheet_enters_and_the_load_cells_see_it() -> None:
    """Without a sheet the adjuster's spring is k t less compressed: N = N_set - k t; the sheet
    (t = 0.1 mm) entering the nip adds k t = 0.1 N at k = 1000 N/m, on both load cells."""
    k, t_sheet = 1000.0, 1e-4
    plant = Plant(only(adjuster_stiffness=k))
    samples = run(plant, 0.6)
    before = [s for s in samples if not s.truth.sheet_in_nip and s.t < 0.3]
    inside = [s for s in samples if s.truth.sheet_in_nip]
    assert before and inside
    assert before[-1].truth.normal_force == pytest.approx(0.7 - k * t_sheet, rel=1e-9)
    assert inside[-1].truth.normal_force == pytest.approx(0.7, rel=1e-9)
    lc = plant.config.load_cells
    cells_before = [s.load_cells for s in before if s.load_cells is not None][-1]
    cells_inside = [s.load_cells for s in inside if s.load_cells is not None][-1]
    step = (cells_inside[0] - cells_before[0]) / lc.scale  # N, left cell carries half
    assert step == pytest.approx(0.5 * k * t_sheet, abs=1.5 / lc.scale)


def test_daq_sampling_delays_every_edge_uniformly_within_one_sample() -> None:
    """A DAQ at f_s sees a switch at its next sample instant: each edge time becomes
    ceil(t f_s) / f_s, an error uniform in [0, 1/f_s)."""
    fs = 1000.0
    ideal_edges = [e for s in run(Plant(ideal()), 2.0) for e in s.line_edges]
    daq_edges = [e for s in run(Plant(only(daq_rate=fs)), 2.0) for e in s.line_edges]
    assert len(ideal_edges) == len(daq_edges) > 300
    err = np.array([d[0] - i[0] for d, i in zip(daq_edges, ideal_edges, strict=True)])
    assert [d[1:] for d in daq_edges] == [i[1:] for i in ideal_edges]
    assert err.min() >= -1e-9 and err.max() < 1.0 / fs + 1e-9
    for d, _, _ in daq_edges:
        assert d * fs == pytest.approx(round(d * fs), abs=1e-6)  # on the DAQ's sample grid
    # uniform: mean 1/(2 fs), standard deviation 1/(sqrt(12) fs), quartiles near 1/4, 3/4
    assert err.mean() == pytest.approx(0.5 / fs, rel=0.1)
    assert err.std() == pytest.approx(1.0 / (math.sqrt(12.0) * fs), rel=0.1)
    q1, q3 = np.quantile(err * fs, [0.25, 0.75])
    assert q1 == pytest.approx(0.25, abs=0.08) and q3 == pytest.approx(0.75, abs=0.08)


def test_sensor_response_delays_every_edge_by_its_time() -> None:
    d = 0.5e-3
    ideal_edges = [e for s in run(Plant(ideal()), 1.0) for e in s.line_edges]
    delayed = [e for s in run(Plant(only(sensor_response=d)), 1.0) for e in s.line_edges]
    n = min(len(ideal_edges), len(delayed))
    assert n > 100
    for a, b in zip(ideal_edges[:n], delayed[:n], strict=True):
        assert b[0] - a[0] == pytest.approx(d, abs=1e-12)


def test_encoder_drag_makes_the_driven_roller_lag_the_sheet_by_its_creep() -> None:
    """Driven shaft drag T (bearing + encoder) is carried by the nip: F2 = T / R2 in steady
    running, so the driven roller creeps behind the sheet by the slip ratio xi of the creep law
    (xi = dv / V, V = (v + v2) / 2): v2 = v (1 - xi/2) / (1 + xi/2). The encoder's rotor adds
    its inertia to the shaft's."""
    tq = 1.5e-4
    plant = Plant(only(encoder_torque=tq, encoder_inertia=4e-6))
    cfg = plant.config
    assert plant.J2 == pytest.approx(3 * 0.010 * 0.010**2 / 2 + 2.5e-7 + 4e-6, rel=1e-12)
    s = run(plant, 2.5)[-1].truth
    assert s.sheet_in_nip
    ro, co = cfg.rollers, cfg.contact
    omega2 = s.driven_roller_speed / ro.radius_driven
    load = (ro.bearing_torque_driven + tq + ro.bearing_viscous_driven * omega2) / ro.radius_driven
    c = creep_coefficient(co.normal_force, co.creep_coefficient, co.normal_force_ref, co.creep_exponent)
    xi = steady_creep_slip_ratio(load, co.mu_driven * co.normal_force, c)
    want = s.sheet_velocity * (1 - xi / 2) / (1 + xi / 2)
    assert s.driven_roller_speed == pytest.approx(want, rel=2e-3)
    assert (s.sheet_velocity - s.driven_roller_speed) / s.sheet_velocity > 0.02  # a few %: visible


def test_detent_torque_moves_a_held_rotor_off_its_microstep_by_the_torque_balance() -> None:
    """A held rotor (field fixed) with detent T_d sin(4 N_r theta) settles where the field's
    spring T_po sin(N_r (theta_f - theta)) balances it (closed form solved by bisection)."""
    td = 0.02
    cfg = PlantConfig().with_overrides(
        {"profile": "testbed", **NONE, "testbed.detent_torque": td, "contact.normal_force": 0.0}
    )
    plant = Plant(cfg)
    sa = plant.step_angle
    n_r = plant.n_r
    micro = 3  # field 3 microsteps ahead of a full step: the detent pulls the rotor back
    plant.step(micro / T, True, T)  # issue three microsteps
    for _ in range(1500):
        plant.step(0.0, True, T)
    theta_f = micro * sa
    t_po = cfg.motor.holding_torque

    def balance(th: float) -> float:
        return t_po * math.sin(n_r * (theta_f - th)) - td * math.sin(4 * n_r * th)

    lo, hi = 0.0, theta_f
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if balance(mid) > 0:
            lo = mid
        else:
            hi = mid
    # the bearing's Coulomb torque leaves a dead band of T_b / (T_po N_r) around the balance
    band = cfg.rollers.bearing_torque_driving / (t_po * n_r)
    assert abs(plant.theta1 - lo) <= band + 1e-9
    assert abs(plant.theta1 - theta_f) > 0.5 * td * math.sin(4 * n_r * theta_f) / (t_po * n_r)


@pytest.mark.parametrize("period", [0.002, 0.005])
def test_runout_with_a_sheet_in_the_nip_holds_the_mean_slip_at_any_sample_period(period: float) -> None:
    """Several substeps per sample (5 ms: three) must integrate run-out as one does: the mean
    slip over whole revolutions stays that of the round rollers (the modulation averages out
    to first order), and no sample diverges."""
    rate = StepperGeometry().step_rate(0.03)

    def slip(cfg: PlantConfig) -> np.ndarray:
        p = Plant(cfg)
        p.feed_sheet()
        out = []
        for _ in range(round(2.2 / period)):
            s = p.step(rate, True, period)
            if s.t > 0.1:  # whole revolutions: 2.1 s at 30 mm/s is one turn of a 10 mm roller
                out.append(s.truth.slip_percent)
        return np.array(out)

    round_ = slip(only())
    eccentric = slip(only(runout_driving=38e-6, runout_driven=38e-6))
    assert np.all(np.abs(eccentric) < 10.0)
    assert eccentric.mean() == pytest.approx(round_.mean(), rel=0.05)
