"""The plant's sample step as named sub-steps, compiled by numba, with the same source run by
the interpreter as the reference.

:class:`~mts_core.plant.plant.Plant` keeps one float64 workspace array (:func:`workspace`):
its state (``S_*`` slots), its constants (``P_*``), the line sensors' edges, an edge buffer
and the substep positions, as views of it. :func:`sample`, one call a sample, runs
:func:`advance`, which integrates the sample period over its substeps and writes the sheet
positions of every substep boundary into ``hist``, then :func:`line_edges`, which finds the
line sensors' edges along them (nothing when the sample ends inside the gate,
``S_GLO``..``S_GHI``). The physics is the module docstring of
:mod:`mts_core.plant.plant`; the sub-steps are:

* :func:`nip_force`, :func:`set_contact`: the normal force the adjuster's spring gives at
  the shafts' angles, and the contacts' constants at it;
* :func:`substeps`: how many, so that no substep is longer than ``max_substep`` nor turns the
  field or the rotor more than ``MAX_ELECTRICAL_ADVANCE`` rad (electrical), and a detent
  period gets ``DETENT_SUBSTEPS``;
* :func:`field_torque`: the stepper's field on its microstep and the rotor's torque,
  linearised in omega1' (the implicit motor spring);
* :func:`bearing`: a shaft's bearing friction and its slope;
* :func:`nip_law`: a contact's friction (creep or regularised Coulomb) and its slope;
* :func:`coulomb_law`: regularised Coulomb friction (the paper's nip law, the guide's);
* :func:`solve_nip`: the two nip forces with a sheet in the nip (predictor + damped Newton);
* :func:`solve_rollers`: the roller-on-roller force without a sheet (safeguarded Newton);
* :func:`load_angle`: the rotor's electrical lag and the steps lost;
* :func:`line_edges`: the edges both line sensors crossed along ``hist``, with their cursors
  and the gate (:func:`line_cursors`, :func:`set_gate`, :func:`search_right`), whose
  reference is :meth:`mts_core.plant.devices.LineSensorModel.crossings` substep by substep,
  here so that a sample with edges makes no Python objects but the edges' tuples;
* :func:`chain_step`, :func:`floor_height`: the flexible sheet's overhang, once per sample,
  O(n) in its free segments; :func:`chain_solve`: its tangent system by a structured
  L D L^T (:func:`chain_matrix`, :func:`chain_dense_solve`: the same matrix written out and
  solved densely, the fallback should it not be positive definite, and the tests' check).

Two builds of one source (:func:`compiled` and ``REFERENCE``): with numba every function is
compiled (``cache=True``: a new process loads the machine code from numba's cache) and calls
the compiled others; the reference is the same code objects bound to a namespace of the plain
functions, run by the interpreter (``Plant(..., backend="python")``, what the oracle tests
compare the compiled one with). Without numba both are the reference. The arithmetic is
Python's float arithmetic in both (no fastmath): the two agree to the last bits (only the
chain's dense fallback calls LAPACK, whose builds may round differently).
"""

from __future__ import annotations

import math
import os
import types
from typing import Any, Final

import numpy as np

TWO_PI = 2.0 * math.pi
MAX_ELECTRICAL_ADVANCE = 1.0  # rad (electrical) of field or rotor travel per substep
DETENT_SUBSTEPS = 8  # substeps per detent period (a full step) when detent torque is on
MAX_NEWTON = 30  # Newton iterations for the nip forces per substep (1-2 in steady running)

# --- state slots (one float64 array; integers are exact below 2**53) ----------------------
# The first N_READ slots are what the plant's step reads back after every sample (one
# tolist of a view of them: the truth, the encoders' angles, the edges found), the rest only
# the kernel (the rates, the Newton's warm start, the line sensors' cursors and gate).
# rad, rad, m, m/s
S_TH1: Final = 0
S_TH2: Final = 1
S_S: Final = 2
S_V: Final = 3
# N (nip, guide), N m
S_F1: Final = 4
S_F2: Final = 5
S_F3: Final = 6
S_TEM: Final = 7
# rad load angle, full steps lost
S_LOAD: Final = 8
S_LOST: Final = 9
# N, the normal force the nip carries now (adjuster, run-out, sheet)
S_NEFF: Final = 10
# m/s, the rollers' surface speeds at their contact radii (the truth's)
S_VR1: Final = 11
S_VR2: Final = 12
# m/s: the sheet's speed at the sample's start (the step's caller reads it with the rest)
S_V0: Final = 13
# the line edges the sample's search found (sample: line_edges' count, minus the count when
# the edge buffer is too small)
S_NEDGE: Final = 14
N_READ: Final = 15
# rad/s, rad/s
S_OM1: Final = 15
S_OM2: Final = 16
# field position (whole microsteps), fractional microsteps not issued
S_MICRO: Final = 17
S_ACC: Final = 18
# N, roller on roller
S_F12: Final = 19
# electrical cycles slipped
S_KWRAP: Final = 20
# 1: the nip's last solution (the next 6 slots) is valid
S_PREV: Final = 21
# slips, forces, slopes
S_P1: Final = 22
S_P2: Final = 23
S_PF1: Final = 24
S_PF2: Final = 25
S_PE1: Final = 26
S_PE2: Final = 27
# m: the sheet's position at the sample's start
S_S0: Final = 28
# the line sensors: per sensor the number of its edges at or behind its spot (the cursor),
# and the gate, the span of sheet coordinates at the spot (m) over which neither sensor
# crosses an edge from its cursor (line_edges' first test: most samples end inside it and
# look no further)
S_CUR0: Final = 29
S_CUR1: Final = 30
S_GLO: Final = 31
S_GHI: Final = 32
N_STATE: Final = 33

