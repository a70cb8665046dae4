"""Friction laws of the nip, the guide and the bearings, with their slopes for the implicit
integrator: the laws as the plant's kernel computes them (:func:`mts_core.plant.kernel.nip_law`,
:func:`~mts_core.plant.kernel.bearing`, :func:`~mts_core.plant.kernel.coulomb_law`), and
helpers of their steady state.

Each contact law returns ``(F, dF/d(dv))``: the tangential force in N that a surface moving
faster by ``dv`` (m/s) exerts on the slower one, and its derivative with respect to ``dv``.
The bearing law returns a shaft's friction torque and its slope.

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

from mts_core.plant.kernel import REFERENCE

# C(N) = C_ref (N / N_ref)^exponent, N per unit slip ratio (the kernel's own function)
creep_coefficient = REFERENCE.creep_coefficient


def steady_creep_slip_ratio(load: float, mu_n: float, c_creep: float) -> float:
    """The steady slip ratio that carries ``load`` (N) through a creep contact (1 = gross)."""
    if load >= mu_n:
        return math.inf
    xi_c = 2.0 * mu_n / c_creep
    return xi_c * (1.0 - math.sqrt(1.0 - load / mu_n))
