"""Friction laws of the nip, the guide and the bearings, with their slopes for the implicit
integrator.

Each contact law returns ``(F, dF/d(dv))``: the tangential force in N that a surface moving
faster by ``dv`` (m/s) exerts on the slower one, and its derivative with respect to ``dv``.
The bearing law (:func:`make_bearing`) returns a shaft's friction torque and its slope.

* ``coulomb``: the paper's law, F = mu N sgn(dv) (eqs. 3-5). sgn() is regularised linearly over
  ``coulomb_velocity`` so an implicit step can stick; below that speed the contact sticks.
  A pure Coulomb nip never slips in steady state unless the load exceeds mu N.
* ``creep``: elastic creep in Carter's form. With the slip ratio xi = dv / V (V the rolling
  speed) and the creep limit xi_c = 2 mu N / C(N),

      F = mu N (1 - (1 - |xi|/xi_c)^2) sgn(xi)   for |xi| < xi_c,   mu N sgn(xi) beyond,

  so F ~ C xi for small slip and F saturates smoothly at gross sliding. The creep coefficient
  C(N) = C_ref (N / N_ref)^n grows with the contact width (Hertz line contact: a ~ sqrt(N),
  n = 1/2). For a load F below mu N the steady slip ratio is
  xi = xi_c (1 - sqrt(1 - F / (mu N))) ~ F / C(N): it falls as N rises, and the slip
  dv = xi V grows with the rolling speed (and with the speed-dependent part of the load).
"""

from __future__ import annotations

import math
from collections.abc import Callable


def coulomb(dv: float, mu_n: float, v_eps: float) -> tuple[float, float]:
    """F = mu N sgn(dv), regularised: linear with slope mu N / v_eps for |dv| < v_eps."""
    if dv > v_eps:
        return mu_n, 0.0
    if dv < -v_eps:
        return -mu_n, 0.0
    k = mu_n / v_eps
    return k * dv, k


def creep(dv: float, v_roll: float, mu_n: float, c_creep: float, v_min: float) -> tuple[float, float]:
    """Carter creep law. ``v_roll`` m/s rolling speed (floored at ``v_min``), ``mu_n`` = mu N in
    N, ``c_creep`` = C(N) in N per unit slip ratio. Returns (F, dF/d(dv))."""
    if mu_n <= 0.0:
        return 0.0, 0.0
    vr = v_roll if v_roll > v_min else v_min
    xi = dv / vr
    xi_c = 2.0 * mu_n / c_creep
    a = abs(xi)
    if a >= xi_c:
        return (mu_n if xi > 0 else -mu_n), 0.0
    r = 1.0 - a / xi_c
    f = mu_n * (1.0 - r * r)
    slope = 2.0 * mu_n * r / (xi_c * vr)
    return (f if xi >= 0 else -f), slope


def creep_coefficient(normal_force: float, c_ref: float, n_ref: float, exponent: float) -> float:
    """C(N) = C_ref (N / N_ref)^exponent, N per unit slip ratio."""
    return c_ref * math.pow(max(normal_force, 0.0) / n_ref, exponent) if normal_force > 0 else 0.0


def steady_creep_slip_ratio(load: float, mu_n: float, c_creep: float) -> float:
    """The steady slip ratio that carries ``load`` (N) through a creep contact (1 = gross)."""
    if load >= mu_n:
        return math.inf
    xi_c = 2.0 * mu_n / c_creep
    return xi_c * (1.0 - math.sqrt(1.0 - load / mu_n))


def law_with_regime(
    dv: float, v_roll: float, mu_n: float, coulomb_law: bool, c_creep: float, v_min: float, v_eps: float
) -> tuple[float, float, int]:
    """(F, dF/d(dv), regime) of the creep or Coulomb law; regime 0 = within the creep (or
    stick) band, +1 / -1 = gross sliding forwards / backwards. The integrator re-linearises
    when a step ends in another regime than it started from (a Newton step)."""
    if coulomb_law:
        if dv > v_eps:
            return mu_n, 0.0, 1
        if dv < -v_eps:
            return -mu_n, 0.0, -1
        k = mu_n / v_eps
        return k * dv, k, 0
    if mu_n <= 0.0:
        return 0.0, 0.0, 0
    vr = v_roll if v_roll > v_min else v_min
    xi_c = 2.0 * mu_n / c_creep
    xa = abs(dv) / vr
    if xa >= xi_c:
        return (mu_n, 0.0, 1) if dv > 0.0 else (-mu_n, 0.0, -1)
    r = 1.0 - xa / xi_c
    f = mu_n * (1.0 - r * r)
    return (f if dv >= 0.0 else -f), 2.0 * mu_n * r / (xi_c * vr), 0


Law = Callable[[float, float], tuple[float, float, int]]


def make_law(mu_n: float, coulomb_law: bool, c_creep: float, v_min: float, v_eps: float) -> Law:
    """``law(dv, v_roll) -> (F, dF/d(dv), regime)`` for one contact with its constants bound
    (the integrator's inner loop calls it several times per substep)."""
    if coulomb_law or mu_n <= 0.0:

        def coulomb_law_(dv: float, v_roll: float) -> tuple[float, float, int]:
            return law_with_regime(dv, v_roll, mu_n, True, c_creep, v_min, v_eps)

        if mu_n > 0.0:
            k = mu_n / v_eps

            def coulomb_fast(dv: float, v_roll: float) -> tuple[float, float, int]:
                if dv > v_eps:
                    return mu_n, 0.0, 1
                if dv < -v_eps:
                    return -mu_n, 0.0, -1
                return k * dv, k, 0

            return coulomb_fast
        return coulomb_law_
    xi_c = 2.0 * mu_n / c_creep

    def creep_fast(dv: float, v_roll: float) -> tuple[float, float, int]:
        vr = v_roll if v_roll > v_min else v_min
        xa = (dv if dv >= 0.0 else -dv) / vr
        if xa >= xi_c:
            return (mu_n, 0.0, 1) if dv > 0.0 else (-mu_n, 0.0, -1)
        r = 1.0 - xa / xi_c
        f = mu_n * (1.0 - r * r)
        return (f if dv >= 0.0 else -f), 2.0 * mu_n * r / (xi_c * vr), 0

    return creep_fast


Bearing = Callable[[float], tuple[float, float]]


def make_bearing(t_c: float, c_v: float, w_eps: float) -> Bearing:
    """``bearing(omega) -> (T_b, dT_b/d(omega))`` for one shaft, its constants bound.

    T_b (N m) is the bearings' friction torque resisting the shaft speed ``omega`` (rad/s),
    T_b1 and T_b2 of eqs. (3) and (5): Coulomb ``t_c`` (N m) plus viscous ``c_v`` (N m s/rad),
    T_b = t_c sgn(omega) + c_v omega, with sgn() regularised linearly over ``|omega| < w_eps``
    (rad/s) as the nip's Coulomb law is, so that an implicit step can bring the shaft to rest.
    The slope (N m s/rad) linearises T_b in the step. Both shafts use the same law; the
    integrator calls it every substep, hence the closure.
    """
    stick = t_c / w_eps + c_v  # N m s/rad, the slope inside the regularised band

    def bearing(omega: float) -> tuple[float, float]:
        if omega > w_eps:
            return t_c + c_v * omega, c_v
        if omega < -w_eps:
            return -t_c + c_v * omega, c_v
        return stick * omega, stick

    return bearing