# --- constants ------------------------------------------------------------------------------
# m, m, kg m^2, kg m^2, kg
P_R1: Final = 0
P_R2: Final = 1
P_J1: Final = 2
P_J2: Final = 3
P_M: Final = 4
# run-out m, rad; detent N m
P_E1: Final = 5
P_E2: Final = 6
P_PH1: Final = 7
P_PH2: Final = 8
P_DETENT: Final = 9
P_SA: Final = 10
P_NR: Final = 11
P_MICROSTEPS: Final = 12
P_HOLD: Final = 13
P_CORNER: Final = 14
P_EMD: Final = 15
# s
P_MAXSUB: Final = 16
# bearing: Coulomb N m, viscous N m s, band rad/s, stick slope
P_BT1: Final = 17
P_BV1: Final = 18
P_BW1: Final = 19
P_BS1: Final = 20
P_BT2: Final = 21
P_BV2: Final = 22
P_BW2: Final = 23
P_BS2: Final = 24
P_VEPS: Final = 25
P_VMIN: Final = 26
P_LENGTH: Final = 27
P_COULOMB: Final = 28
# mu N (N), creep limits
P_MU1N: Final = 29
P_MU2N: Final = 30
P_MURRN: Final = 31
P_XI1: Final = 32
P_XI2: Final = 33
P_XIRR: Final = 34
# N, mu3 m g: the guide's friction limit under the whole (rigid) sheet
P_MUN3: Final = 35
# N set force, N/m adjuster stiffness, m sheet thickness
P_NSET: Final = 36
P_KADJ: Final = 37
P_THICK: Final = 38
# friction coefficients, mu_rr / mu_driving
P_MUD: Final = 39
P_MUV: Final = 40
P_MURR: Final = 41
P_RRRATIO: Final = 42
# creep coefficient C_ref (N), N_ref (N), exponent
P_CREF: Final = 43
P_NREF: Final = 44
P_CEXP: Final = 45
# the workspace's layout (sample): edges a line-sensor row holds, edges the edge buffer holds
P_NLINE: Final = 46
P_ECAP: Final = 47
N_PARAMS: Final = 48

# --- the line sensors' edges (line_edges' ``lines``, a (4, n) array: a row each) ------------
# sensor 0's edge positions (m from the sheet's leading edge, ascending), 1.0 where the edge
# starts a dark line in the sheet's direction; the same for sensor 1
L_POS0: Final = 0
L_START0: Final = 1
L_POS1: Final = 2
L_START1: Final = 3
N_LINES: Final = 4
# the edge buffer (line_edges' ``out``): three slots an edge, t_edge (s), sensor, rising (1.0)
E_SLOTS: Final = 3

# --- the flexible sheet's chain constants (mts_core.plant.flexible.SegmentChain) ------------
# m, kg, N m, N m s, N/m, N s/m, 1, m/s^2
Q_L: Final = 0
Q_M: Final = 1
Q_K: Final = 2
Q_C: Final = 3
Q_KC: Final = 4
Q_CC: Final = 5
Q_ALPHA: Final = 6
Q_G: Final = 7
# 1: a feed floor; its roller radius, guide drop, start (m)
Q_FLOOR: Final = 8
Q_FR: Final = 9
Q_FDROP: Final = 10
Q_FSTART: Final = 11
N_CHAIN = 12


def creep_coefficient(normal_force: float, c_ref: float, n_ref: float, exponent: float) -> float:
    """C(N) = C_ref (N / N_ref)^exponent, N per unit slip ratio."""
    return c_ref * math.pow(max(normal_force, 0.0) / n_ref, exponent) if normal_force > 0 else 0.0


def nip_force(p: Any, theta1: float, theta2: float, sheet_in_nip: bool) -> float:
    """N the nip carries at these shaft angles with the adjuster's spring (P_KADJ > 0):
    N_set + k (e1 cos(theta1 + phi1) + e2 cos(theta2 + phi2)), less k t without a sheet."""
    d = p[P_E1] * math.cos(theta1 + p[P_PH1]) + p[P_E2] * math.cos(theta2 + p[P_PH2])
    if not sheet_in_nip:
        d -= p[P_THICK]
    return max(0.0, p[P_NSET] + p[P_KADJ] * d)


def set_contact(p: Any, n: float) -> None:
    """The contacts' mu N and creep limits xi_c = 2 mu N / C(N) at normal force ``n``; the
    roller-on-roller contact has the same creep limit (C scales with mu)."""
    c_creep = creep_coefficient(n, p[P_CREF], p[P_NREF], p[P_CEXP])
    coulomb = p[P_COULOMB] > 0.0
    mu1, mu2, murr = p[P_MUD] * n, p[P_MUV] * n, p[P_MURR] * n
    c_rr = c_creep * p[P_RRRATIO]
    p[P_MU1N], p[P_MU2N], p[P_MURRN] = mu1, mu2, murr
    p[P_XI1] = 2.0 * mu1 / c_creep if not coulomb and mu1 > 0.0 else 0.0
    p[P_XI2] = 2.0 * mu2 / c_creep if not coulomb and mu2 > 0.0 else 0.0
    p[P_XIRR] = 2.0 * murr / c_rr if not coulomb and murr > 0.0 else 0.0


def substeps(p: Any, step_rate: float, omega1: float, dt: float) -> int:
    sa, n_r = p[P_SA], p[P_NR]
    w_max = max(abs(step_rate * sa), abs(omega1))
    n_sub = max(1, math.ceil(dt / p[P_MAXSUB] - 1e-9), math.ceil(n_r * w_max * dt / MAX_ELECTRICAL_ADVANCE))
    if p[P_DETENT] > 0.0:
        n_sub = max(n_sub, math.ceil(4.0 * n_r * w_max * dt * DETENT_SUBSTEPS / TWO_PI))
    return n_sub


def bearing(omega: float, t_c: float, c_v: float, w_eps: float, stick: float) -> tuple[float, float]:
    """T_b (N m) resisting ``omega`` and its slope: Coulomb ``t_c`` regularised over
    ``|omega| < w_eps`` (slope ``stick`` = t_c / w_eps + c_v there) plus viscous ``c_v``."""
    if omega > w_eps:
        return t_c + c_v * omega, c_v
    if omega < -w_eps:
        return -t_c + c_v * omega, c_v
    return stick * omega, stick


def nip_law(
    dv: float, v_roll: float, mu_n: float, xi_c: float, coulomb: bool, v_min: float, v_eps: float
) -> tuple[float, float]:
    """(F, dF/d(dv)) of one contact (mts_core.plant.contact): Carter's creep law with creep
    limit ``xi_c``, or the regularised Coulomb law (the paper's, and any contact without
    normal force)."""
    if coulomb or mu_n <= 0.0:
        return coulomb_law(dv, mu_n, v_eps)
    vr = v_roll if v_roll > v_min else v_min
    xa = (dv if dv >= 0.0 else -dv) / vr
    if xa >= xi_c:
        return (mu_n, 0.0) if dv > 0.0 else (-mu_n, 0.0)
    r = 1.0 - xa / xi_c
    f = mu_n * (1.0 - r * r)
    return (f if dv >= 0.0 else -f), 2.0 * mu_n * r / (xi_c * vr)


def coulomb_law(dv: float, limit: float, v_eps: float) -> tuple[float, float]:
    """(F, dF/d(dv)) of Coulomb friction ``limit`` sgn(dv), sgn() regularised linearly over
    ``|dv| < v_eps`` so that an implicit step can stick: the paper's nip law, and the guide's
    (F3 at the start of a substep and its slope D3)."""
    if dv > v_eps:
        return limit, 0.0
    if dv < -v_eps:
        return -limit, 0.0
    k = limit / v_eps
    return k * dv, k


