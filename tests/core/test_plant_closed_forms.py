"""The plant checked against closed forms: roller spin-up, Coulomb block, cantilever sag
(small deflection and the large-deflection elastica), first natural frequency of a clamped
strip, and energy bookkeeping without friction."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mts_core.plant import Plant, PlantConfig
from mts_core.plant.config import FlexibleConfig, G
from mts_core.plant.flexible import SegmentChain

EI = 2.25e9 * 1e-4**3 / 12 * 0.210  # N m^2, the plant's sheet (plate reading, full width)


def frictionless(**extra: float) -> PlantConfig:
    over = {
        "rollers.bearing_torque_driving": 0.0,
        "rollers.bearing_viscous_driving": 0.0,
        "rollers.bearing_torque_driven": 0.0,
        "rollers.bearing_viscous_driven": 0.0,
        "contact.normal_force": 0.0,
    }
    over.update(extra)
    return PlantConfig().with_overrides(over)


def test_driving_roller_spins_up_under_constant_torque() -> None:
    """Coils off, no nip force, no bearing friction: omega = T t / J1, theta = T t^2 / (2 J1)."""
    plant = Plant(frictionless())
    torque = 1e-4  # N m
    for _ in range(500):
        plant.step(0.0, False, 0.002, load_torque=torque)
    t = plant.t
    alpha = torque / plant.J1
    assert plant.J1 == pytest.approx(
        5.7e-6 + 3 * 0.010 * 0.010**2 / 2 + 2.5e-7, rel=1e-12
    )  # I_G1 = M1 R1^2 / 2
    assert plant.omega1 == pytest.approx(alpha * t, rel=1e-9)
    assert plant.theta1 == pytest.approx(alpha * t * t / 2, rel=0.01)
    assert plant.omega2 == 0.0


def test_roller_pair_spins_up_together_through_the_nip() -> None:
    """With the rollers pressed together (no sheet) the pair accelerates as one body:
    omega = T t / (J1 + J2 (R1/R2)^2) within 1 %, the driven roller at the same surface speed."""
    plant = Plant(frictionless(**{"contact.normal_force": 0.7}))
    torque = 1e-4
    for _ in range(500):
        plant.step(0.0, False, 0.002, load_torque=torque)
    alpha = torque / (plant.J1 + plant.J2)
    assert plant.omega1 == pytest.approx(alpha * plant.t, rel=0.01)
    assert plant.R2 * plant.omega2 == pytest.approx(plant.R1 * plant.omega1, rel=0.01)


@pytest.mark.parametrize("mu", [0.2, 0.5])
def test_sheet_decelerates_under_coulomb_guide_friction(mu: float) -> None:
    """A free sheet on the guide at v0 stops after v0/(mu g), having slid v0^2/(2 mu g)."""
    plant = Plant(PlantConfig().with_overrides({"guide.mu": mu}))
    plant.feed_sheet()
    v0 = 0.1
    plant.s = s0 = plant.config.sheet.length + 0.01  # past the nip: coasting on the guide
    plant.v = v0
    dt = 0.0005
    t_stop = None
    while plant.t < 1.0:
        plant.step(0.0, False, dt)
        if t_stop is None and plant.v <= 1e-6:
            t_stop = plant.t
    assert t_stop is not None
    assert t_stop == pytest.approx(v0 / (mu * G), rel=0.01)
    assert plant.s - s0 == pytest.approx(v0**2 / (2 * mu * G), rel=0.01)
    assert abs(plant.v) < 1e-6  # stays stopped


def settle_cantilever(kappa: float, n: int = 40, length: float = 0.12) -> float:
    """Tip drop / length of a clamped chain with kappa = w L^3 / (E I), settled with damping."""
    mu = kappa * EI / (G * length**3)
    chain = SegmentChain(FlexibleConfig(n, length / n, damping_time=0.05, theta=1.0), EI, mu)
    chain.set_free(n)
    prev = 0.0
    for i in range(5000):
        chain.step(2e-3)
        if i % 200 == 199:
            y = chain.tip()[1]
            if abs(y - prev) < 1e-9 * length:
                break
            prev = y
    return -chain.tip()[1] / length


def test_cantilever_small_deflection_matches_w_l4_over_8ei() -> None:
    kappa = 0.05  # w L^3 / (E I): small deflection
    assert settle_cantilever(kappa) == pytest.approx(kappa / 8, rel=0.01)  # w L^4 / (8 E I) / L


@pytest.mark.parametrize(("kappa", "drop"), [(1.0, 0.12347), (4.0, 0.42516), (8.0, 0.64063)])
def test_cantilever_large_deflection_matches_the_elastica(kappa: float, drop: float) -> None:
    assert settle_cantilever(kappa) == pytest.approx(drop, rel=0.01)


def test_first_natural_frequency_of_a_clamped_strip() -> None:
    """omega1 = (beta1 L)^2 sqrt(EI / (rho A L^4)), beta1 L = 1.8751, within 1 %."""
    mu, length, n = 0.0168, 0.10, 40
    omega_theory = 1.8751**2 * math.sqrt(EI / (mu * length**4))
    chain = SegmentChain(FlexibleConfig(n, length / n, damping_time=1e-3, theta=0.5), EI, mu, gravity=0.0)
    chain.set_free(n)
    x = (np.arange(n)[::-1] + 0.5) / n  # distance of each segment from the clamp / L
    chain.theta[:n] = -0.01 * (2 * x - x * x)  # a static-deflection-like shape: mostly mode 1
    h = 5e-4
    ys = []
    for _ in range(int(8 * 2 * math.pi / omega_theory / h)):
        chain.step(h)
        ys.append(chain.tip()[1])
    y = np.array(ys)
    i = np.where((y[:-1] < 0) & (y[1:] >= 0))[0]
    crossings = (i + 1 + (-y[i]) / (y[i + 1] - y[i])) * h
    omega = 2 * math.pi / float(np.mean(np.diff(crossings)[1:]))
    assert omega == pytest.approx(omega_theory, rel=0.01)


def test_energy_is_conserved_without_friction_or_damping() -> None:
    """A strip released flat swings under gravity; kinetic + spring + gravity energy stays
    constant within 1 % of the largest kinetic energy reached."""
    length, n = 0.062, 30
    chain = SegmentChain(FlexibleConfig(n, length / n, damping_time=0.0, theta=0.5), EI, EI / (G * length**3))
    chain.set_free(n)
    e0 = sum(chain.energy())
    drift, kin_max = 0.0, 0.0
    for _ in range(2000):
        chain.step(2e-4)
        kin, spring, grav = chain.energy()
        drift = max(drift, abs(kin + spring + grav - e0))
        kin_max = max(kin_max, kin)
    assert kin_max > 1e-6  # it really swung
    assert drift < 0.01 * kin_max
