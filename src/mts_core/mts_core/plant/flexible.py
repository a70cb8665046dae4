"""The paper's flexible sheet (section 3.2): a chain of rigid segments in the vertical plane,
joined by rotational springs k = EI / L and dampers, under gravity, in contact with the lower
roller and the guide.

Coordinates. Segments are numbered in material order from the sheet's leading edge
(``p = 0`` is the leading segment). Only the *overhang*, the ``n`` segments already past the
nip, is free; the rest lies flat on the upstream guide or is clamped in the nip. The free
chain hangs from its root hinge at ``(base_x, 0)`` (``base_x`` m past the nip line, on the nip
line); segment ``p`` points from its root-side hinge towards the leading edge at the absolute
angle ``theta[p]`` (rad, 0 = along the feed, negative = drooping). The nip clamps the chain
horizontally: the root hinge's spring is ``2 k`` because it carries half a segment of bending
length (this makes the discrete cantilever's error O(1/n^2) instead of O(1/n)).

Equations of motion (Lagrange, uniform rods of mass m and length L, absolute angles):

    M(theta) theta'' = Q_springs + Q_dampers + Q_gravity + Q_base + Q_centrifugal + Q_contact

with ``M_pq = m L^2 A_pq cos(theta_p - theta_q)``, ``A_pp = 1/3 + p`` and
``A_pq = 1/2 + min(p, q)``: independent of ``n`` in material order (the step never writes
it out: it is a sum of outer products of suffix indicators, which
:func:`mts_core.plant.kernel.chain_step` and :func:`~mts_core.plant.kernel.chain_solve` use
to step the chain in O(n); :meth:`SegmentChain.energy` keeps the table). The base (the
nip) moves along the feed with the sheet, which appears as a pseudo-force -m a_base on every
segment. Integration: a linearly implicit
theta-method on the velocities (one Newton step per step; ``theta = 0.5`` is the trapezoid
rule, which conserves energy for the linearised system; larger values damp the chain's
highest, unresolved modes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mts_core.plant import kernel as K
from mts_core.plant.config import FlexibleConfig, G

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class FeedFloor:
    """The floor under the overhang past the nip: the lower roller's surface near the nip
    line (y = -(R - sqrt(R^2 - x^2)) for x < R) and the downstream guide (y = -guide_drop for
    x >= guide_start); the chain's step reads it through
    :func:`mts_core.plant.kernel.floor_height`."""

    roller_radius: float
    guide_drop: float
    guide_start: float


class SegmentChain:
    """Free overhang of a segmented sheet; see the module docstring for coordinates.

    Args:
        chain: the chain's discretisation and joints (FlexibleConfig: n_segments, 1;
            segment_length L, m; damping_time, s, joint damper c = k * damping_time;
            contact_stiffness, N/m, and contact_damping, N s/m, the penalty per node against
            the floor; theta, 1, the implicit weight in [0.5, 1]).
        ei: N m^2, bending stiffness of the whole width; joint spring k = EI / L.
        mass_per_length: kg/m, of the whole width; segment mass m = mass_per_length * L.
        floor: the floor under the overhang (:class:`FeedFloor`), or None for no contact.
        gravity: m/s^2, downward.
        backend: the step's build (:func:`mts_core.plant.kernel.backend_of`: auto, numba,
            python; None: ``MTS_PLANT_BACKEND``, else auto).
    """

    def __init__(
        self,
        chain: FlexibleConfig,
        ei: float,
        mass_per_length: float,
        floor: FeedFloor | None = None,
        gravity: float = G,
        backend: str | None = None,
    ) -> None:
        c = chain
        for name, value, lo in (
            ("n_segments", c.n_segments, 1),
            ("segment_length", c.segment_length, 1e-9),
            ("ei", ei, 1e-15),
            ("mass_per_length", mass_per_length, 1e-12),
            ("damping_time", c.damping_time, 0.0),
            ("contact_stiffness", c.contact_stiffness, 0.0),
            ("contact_damping", c.contact_damping, 0.0),
        ):
            if not value >= lo:
                raise ValueError(f"{name} = {value} is below its limit {lo}")
        if not 0.5 <= c.theta <= 1.0:
            raise ValueError(f"theta = {c.theta} is outside its limits [0.5, 1]")
        n_segments = self.n_segments = c.n_segments
        self.L = c.segment_length
        self.m = mass_per_length * c.segment_length
        self.k = ei / c.segment_length
        self.c = self.k * c.damping_time
        self.kc = c.contact_stiffness
        self.cc = c.contact_damping
        self.alpha = c.theta
        self.floor = floor
        self.g = gravity
        p = np.arange(n_segments, dtype=np.float64)
        self._A = 0.5 + np.minimum.outer(p, p)
        np.fill_diagonal(self._A, 1.0 / 3.0 + p)
        self.theta = np.zeros(n_segments)
        self.omega = np.zeros(n_segments)
        self._kernel, self.backend = K.backend_of(backend)
        q = self._q = np.zeros(K.N_CHAIN)
        q[K.Q_L], q[K.Q_M], q[K.Q_K], q[K.Q_C] = self.L, self.m, self.k, self.c
        q[K.Q_KC], q[K.Q_CC], q[K.Q_ALPHA], q[K.Q_G] = self.kc, self.cc, self.alpha, self.g
        if floor is not None:
            q[K.Q_FLOOR], q[K.Q_FR] = 1.0, floor.roller_radius
            q[K.Q_FDROP], q[K.Q_FSTART] = floor.guide_drop, floor.guide_start
        self._work = np.zeros((K.N_CHAIN_WORK, n_segments))  # the step's scratch rows
        self.n = 0  # free segments
        self.base_x = 0.0
        self.contact_force = 0.0  # N, total floor reaction on the free chain (last step)

    # --- state -------------------------------------------------------------------------
    def reset(self) -> None:
        """Flat and at rest, nothing free."""
        self.theta[:] = 0.0
        self.omega[:] = 0.0
        self.n = 0
        self.contact_force = 0.0

    def set_free(self, n: int) -> None:
        """Free the leading ``n`` segments. Newly freed segments start flat and at rest
        (they were clamped in the nip: horizontal and not rotating)."""
        n = max(0, min(int(n), self.n_segments))
        if n > self.n:
            self.theta[self.n : n] = 0.0
            self.omega[self.n : n] = 0.0
        self.n = n

    def _spring_vectors(self, n: int) -> tuple[FloatArray, FloatArray]:
        kh = np.full(n, self.k)
        kh[n - 1] = 2.0 * self.k
        return kh, kh * (self.c / self.k if self.k > 0 else 0.0)

    def nodes(self) -> tuple[FloatArray, FloatArray]:
        """m, (x, y) of each free segment's leading-side hinge (index p; p = 0 is the tip)."""
        n = self.n
        if n == 0:
            return np.zeros(0), np.zeros(0)
        th = self.theta[:n]
        dx = self.L * np.cos(th)
        dy = self.L * np.sin(th)
        x = self.base_x + np.cumsum(dx[::-1])[::-1]
        y = np.cumsum(dy[::-1])[::-1]
        return x, y

    def tip(self) -> tuple[float, float]:
        """m, (x, y) of the leading edge (the base when nothing is free)."""
        if self.n == 0:
            return self.base_x, 0.0
        x, y = self.nodes()
        return float(x[0]), float(y[0])

    def energy(self) -> tuple[float, float, float]:
        """J, (kinetic, spring, gravity) of the free chain; gravity relative to the nip line."""
        n = self.n
        if n == 0:
            return 0.0, 0.0, 0.0
        th, om = self.theta[:n], self.omega[:n]
        c, s = np.cos(th), np.sin(th)
        M = self.m * self.L**2 * self._A[:n, :n] * (np.outer(c, c) + np.outer(s, s))
        kin = 0.5 * float(om @ M @ om)
        kh, _ = self._spring_vectors(n)
        phi = th.copy()
        phi[: n - 1] -= th[1:n]
        spring = 0.5 * float(np.sum(kh * phi * phi))
        _, y = self.nodes()
        yc = y - 0.5 * self.L * s  # segment centres
        grav = self.m * self.g * float(np.sum(yc))
        return kin, spring, grav

    # --- dynamics ----------------------------------------------------------------------
    def step(self, h: float, base_accel: float = 0.0) -> float:
        """Advance the free chain by ``h`` s with the base accelerating at ``base_accel``
        m/s^2 along the feed (:func:`mts_core.plant.kernel.chain_step`). Returns the total
        floor reaction in N (>= 0)."""
        n = self.n
        if n == 0:
            self.contact_force = 0.0
            return 0.0
        fn_total = float(
            self._kernel.chain_step(self.theta, self.omega, n, self._q, float(self.base_x),
                                    float(base_accel), float(h), self._work)
        )  # fmt: skip
        self.contact_force = fn_total
        return fn_total


def feed_floor(roller_radius: float, guide_drop: float, guide_start: float) -> FeedFloor:
    """The floor under the overhang past the nip (:class:`FeedFloor`)."""
    return FeedFloor(roller_radius, guide_drop, guide_start)