def field_torque(
    p: Any, th1: float, om1: float, micro: float, acc: float, fast: bool, h: float, t_po: float
) -> tuple[float, float]:
    """(T0, k_m): the motor torque linearised about the rotor coasting at its present speed,
    T_em = T0 - k_m h omega1' (exact in steady running, however many microsteps pass per
    substep); the field stands on whole microsteps, or on the ideal ramp when several are
    issued per substep (the staircase is not resolved)."""
    n_r = p[P_NR]
    e = n_r * ((micro + acc if fast else micro) * p[P_SA] - th1 - h * om1)
    t0 = t_po * math.sin(e)
    k_m = t_po * n_r * math.cos(e)
    if k_m < 0.0:
        k_m = 0.0
    t0 += k_m * h * om1
    if p[P_DETENT] > 0.0:  # detent torque: a full-step period (4 per electrical cycle)
        t0 -= p[P_DETENT] * math.sin(4.0 * n_r * th1)
    return t0, k_m


def solve_nip(
    st: Any, p: Any, cc1: float, cc2: float, w11: float, w12: float, w22: float,
    vroll1: float, vroll2: float, f1: float, f2: float,
) -> tuple[float, float]:  # fmt: skip
    """The nip forces (F1, F2) with a sheet in the nip: the step is linear in them, so the
    new slips are n = c - W F (W the nip's compliance) and F = law(c - W F) is solved by
    Newton in F (bounded by mu N) from the previous step's linearisation, with backtracking;
    the solution is kept in ``st`` for the next substep's predictor."""
    mu1n, mu2n = p[P_MU1N], p[P_MU2N]
    xi1, xi2, coul, vmin, veps = p[P_XI1], p[P_XI2], p[P_COULOMB] > 0.0, p[P_VMIN], p[P_VEPS]
    if st[S_PREV] > 0.0:
        # predictor: the laws linearised at the previous step's slips
        q1_, q2_ = st[S_PE1], st[S_PE2]
        j11 = 1.0 + q1_ * w11
        j12 = q1_ * w12
        j21 = q2_ * w12
        j22 = 1.0 + q2_ * w22
        b1 = st[S_PF1] + q1_ * (cc1 - st[S_P1])
        b2 = st[S_PF2] + q2_ * (cc2 - st[S_P2])
        det = j11 * j22 - j12 * j21
        f1 = min(max((j22 * b1 - j12 * b2) / det, -mu1n), mu1n)
        f2 = min(max((j11 * b2 - j21 * b1) / det, -mu2n), mu2n)
    n1 = cc1 - w11 * f1 - w12 * f2
    n2 = cc2 - w12 * f1 - w22 * f2
    g1, e1 = nip_law(n1, vroll1, mu1n, xi1, coul, vmin, veps)
    g2, e2 = nip_law(n2, vroll2, mu2n, xi2, coul, vmin, veps)
    q1, q2 = f1 - g1, f2 - g2
    res = abs(q1) + abs(q2)
    tol = 1e-12 + 1e-8 * (mu1n + mu2n)
    for _newton in range(MAX_NEWTON):
        if res <= tol:
            break
        # Jacobian I + diag(E) W
        j11 = 1.0 + e1 * w11
        j12 = e1 * w12
        j21 = e2 * w12
        j22 = 1.0 + e2 * w22
        det = j11 * j22 - j12 * j21
        d1 = -(j22 * q1 - j12 * q2) / det
        d2 = -(j11 * q2 - j21 * q1) / det
        lam = 1.0
        a1 = a2 = m1 = m2 = h1 = h2 = s1 = s2 = nres = 0.0
        for _ls in range(8):  # backtracking: the residual must fall
            a1 = min(max(f1 + lam * d1, -mu1n), mu1n)
            a2 = min(max(f2 + lam * d2, -mu2n), mu2n)
            m1 = cc1 - w11 * a1 - w12 * a2
            m2 = cc2 - w12 * a1 - w22 * a2
            h1, s1 = nip_law(m1, vroll1, mu1n, xi1, coul, vmin, veps)
            h2, s2 = nip_law(m2, vroll2, mu2n, xi2, coul, vmin, veps)
            nres = abs(a1 - h1) + abs(a2 - h2)
            if nres < res:
                break
            lam *= 0.5
        f1, f2, e1, e2, q1, q2, res = a1, a2, s1, s2, a1 - h1, a2 - h2, nres
        g1, g2, n1, n2 = h1, h2, m1, m2
    st[S_PREV] = 1.0
    st[S_P1], st[S_P2], st[S_PF1], st[S_PF2], st[S_PE1], st[S_PE2] = n1, n2, g1, g2, e1, e2
    return f1, f2


def solve_rollers(st: Any, p: Any, c0: float, w: float, vroll: float) -> float:
    """The roller-on-roller force F12 without a sheet: slip n = c0 - w F12, F12 = law(n)
    solved by safeguarded Newton (the residual is increasing in F12), warm-started."""
    murrn = p[P_MURRN]
    xi, coul, vmin, veps = p[P_XIRR], p[P_COULOMB] > 0.0, p[P_VMIN], p[P_VEPS]
    lo, hi = -murrn, murrn
    f0 = min(max(st[S_F12], lo), hi)
    for _newton in range(MAX_NEWTON + 20):
        g0, e0 = nip_law(c0 - w * f0, vroll, murrn, xi, coul, vmin, veps)
        q0 = f0 - g0
        if abs(q0) <= 1e-12 + 1e-8 * murrn:
            break
        if q0 > 0.0:
            hi = f0
        else:
            lo = f0
        fn = f0 - q0 / (1.0 + e0 * w)
        f0 = fn if lo < fn < hi else 0.5 * (lo + hi)
    st[S_F12] = f0
    st[S_PREV] = 0.0
    return f0


def load_angle(st: Any, p: Any, th1: float, micro: float, acc: float, fast: bool) -> None:
    """The rotor's electrical lag behind the field, wrapped to (-pi, pi]; a lag beyond +-pi
    loses an electrical cycle (4 full steps)."""
    e = p[P_NR] * ((micro + acc if fast else micro) * p[P_SA] - th1)
    kw = round(e / TWO_PI)
    if kw != st[S_KWRAP]:
        st[S_LOST] += 4.0 * abs(kw - st[S_KWRAP])
        st[S_KWRAP] = kw
    st[S_LOAD] = e - TWO_PI * kw


