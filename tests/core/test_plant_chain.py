"""The flexible sheet's step (mts_core.plant.kernel.chain_step) against the dense tangent
system written out the way the step used to build it: the mass-matrix table A, the spring,
damper and gravity matrices, the floor contact's L^2 c_p c_r d_min(p,r); its O(n) L D L^T
(chain_solve) against numpy's dense solve of that matrix, for random chain states (angles,
rates, contact on some nodes and not on others, 1 to 400 free segments), in both builds; and
the dense fallback when the tangent matrix is not positive definite."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import pytest
from mts_core.plant import Plant, load_plant_config
from mts_core.plant import kernel as K

BUILDS = ["python", "numba"]
COUNTS = [1, 2, 3, 4, 5, 8, 13, 25, 50, 99, 150, 200, 257, 333, 400]


def _build(name: str) -> Any:
    if name == "numba":
        build = K.compiled()
        if build is K.REFERENCE:
            pytest.skip(f"numba unavailable: {K.NUMBA_ERROR}")
        return build
    return K.REFERENCE


def _chain_constants(n_segments: int = 400) -> Any:
    """The plant's flexible sheet (its sheet, joints, contact and floor), the same 297 mm cut
    into ``n_segments``: the step's Q_* constants."""
    base = load_plant_config(None).flexible
    cfg = load_plant_config(
        None,
        {
            "sheet.model": "flexible",
            "flexible.n_segments": n_segments,
            "flexible.segment_length": base.n_segments * base.segment_length / n_segments,
        },
    )
    chain = Plant(cfg, backend="python").chain
    assert chain is not None
    return chain._q.copy()


def _dense_system(
    theta: Any, omega: Any, n: int, q: Any, base_x: float, base_accel: float, h: float
) -> tuple[Any, Any, float, Any]:
    """(tangent matrix, right-hand side, floor reaction, contact flags) of one step, dense:
    M_pq = m L^2 A_pq cos(theta_p - theta_q), the tridiagonal spring and damper matrices
    (root spring 2k), gravity's stiffness, and the penalty contact L^2 c_p c_r d_min(p,r)."""
    L, m, k, cd, kc, cc, alpha, g = (
        q[i] for i in (K.Q_L, K.Q_M, K.Q_K, K.Q_C, K.Q_KC, K.Q_CC, K.Q_ALPHA, K.Q_G)
    )
    th, om = theta[:n], omega[:n]
    c, s = np.cos(th), np.sin(th)
    p = np.arange(n, dtype=np.float64)
    A = 0.5 + np.minimum.outer(p, p)
    np.fill_diagonal(A, 1.0 / 3.0 + p)
    M = m * L * L * A * (np.outer(c, c) + np.outer(s, s))
    kh = np.full(n, k)
    kh[n - 1] = 2.0 * k
    ch = kh * (cd / k)
    springs = np.zeros((n, n))
    damp = np.zeros((n, n))
    for i in range(n):  # phi_i = theta_i - theta_{i+1}; the root's phi = theta_{n-1}
        springs[i, i] += kh[i]
        damp[i, i] += ch[i]
        if i + 1 < n:
            springs[i + 1, i + 1] += kh[i]
            damp[i + 1, i + 1] += ch[i]
            springs[i, i + 1] = springs[i + 1, i] = -kh[i]
            damp[i, i + 1] = damp[i + 1, i] = -ch[i]
    pw = p + 0.5
    stiff = springs + np.diag(-m * L * pw * (base_accel * c + g * s))  # and gravity's, the base's
    Q = m * L * pw * (base_accel * s - g * c) - m * L * L * (s * (A @ (c * om**2)) - c * (A @ (s * om**2)))
    Q -= springs @ th + damp @ om
    # contact at the nodes (node i: the sum over segments j >= i)
    x = base_x + np.cumsum((L * c)[::-1])[::-1]
    y = np.cumsum((L * s)[::-1])[::-1]
    vy = np.cumsum((L * c * om)[::-1])[::-1]
    floor = np.array([K.REFERENCE.floor_height(xi, q[K.Q_FR], q[K.Q_FDROP], q[K.Q_FSTART]) for xi in x])
    pen = floor - y
    active = pen > 0.0
    fn = np.where(active, np.maximum(kc * pen - cc * vy, 0.0), 0.0)
    contact = np.zeros((n, n))
    if q[K.Q_FLOOR] > 0.0 and active.any():
        d = np.cumsum(active)  # active nodes at or distal of i
        contact = L * L * np.outer(c, c) * d[np.minimum.outer(np.arange(n), np.arange(n))]
        Q += L * c * np.cumsum(fn)
    w_k, w_c = h * h * alpha * alpha, h * alpha
    lhs = M + w_c * damp + w_k * stiff + (w_k * kc + w_c * cc) * contact
    rhs = h * (Q - alpha * h * (stiff @ om + kc * contact @ om))
    return lhs, rhs, float(fn.sum()), active