def advance(
    st: Any, p: Any, step_rate: float, enabled: bool, dt: float, load_torque: float,
    sheet_force: float, present: bool, mu_n3: float, hist: Any,
) -> int:  # fmt: skip
    """One sample period: the substeps of eqs. (3)-(5), linearly implicit in (omega1, v,
    omega2), updating ``st``. ``hist[0..n]`` gets the sheet position at every substep
    boundary (while a sheet is present); returns n + 1, the count written, or minus the size
    ``hist`` needs (nothing is changed then). ``mu_n3``: N, the guide's mu N3 over the period."""
    n_sub = substeps(p, step_rate, st[S_OM1], dt)
    if n_sub + 1 > hist.shape[0]:
        return -(n_sub + 1)
    st[S_S0], st[S_V0] = st[S_S], st[S_V]
    if p[P_KADJ] > 0.0:  # the adjuster's spring: the force follows the run-out and the sheet
        s0 = st[S_S]
        n_now = nip_force(p, st[S_TH1], st[S_TH2], present and 0.0 <= s0 < p[P_LENGTH])
        if n_now != st[S_NEFF]:
            st[S_NEFF] = n_now
            set_contact(p, n_now)
    h = dt / n_sub
    R1, R2, J1, J2, m = p[P_R1], p[P_R2], p[P_J1], p[P_J2], p[P_M]
    ecc1, ecc2, ph1, ph2 = p[P_E1], p[P_E2], p[P_PH1], p[P_PH2]
    runout = ecc1 > 0.0 or ecc2 > 0.0
    sa = p[P_SA]
    w_c = step_rate * sa
    f_full = abs(step_rate) / p[P_MICROSTEPS]
    t_po = p[P_HOLD] / math.sqrt(1.0 + (f_full / p[P_CORNER]) ** 2)
    c_d = p[P_EMD] if enabled else 0.0
    veps, length = p[P_VEPS], p[P_LENGTH]
    mu_n3_rigid = p[P_MUN3]
    micro, acc = st[S_MICRO], st[S_ACC]
    fast = abs(step_rate) * h > 1.0
    th1, om1, th2, om2, s, v = st[S_TH1], st[S_OM1], st[S_TH2], st[S_OM2], st[S_S], st[S_V]
    f1, f2 = st[S_F1], st[S_F2]  # warm start of the nip forces
    f3 = t_em = 0.0
    n_hist = 0
    hist[0] = s
    if present:
        n_hist = 1
    for _ in range(n_sub):
        if runout:  # contact radii at the substep's start (the run-out turns once per rev)
            r1 = R1 + ecc1 * math.cos(th1 + ph1)
            r2 = R2 + ecc2 * math.cos(th2 + ph2)
        else:
            r1, r2 = R1, R2
        if enabled:
            acc += step_rate * h
            whole = float(int(acc))
            micro += whole
            acc -= whole
            t0, k_m = field_torque(p, th1, om1, micro, acc, fast, h, t_po)
        else:
            micro = float(round(th1 / sa))
            acc = 0.0
            st[S_KWRAP] = 0.0
            t0 = k_m = 0.0
        tb1, dtb1 = bearing(om1, p[P_BT1], p[P_BV1], p[P_BW1], p[P_BS1])
        tb2, dtb2 = bearing(om2, p[P_BT2], p[P_BV2], p[P_BW2], p[P_BS2])
        a1 = J1 / h + k_m * h + c_d + dtb1
        b1 = J1 / h * om1 + t0 + c_d * w_c - tb1 + dtb1 * om1 + load_torque
        a3 = J2 / h + dtb2
        b3 = J2 / h * om2 - tb2 + dtb2 * om2
        if present and 0.0 <= s < length:
            # rolling speeds of the two contacts, frozen over the step
            vroll1 = 0.5 * (abs(r1 * om1) + abs(v))
            vroll2 = 0.5 * (abs(r2 * om2) + abs(v))
            f30, d3 = coulomb_law(v, mu_n3, veps)
            # with the nip forces as inputs the step is linear:
            #   a1 om1' = b1 - R1 F1,  a2 v' = b2 + F1 - F2,  a3 om2' = b3 + R2 F2
            a2 = m / h + d3
            b2 = m / h * v - f30 + d3 * v + sheet_force
            u1 = r1 * r1 / a1
            u2 = 1.0 / a2
            u3 = r2 * r2 / a3
            w11, w12, w22 = u1 + u2, -u2, u2 + u3
            cc1 = r1 * b1 / a1 - b2 * u2
            cc2 = b2 * u2 - r2 * b3 / a3
            f1, f2 = solve_nip(st, p, cc1, cc2, w11, w12, w22, vroll1, vroll2, f1, f2)
            v_n = (b2 + f1 - f2) / a2
            om1_n = (b1 - r1 * f1) / a1
            om2_n = (b3 + r2 * f2) / a3
            f3 = f30 + d3 * (v_n - v)
        else:
            # rollers touch each other: F12 = law(R1 omega1 - R2 omega2) drives the lower one
            vroll = 0.5 * (abs(r1 * om1) + abs(r2 * om2))
            w = r1 * r1 / a1 + r2 * r2 / a3
            c0 = r1 * b1 / a1 - r2 * b3 / a3
            f0 = solve_rollers(st, p, c0, w, vroll)
            om1_n = (b1 - r1 * f0) / a1
            om2_n = (b3 + r2 * f0) / a3
            f1 = f2 = 0.0
            if present and s < 0.0:
                v_n = r1 * om1_n  # the upstream feeder pushes at the roller surface speed
                f3 = 0.0
            elif present:
                # coasting on the guide: set-valued Coulomb friction, it stops and sticks
                f3 = mu_n3_rigid if v > 0.0 else -mu_n3_rigid
                v_n = v - h * f3 / m
                if v == 0.0 or v_n * v < 0.0:
                    v_n = 0.0
                    f3 = m * v / h
            else:
                v_n = 0.0
                f3 = 0.0
        t_em = t0 - k_m * h * om1_n
        # positions: backward Euler for the rotor (consistent with the motor's implicit
        # spring), trapezoidal for the driven shaft and the sheet (exact under constant
        # acceleration; nothing stiff depends on them)
        th1 += h * om1_n
        th2 += 0.5 * h * (om2 + om2_n)
        if present:
            s += 0.5 * h * (v + v_n)
            hist[n_hist] = s
            n_hist += 1
        om1, om2, v = om1_n, om2_n, v_n
        if enabled:
            load_angle(st, p, th1, micro, acc, fast)
        else:
            st[S_LOAD] = 0.0
    st[S_TH1], st[S_OM1], st[S_TH2], st[S_OM2], st[S_S], st[S_V] = th1, om1, th2, om2, s, v
    st[S_MICRO], st[S_ACC] = micro, acc
    st[S_VR1] = (R1 + ecc1 * math.cos(th1 + ph1)) * om1
    st[S_VR2] = (R2 + ecc2 * math.cos(th2 + ph2)) * om2
    st[S_F1], st[S_F2], st[S_F3], st[S_TEM] = f1, f2, f3, t_em
    return n_hist


def workspace(buf: Any) -> tuple[Any, Any, Any, Any, Any]:
    """The plant's one workspace array as its parts, consecutive views of it: the state
    (``N_STATE``), the constants (``N_PARAMS``), the line sensors' edges (a (4, P_NLINE)
    array, line_edges' ``lines``), the edge buffer (``E_SLOTS`` x P_ECAP, line_edges' ``out``)
    and the sheet's positions at the substep boundaries (the rest, advance's ``hist``)."""
    a = N_STATE + N_PARAMS
    p = buf[N_STATE:a]
    nl = int(p[P_NLINE])
    b = a + 4 * nl
    c = b + E_SLOTS * int(p[P_ECAP])
    return buf[:N_STATE], p, buf[a:b].reshape((4, nl)), buf[b:c], buf[c:]


def sample(
    buf: Any, step_rate: float, enabled: bool, dt: float, load_torque: float, sheet_force: float,
    present: bool, mu_n3: float, x0: float, t0: float,
) -> int:  # fmt: skip
    """One sample on the plant's workspace array (:func:`workspace`): :func:`advance`, then,
    with a sheet present, :func:`line_edges` over the substeps' positions from ``t0`` (the
    sample's start, s; ``x0`` the sensors' position, m), its count into ``S_NEDGE``. One
    call and one array to hand over: compiled, each array argument costs a call about
    0.1 us to unbox and a call 0.12 us, where a sample costs about 2 us. Returns advance's
    count (negative: the history is too small, nothing was searched)."""
    st, p, lines, out, hist = workspace(buf)
    n_hist = advance(st, p, step_rate, enabled, dt, load_torque, sheet_force, present, mu_n3, hist)
    st[S_NEDGE] = 0.0
    if present and n_hist > 1:
        st[S_NEDGE] = line_edges(st, lines, hist, n_hist, x0, t0, dt / (n_hist - 1), out)
    return n_hist


# (the line sensors' functions index their (4, n) array by row and column: a row taken as a
# view of its own costs numba ~25 ns, a tenth of the search)