def _random_state(rng: np.random.Generator, n: int, L: float) -> tuple[Any, Any, float, float]:
    """A drooping, wavy chain (its tip some mm below the nip line, partly on the floor),
    rates of a few rad/s, the root anywhere in the first 30 mm past the nip."""
    droop = rng.uniform(0.5e-3, 6e-3) / (n * L)  # rad: the tip this far below the root, on average
    theta = -droop * rng.uniform(0.0, 2.0, n) + rng.normal(0.0, 0.05, n) * rng.uniform(0.0, 1.0)
    omega = rng.normal(0.0, 3.0, n)
    return theta, omega, rng.uniform(0.0, 30e-3), rng.normal(0.0, 0.5)


@pytest.mark.parametrize("build", BUILDS)
def test_the_chain_step_solves_the_dense_tangent_system(build: str) -> None:
    kern = _build(build)
    q = _chain_constants()
    L = q[K.Q_L]
    h = 0.002
    rng = np.random.default_rng(29)
    mixed = 0
    worst = 0.0
    for n in COUNTS:
        for _ in range(4):
            theta, omega, base_x, base_accel = _random_state(rng, n, L)
            lhs, rhs, fn_total, active = _dense_system(theta, omega, n, q, base_x, base_accel, h)
            mixed += bool(0 < active.sum() < n)
            work = np.zeros((K.N_CHAIN_WORK, 400))
            th, om = np.zeros(400), np.zeros(400)
            th[:n], om[:n] = theta, omega
            got_fn = kern.chain_step(th, om, n, q, base_x, base_accel, h, work)
            assert got_fn == pytest.approx(fn_total, rel=1e-12, abs=1e-15)
            # the right-hand side and the tangent matrix the solve sees
            b = work[K.W_Q, :n]
            assert np.linalg.norm(b - rhs) <= 1e-12 * np.linalg.norm(rhs), f"n {n}: right-hand side"
            h_gen = kern.chain_matrix(work, n)
            assert np.abs(h_gen - lhs).max() <= 1e-12 * np.abs(lhs).max(), f"n {n}: tangent matrix"
            # the O(n) solve against the dense one of the same matrix
            want = np.linalg.solve(lhs, rhs)
            d_om = work[K.W_X, :n]
            err = float(np.linalg.norm(d_om - want) / np.linalg.norm(want))
            worst = max(worst, err)
            assert err <= 1e-10, f"n {n}: d omega {err:.2e} from the dense solve's"
            assert np.abs(d_om - want).max() <= 1e-10 * np.abs(want).max()
            # and the step's update
            assert np.array_equal(om[:n], omega + d_om)
            assert np.array_equal(th[:n], theta + h * (omega + q[K.Q_ALPHA] * d_om))
            assert not th[n:].any() and not om[n:].any()
    assert mixed >= 0.6 * 4 * len(COUNTS), f"only {mixed} states with some nodes on the floor and some not"
    assert worst < 1e-12  # 5e-14 seen at 400 segments (the dense solve's own error is ~3e-14)


@pytest.mark.parametrize("build", BUILDS)
def test_an_indefinite_tangent_matrix_is_solved_densely(build: str) -> None:
    """A flat chain under a base acceleration of 10^5 m/s^2: the pseudo-force's stiffness
    outweighs the mass from the fourth segment on, a pivot turns negative, and the step
    solves by LU."""
    kern = _build(build)
    q = _chain_constants(99)
    n, h, base_accel = 40, 0.002, 1e5
    theta = np.zeros(99)
    omega = np.zeros(99)
    omega[:n] = np.linspace(0.0, 1.0, n)
    lhs, rhs, _, _ = _dense_system(theta, omega, n, q, 0.0, base_accel, h)
    assert np.linalg.eigvalsh(lhs).min() < 0.0
    work = np.zeros((K.N_CHAIN_WORK, 99))
    kern.chain_step(theta, omega, n, q, 0.0, base_accel, h, work)
    want = np.linalg.solve(lhs, rhs)
    got = work[K.W_X, :n].copy()
    assert np.linalg.norm(got - want) <= 1e-10 * np.linalg.norm(want)
    assert not kern.chain_solve(work, n)  # the structured solve refuses it
    assert all(math.isfinite(v) for v in theta[:n])


@pytest.mark.realtime  # a ratio of two timings: wall clock
def test_the_step_costs_linear_time() -> None:
    """No n x n work: the compiled step at 400 free segments costs under 10 times its cost
    at 100 (3.5 times measured, 14 against 4 us; a dense Cholesky's n^3 alone is 64 times)."""
    kern = _build("numba")
    q = _chain_constants()
    rng = np.random.default_rng(3)

    def cost(n: int) -> float:
        theta, omega, base_x, base_accel = _random_state(rng, n, q[K.Q_L])
        th, om = np.zeros(400), np.zeros(400)
        work = np.zeros((K.N_CHAIN_WORK, 400))
        best = math.inf
        for _ in range(7):
            th[:n], om[:n] = theta, omega
            t0 = time.perf_counter()
            for _ in range(200):
                kern.chain_step(th, om, n, q, base_x, base_accel, 1e-5, work)
            best = min(best, time.perf_counter() - t0)
        return best

    cost(100)  # warm
    assert cost(400) < 10.0 * cost(100)