def search_right(a: Any, row: int, x: float, n: int) -> int:
    """``bisect.bisect_right(a[row, :n], x)``, by its algorithm (the same index for any
    input)."""
    lo = 0
    hi = n
    while lo < hi:
        mid = (lo + hi) // 2
        if x < a[row, mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo


def walk_right(a: Any, row: int, x: float, n: int, c: int) -> int:
    """:func:`search_right`'s index (``bisect_right(a[:n], x)``, ``a`` ascending) found by
    walking from ``c``: the line sensors' cursors move by an edge or two a sample, where a
    bisection of the ~900 edges costs ten unpredictable branches. The same index from any
    ``c`` (a NaN ``x`` too: ``n``, as the bisection gives)."""
    if x != x:
        return n
    while c < n and a[row, c] <= x:
        c += 1
    while c > 0 and a[row, c - 1] > x:
        c -= 1
    return c


def set_gate(st: Any, lines: Any) -> None:
    """The gate from the two cursors (``S_GLO``, ``S_GHI``): from the nearer of the edges
    behind the spots (or -inf) up to, not including, the nearer of the next ahead (or inf).
    Most samples end inside it and look no further."""
    n = lines.shape[1]
    lo = -math.inf
    hi = math.inf
    for idx in range(2):
        r = L_POS0 + 2 * idx
        c = int(st[S_CUR0 + idx])
        if c < n and lines[r, c] < hi:  # (min and max written out: Python's semantics in both builds)
            hi = lines[r, c]
        if c > 0 and lines[r, c - 1] > lo:
            lo = lines[r, c - 1]
    st[S_GLO] = lo
    st[S_GHI] = hi


def line_cursors(st: Any, lines: Any, u: float) -> None:
    """Place both sensors' cursors for a spot at sheet coordinate ``u`` (m) and set the gate
    (a new sheet)."""
    n = lines.shape[1]
    st[S_CUR0] = search_right(lines, L_POS0, u, n)
    st[S_CUR1] = search_right(lines, L_POS1, u, n)
    set_gate(st, lines)


def line_edges(st: Any, lines: Any, hist: Any, n_hist: int, x0: float, t0: float, h: float, out: Any) -> int:
    """The line edges both sensors crossed while the sheet went through ``hist[:n_hist]``
    (its positions at the substep boundaries, ``h`` s apart from ``t0``; the spot's sheet
    coordinate is the position less ``x0``). Writes them into ``out`` (``E_SLOTS`` an edge:
    t_edge, sensor, rising), sensor 0's in the order crossed, then sensor 1's (the order the
    step's caller draws their jitter in), moves the cursors of the sensors that reached an
    edge and resets the gate; returns the count. A sample that ends inside the gate finds
    nothing; a sensor whose next edge ahead (behind, moving back) is not reached is skipped.
    When ``out`` is too small (a racing rotor) returns minus the number of edges, having
    changed nothing (the caller grows it and calls again).

    Its reference is :meth:`mts_core.plant.devices.LineSensorModel.crossings` substep by
    substep (what the tests compare this with); here the edges are looked up once: only those
    between the path's lowest and highest point can be crossed, each substep takes those in
    (u0, u1] ascending, or in (u1, u0] descending (falling where the edge starts a line)
    moving back. In the kernel it
    costs no Python objects: the step's caller builds the (t, sensor, rising) tuples only for
    the edges found."""
    n = lines.shape[1]
    cap = out.shape[0] // E_SLOTS
    u_a = st[S_S0] - x0
    u_b = hist[n_hist - 1] - x0
    if st[S_GLO] <= u_b < st[S_GHI]:
        return 0
    lo = hist[0] - x0
    hi = lo
    for j in range(n_hist):
        x = hist[j] - x0
        if x < lo:
            lo = x
        elif x > hi:
            hi = x
    count = 0
    moved = False
    cur0 = int(st[S_CUR0])
    cur1 = int(st[S_CUR1])
    for idx in range(2):
        r = L_POS0 + 2 * idx  # the sensor's positions; its starts are the next row
        c = cur0 if idx == 0 else cur1  # edges at or behind the spot: pos[:c] <= u_a < pos[c:]
        if u_b >= u_a:
            if c >= n or lines[r, c] > u_b:
                continue  # the next edge ahead is not reached
        elif c == 0 or lines[r, c - 1] <= u_b:
            continue  # moving back, the edge behind is not reached
        # the new cursor, and the edges the path's extremes enclose (lo <= u_a <= hi, so from
        # the cursor down and up)
        a = walk_right(lines, r, lo, n, c)
        b = walk_right(lines, r, hi, n, c)
        c = walk_right(lines, r, u_b, n, c)
        if idx == 0:
            cur0 = c
        else:
            cur1 = c
        moved = True
        if a == b:
            continue
        for k in range(n_hist - 1):
            u0 = hist[k] - x0
            u1 = hist[k + 1] - x0
            if u1 > u0:  # the edges in (u0, u1], ascending
                d = u1 - u0
                for e in range(a, b):
                    pe = lines[r, e]
                    if u0 < pe <= u1:
                        if count < cap:
                            out[E_SLOTS * count] = t0 + h * (k + (pe - u0) / d)
                            out[E_SLOTS * count + 1] = idx
                            out[E_SLOTS * count + 2] = lines[r + 1, e]
                        count += 1
            elif u1 < u0:  # the edges in (u1, u0], descending
                d = u0 - u1
                for e in range(b - 1, a - 1, -1):
                    pe = lines[r, e]
                    if u1 < pe <= u0:
                        if count < cap:
                            out[E_SLOTS * count] = t0 + h * (k + (u0 - pe) / d)
                            out[E_SLOTS * count + 1] = idx
                            out[E_SLOTS * count + 2] = 1.0 - lines[r + 1, e]
                        count += 1
    if count > cap:
        return -count
    if moved:
        st[S_CUR0] = cur0
        st[S_CUR1] = cur1
        set_gate(st, lines)
    return count


def floor_height(x: float, radius: float, drop: float, start: float) -> float:
    """m, the floor under the overhang at ``x`` m past the nip line: the lower roller's surface
    near the nip (-(R - sqrt(R^2 - x^2)) for x < R) and the downstream guide (-drop for
    x >= start); -inf where there is nothing (mts_core.plant.flexible.feed_floor)."""
    roller = -(radius - math.sqrt(max(radius * radius - x * x, 0.0))) if x < radius else -math.inf
    if x >= start:
        return max(roller, -drop)
    return roller


# --- the chain's scratch rows (``work``, a (N_CHAIN_WORK, n_segments) array) ---------------
W_C, W_S, W_KH, W_CH, W_Q, W_KOM, W_CW, W_SW, W_FN = 0, 1, 2, 3, 4, 5, 6, 7, 8
W_TD, W_TO, W_GC, W_GS, W_FC, W_FS, W_IB, W_X = 9, 10, 11, 12, 13, 14, 15, 16
N_CHAIN_WORK = 17


def chain_solve(work: Any, n: int) -> bool:
    """Solve the chain's tangent system H x = b in O(n) (``b`` = ``work[W_Q]``, x into
    ``work[W_X]``), H given by its generators: for p, r < n

        H_pr = c_p c_r Sc_min(p,r) + s_p s_r Ss_min(p,r) + T_pr,
        Sc_j = sum_{k <= j} work[W_GC, k],  Ss_j = sum_{k <= j} work[W_GS, k],

    (c, s = ``work[W_C]``, ``work[W_S]``; the weights are >= 0; T symmetric tridiagonal,
    diagonal ``work[W_TD]``, T_{p,p+1} = ``work[W_TO, p]``). In matrix form
    H = D_c U G_c U^T D_c + D_s U G_s U^T D_s + T, U the lower triangle of ones (column k the
    indicator of p >= k, so (U G U^T)_pr = sum_{k <= min(p, r)} G_k). Returns False, x
    unfinished, at a pivot that is not positive (H not positive definite).

    The factorisation is H = L D L^T without pivoting, eliminating from the tip (p = 0). By
    induction the Schur complement left after eliminating 0..k-1 is, for p, r >= k,

        g_p^T (P_k + S_min(p,r) - S_k) g_r + T_pr - t_k (d_pk f_k^T g_r + d_rk f_k^T g_p)
        - d_pk d_rk t_k^2 beta_k

    with g_p = (c_p, s_p), S_j = diag(Sc_j, Ss_j), t_k = T_{k,k-1} and a symmetric 2 x 2
    P_k, a 2-vector f_k and a scalar beta_k (P_0 = S_0, f_0 = 0, beta_0 = 0): H's form with the
    tip-side chain folded into P_k (the eliminated segments' articulated inertia at node k,
    with segment k's own weight). Eliminating x_k with the pivot
    D_k = g_k^T a_k + T_kk - t_k f_k^T g_k - t_k^2 beta_k, a_k = P_k g_k - t_k f_k, leaves the
    same form with

        P_{k+1} = P_k - a_k a_k^T / D_k + diag(G_c, G_s)_{k+1},  f_{k+1} = a_k / D_k,
        beta_{k+1} = 1 / D_k,

    and L's column k is L_rk = f_{k+1}^T g_r (+ t_{k+1} beta_{k+1} at r = k + 1), so the two
    triangular solves carry running sums: forward z_r = b_r - g_r^T sum_{k<r} f_{k+1} z_k
    - t_r beta_r z_{r-1}, back x_k = z_k / D_k - f_{k+1}^T sum_{r>k} g_r x_r
    - t_{k+1} beta_{k+1} x_{k+1}. About 40 flops a segment against dense Cholesky's n^2 / 3.

    Stability, without pivoting: this is the root-free Cholesky factorisation of H, its
    factors held as generators. H is symmetric positive definite (the mass matrix, plus the
    positive semidefinite dampers, springs and contact penalty; gravity's stiffness is ~1 %
    of the mass diagonal at a 2 ms step), so every pivot D_k is a positive Schur complement
    diagonal, in any order, and no Schur complement entry exceeds H's largest diagonal: the
    reason Cholesky needs no pivoting. What is carried does not grow either:
    P_k = S_k - sum_{j<k} a_j a_j^T / D_j <= S_k (~ k m L^2), and P_k stays positive definite
    in practice (>= m L^2 / 2 seen); the cancellation in P_k - a_k a_k^T / D_k
    (where the tip-side chain turns about node k) is the one dense Cholesky makes in its
    Schur complements. Against numpy's dense LU the difference is under 1e-13 relative at 400
    segments (the dense solve's own error ~3e-14; backward error ~n eps, from the running
    sums). A pivot that is not positive (H indefinite: a chain under a pseudo-force far
    beyond any feed's) is refused, and the caller solves densely with partial pivoting
    (:func:`chain_dense_solve`)."""
    c = work[W_C]
    s = work[W_S]
    gcw = work[W_GC]
    gsw = work[W_GS]
    td = work[W_TD]
    to = work[W_TO]
    b = work[W_Q]
    fc = work[W_FC]
    fs = work[W_FS]
    ib = work[W_IB]
    x = work[W_X]
    pcc = 0.0
    pcs = 0.0
    pss = 0.0
    fcp = 0.0  # f_k
    fsp = 0.0
    beta = 0.0  # beta_k
    zprev = 0.0  # z_{k-1}
    sc = 0.0  # sum_{j<k} f_{j+1} z_j
    ss = 0.0
    for k in range(n):
        pcc += gcw[k]
        pss += gsw[k]
        gc = c[k]
        gs = s[k]
        tk = to[k - 1] if k > 0 else 0.0
        ac = pcc * gc + pcs * gs - tk * fcp
        as_ = pcs * gc + pss * gs - tk * fsp
        d = gc * ac + gs * as_ + td[k] - tk * (fcp * gc + fsp * gs) - tk * tk * beta
        if not d > 0.0:
            return False
        z = b[k] - (gc * sc + gs * ss) - tk * beta * zprev
        beta = 1.0 / d
        fcp = ac * beta
        fsp = as_ * beta
        pcc -= ac * fcp
        pcs -= ac * fsp
        pss -= as_ * fsp
        sc += fcp * z
        ss += fsp * z
        zprev = z
        fc[k] = fcp
        fs[k] = fsp
        ib[k] = beta
        x[k] = z
    gx = 0.0  # sum_{r>k} g_r x_r
    gy = 0.0
    xnext = 0.0
    for k in range(n - 1, -1, -1):
        tn = to[k] if k + 1 < n else 0.0
        xk = (x[k] - tn * xnext) * ib[k] - (fc[k] * gx + fs[k] * gy)
        x[k] = xk
        gx += c[k] * xk
        gy += s[k] * xk
        xnext = xk
    return True


def chain_matrix(work: Any, n: int) -> Any:
    """The n x n tangent matrix H that :func:`chain_solve` solves, written out from its
    generators (O(n^2)): for the fallback and the tests."""
    c = work[W_C]
    s = work[W_S]
    h = np.zeros((n, n))
    sc = 0.0
    ss = 0.0
    for k in range(n):  # the row's min(p, r) = k part: columns r >= k, and its mirror
        sc += work[W_GC, k]
        ss += work[W_GS, k]
        for r in range(k, n):
            v = c[k] * c[r] * sc + s[k] * s[r] * ss
            h[k, r] = v
            h[r, k] = v
        h[k, k] += work[W_TD, k]
        if k + 1 < n:
            h[k, k + 1] += work[W_TO, k]
            h[k + 1, k] += work[W_TO, k]
    return h


def chain_dense_solve(work: Any, n: int) -> None:
    """x with H x = b (:func:`chain_solve`'s system) by LU with partial pivoting, into
    ``work[W_X]``: the fallback for an H that is not positive definite (O(n^3); never in
    steady running)."""
    x = np.linalg.solve(chain_matrix(work, n), work[W_Q, :n].copy())
    for p in range(n):
        work[W_X, p] = x[p]


def chain_step(
    theta: Any, omega: Any, n: int, q: Any, base_x: float, base_accel: float, h: float, work: Any,
) -> float:  # fmt: skip
    """One linearly implicit theta-method step of the free overhang's ``n`` segments
    (mts_core.plant.flexible: absolute angles ``theta``, rates ``omega``, updated in place);
    ``q`` the chain's constants (Q_* slots), ``work`` an (N_CHAIN_WORK, n_segments) scratch
    array (the step's right-hand side is left in ``work[W_Q]``, its increments of omega in
    ``work[W_X]``). Returns the floor's total reaction (N). The mass matrix
    M_pq = m L^2 A_pq cos(theta_p - theta_q), the springs (root 2k), dampers, gravity, the
    base's pseudo-force, the centrifugal terms and the penalty contact with the floor at the
    nodes.

    Everything is O(n): A_pq = 1/2 + min(p, q) off the diagonal and A_pp = 1/3 + p, i.e.
    A = U G U^T - I/6 with U the lower triangle of ones and G = diag(1/2, 1, 1, ...), and
    cos(theta_p - theta_q) = c_p c_q + s_p s_q, so M = m L^2 (D_c U G U^T D_c
    + D_s U G U^T D_s - I/6); A v = (sum over k <= p of G_k times the suffix sum
    sum_{r >= k} v_r) - v/6 for the centrifugal terms. The contact's tangent
    L^2 c_p c_r d_min(p,r) (d_p the active nodes at or distal of p) is D_c U diag(active)
    U^T D_c the same way. With the springs, dampers, gravity's stiffness and -m L^2 / 6 as the
    tridiagonal T, the tangent matrix is :func:`chain_solve`'s, solved by its O(n) L D L^T
    (by :func:`chain_dense_solve` should it not be positive definite)."""
    L, m, k, cdmp, kc, cc, alpha, g = q[Q_L], q[Q_M], q[Q_K], q[Q_C], q[Q_KC], q[Q_CC], q[Q_ALPHA], q[Q_G]
    mL = m * L
    mL2 = mL * L
    c = work[W_C]
    s = work[W_S]
    kh = work[W_KH]
    ch = work[W_CH]
    Q = work[W_Q]
    kom = work[W_KOM]
    cw = work[W_CW]
    sw = work[W_SW]
    fnc = work[W_FN]
    td = work[W_TD]
    to = work[W_TO]
    gcw = work[W_GC]
    gsw = work[W_GS]
    ratio = cdmp / k if k > 0 else 0.0
    for p in range(n):
        c[p] = math.cos(theta[p])
        s[p] = math.sin(theta[p])
        kh[p] = 2.0 * k if p == n - 1 else k
        ch[p] = kh[p] * ratio
        gsw[p] = mL2 * (0.5 if p == 0 else 1.0)  # the mass matrix's weights G_k
        gcw[p] = gsw[p]
    # centrifugal terms: A @ (c om^2), A @ (s om^2) by suffix sums (from the root) ...
    rc = 0.0
    rs = 0.0
    for p in range(n - 1, -1, -1):
        w2 = omega[p] * omega[p]
        rc += c[p] * w2
        rs += s[p] * w2
        cw[p] = rc  # sum_{r >= p} c_r om_r^2
        sw[p] = rs
    # ... then prefix sums (from the tip); gravity + base pseudo-force
    acw = 0.0
    asw = 0.0
    for p in range(n):
        wt = 0.5 if p == 0 else 1.0
        acw += wt * cw[p]
        asw += wt * sw[p]
        pw = p + 0.5  # segments distal of p, counting p as one half
        # (A's -1/6 on the diagonal drops out: s_p c_p om_p^2 - c_p s_p om_p^2 = 0)
        Q[p] = mL * pw * (base_accel * s[p] - g * c[p]) - mL2 * (s[p] * acw - c[p] * asw)
    # springs and dampers: phi_p = theta_p - theta_{p+1}, the root's phi = theta_{n-1}
    for p in range(n):
        phi = theta[p] - theta[p + 1] if p < n - 1 else theta[p]
        dphi = omega[p] - omega[p + 1] if p < n - 1 else omega[p]
        tq = kh[p] * phi + ch[p] * dphi
        Q[p] -= tq
        if p + 1 < n:
            Q[p + 1] += tq
    # the tridiagonal part of M + h a C + h^2 a^2 K, and K omega for the right-hand side
    w_k = h * h * alpha * alpha
    w_c = h * alpha
    for p in range(n):
        gstiff = -mL * (p + 0.5) * (base_accel * c[p] + g * s[p])  # gravity's stiffness
        diag = w_k * kh[p] + w_c * ch[p]
        if p >= 1:
            diag += w_k * kh[p - 1] + w_c * ch[p - 1]
        diag += w_k * gstiff
        td[p] = diag - mL2 / 6.0
        to[p] = -(w_k * kh[p] + w_c * ch[p]) if p + 1 < n else 0.0
        nxt = omega[p + 1] if p + 1 < n else 0.0
        kom[p] = kh[p] * (omega[p] - nxt)
        if p >= 1:
            kom[p] -= kh[p - 1] * (omega[p - 1] - omega[p])
        kom[p] += gstiff * omega[p]
    # contact with the floor at the nodes (each segment's leading-side hinge)
    fn_total = 0.0
    if q[Q_FLOOR] > 0.0 and (kc > 0.0 or cc > 0.0):
        x = base_x
        y = 0.0
        vy = 0.0
        act_any = False
        for p in range(n - 1, -1, -1):  # from the root outwards: node p = sum over q >= p
            x += L * c[p]
            y += L * s[p]
            vy += L * c[p] * omega[p]
            cw[p] = vy  # the centrifugal sums are done with: L sum_{r >= p} c_r om_r
            pen = floor_height(x, q[Q_FR], q[Q_FDROP], q[Q_FSTART]) - y
            if pen > 0.0:
                f = kc * pen - cc * vy
                fnc[p] = f if f > 0.0 else 0.0
                act_any = True
            else:
                fnc[p] = -1.0  # not in contact
        if act_any:
            wkc = w_k * kc + w_c * cc
            cum = 0.0
            cvy = 0.0
            for p in range(n):  # from the tip: cumsum(fn), and the active nodes' velocities
                if fnc[p] >= 0.0:
                    cum += fnc[p]
                    fn_total += fnc[p]
                    cvy += cw[p]
                    gcw[p] += wkc * L * L  # the contact's weight G_k: d_k - d_{k-1} = 1
                Q[p] += L * c[p] * cum
                kom[p] += kc * L * c[p] * cvy  # L^2 c_p sum_r c_r d_min(p,r) om_r
    for p in range(n):
        Q[p] = h * (Q[p] - alpha * h * kom[p])
    if not chain_solve(work, n):
        chain_dense_solve(work, n)
    d_om = work[W_X]
    for p in range(n):
        theta[p] = theta[p] + h * (omega[p] + alpha * d_om[p])
        omega[p] = omega[p] + d_om[p]
    return fn_total


_SUBSTEPS = (
    floor_height, chain_solve, chain_matrix, chain_dense_solve, chain_step, creep_coefficient,
    nip_force, set_contact, substeps, bearing, coulomb_law, nip_law, field_torque, solve_nip,
    solve_rollers, load_angle, advance, workspace, sample, search_right, walk_right, set_gate, line_cursors, line_edges,
)  # fmt: skip


def _reference() -> types.SimpleNamespace:
    """The plain functions, each calling the plain others (a namespace of their own)."""
    env = dict(globals())
    plain = {f.__name__: types.FunctionType(f.__code__, env, f.__name__, f.__defaults__) for f in _SUBSTEPS}
    env.update(plain)
    return types.SimpleNamespace(**plain)


REFERENCE = _reference()
NUMBA_ERROR = ""
BACKENDS = ("auto", "numba", "python")


_BUILT: list[types.SimpleNamespace] = []  # numba's build, made on first use


def compiled() -> types.SimpleNamespace:
    """numba's build (``REFERENCE`` when numba does not import, ``NUMBA_ERROR`` saying why):
    every sub-step compiled, this module's names rebound to the compiled functions so that
    they call each other compiled (the reference keeps its own names). Made on first use:
    a process that runs the reference never imports numba (0.3 s)."""
    global NUMBA_ERROR
    if _BUILT:
        return _BUILT[0]
    try:
        import numba
    except Exception as err:  # ImportError, or a broken llvmlite/numpy pairing
        NUMBA_ERROR = f"{type(err).__name__}: {err}"
        _BUILT.append(REFERENCE)
        return REFERENCE
    g = globals()
    out = {}
    for f in _SUBSTEPS:
        out[f.__name__] = g[f.__name__] = numba.njit(cache=True)(f)
    _BUILT.append(types.SimpleNamespace(**out))
    return _BUILT[0]


def entry(build: types.SimpleNamespace, name: str = "sample") -> Any:
    """The sample step's function ``name`` of ``build`` to call (``sample``, ``line_edges``):
    for numba's, the compiled entry of the one signature the plant calls it with (its float64
    arrays, ints, floats and bools, made at the plant's construction), which skips the dispatcher's typing of ten arguments on every
    call (0.14 us of a 2-3 us sample); the dispatcher itself when there is no single compiled
    signature (or this numba names it differently); the reference's function as it is."""
    f = getattr(build, name)
    overloads = getattr(f, "overloads", None)
    if not overloads or len(overloads) != 1:
        return f
    (compiled_result,) = overloads.values()
    return getattr(compiled_result, "entry_point", None) or f


def backend_of(requested: str | None) -> tuple[types.SimpleNamespace, str]:
    """The build to run and its name: ``requested`` (``auto`` | ``numba`` | ``python``, None:
    the environment's ``MTS_PLANT_BACKEND``, else ``auto``); ``numba`` when numba is not
    there is refused, naming why."""
    choice = requested if requested is not None else (os.environ.get("MTS_PLANT_BACKEND", "") or "auto")
    if choice not in BACKENDS:
        raise ValueError(f"plant backend {choice!r} must be one of {', '.join(BACKENDS)}")
    if choice == "python":
        return REFERENCE, "python"
    build = compiled()
    if build is REFERENCE:
        if choice == "numba":
            raise ValueError(f"plant backend 'numba' unavailable: {NUMBA_ERROR}")
        return REFERENCE, "python"
    return build, "numba"


def new_state() -> Any:
    return np.zeros(N_STATE)
