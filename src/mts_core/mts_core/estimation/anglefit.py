"""A position fitted as a function of a shaft's angle: the filter behind the fused estimator
(the sheet's coordinate on the driven roller).

    X(theta) = c_j + a (theta - theta_r) + p sin(theta) + q cos(theta) + u sin(phi) + w cos(phi)
               + b omega^2 / 2

``a`` (m/rad) is the effective radius, R (1 - creep); (p, q) the first harmonic of what turns
with the shaft (its eccentric radius, and the nip force the adjuster makes follow it); (u, w)
with ``other``, the first harmonic in the angle ``phi`` of a second shaft turning with it (the
nip force follows that shaft's run-out too, and the creep the force); b with ``inertia``
(m s^2), the creep of a shaft the sheet turns while it accelerates: the contact's force must
also give the shaft's inertia J its angular acceleration alpha, so it creeps by
J alpha / (R C) more (C the contact's creep coefficient) and the position gains
R * J alpha / (R C) per radian, whose integral over the angle is (J / C) omega^2 / 2 (omega
the shaft's rate: alpha dtheta = omega domega); ``c_j`` the offset of
measurement channel j (a sensor, or a sheet). A linear Kalman filter in the angle
domain: ``a`` and the offsets drift as random walks per radian turned (``scale_walk``,
``offset_walk``; every channel's offset alike), so the creep is followed as force and speed
change; (p, q), (u, w) and b do not drift (they are the rollers'). The reference angle ``theta_r`` moves to each measurement's, so the
offsets stay near the present position.
"""

from __future__ import annotations

import math

import numpy as np


class AngleFit:
    """``channels`` offsets, then the scale, the two harmonic coefficients, (``other``) the
    second shaft's two and (``inertia``) the inertia's coefficient."""

    def __init__(
        self,
        radius: float,
        scale_prior: float,
        harmonic_prior: float,
        noise: float,
        scale_walk: float,
        offset_walk: float,
        channels: int = 1,
        harmonic: bool = True,
        other: bool = False,
        other_prior: float = 0.0,
        inertia: bool = False,
        inertia_prior: float = 0.0,
    ) -> None:
        self.n = channels
        self.A, self.P_, self.Q_ = channels, channels + 1, channels + 2  # state indices
        self.U_, self.W_ = channels + 3, channels + 4  # the second shaft's (other)
        self.I_ = channels + (5 if other else 3)  # the inertia's (inertia)
        self.radius = radius
        self.noise = noise
        self.scale_walk = scale_walk
        self.offset_walk = offset_walk
        self.harmonic = harmonic
        self.other = other
        self._other_prior = other_prior
        self.inertia = inertia
        prior = [1.0] * channels + [(scale_prior * radius) ** 2, harmonic_prior**2, harmonic_prior**2]
        if other:
            prior += [other_prior**2, other_prior**2]
        if inertia:
            prior += [inertia_prior**2]
        self.x = np.zeros(len(prior))
        self.x[self.A] = radius
        self.P = np.diag(prior)
        self.theta_r = 0.0

    def new_offsets(self, scale_loosen: float = 0.0) -> None:
        """Forget the offsets (a new sheet: its position on the roller is unknown); the scale
        and the harmonics carry over, the scale's variance widened by ``scale_loosen`` (m/rad,
        a standard deviation: another sheet may creep differently)."""
        n = self.n
        keep = self.P[n:, n:].copy()
        self.P[:, :] = 0.0
        self.P[:n, :n] = np.eye(n)
        self.P[n:, n:] = keep
        self.P[self.A, self.A] += scale_loosen**2
        self.x[:n] = 0.0

    def forget_other(self) -> None:
        """Forget the second shaft's harmonic (its angle jumped: what was learned is in another
        angle), back to its prior; the rest kept."""
        if not self.other:
            return
        for i in (self.U_, self.W_):
            self._forget(i, self._other_prior**2)

    def new_offset(self, channel: int) -> None:
        """Forget one channel's offset (its count slipped), the others and the rest kept."""
        self._forget(channel, 1.0)

    def _forget(self, i: int, variance: float) -> None:
        """State ``i`` back to 0 with ``variance``, uncorrelated with the rest."""
        self.P[i, :] = 0.0
        self.P[:, i] = 0.0
        self.P[i, i] = variance
        self.x[i] = 0.0

    def rebase(self, theta: float) -> None:
        """The offsets to the reference angle ``theta``, with the random walks over the angle
        turned since the last."""
        dth = theta - self.theta_r
        if dth == 0.0:
            return
        n, A = self.n, self.A
        F = np.eye(self.x.size)
        F[:n, A] = dth
        self.x = F @ self.x
        self.P = F @ self.P @ F.T + self._walk(dth)
        self.theta_r = theta

    def _walk(self, dth: float) -> np.ndarray:
        """The random walks' covariance over ``dth`` rad turned."""
        n, A = self.n, self.A
        s = abs(dth)
        qa = self.scale_walk**2
        Q = np.zeros_like(self.P)
        Q[A, A] = qa * s
        Q[:n, A] = Q[A, :n] = qa * s * s / 2.0 * math.copysign(1.0, dth)
        # the scale's walk and the offset's (the sheet slipping on the roller) move every
        # channel's offset alike: their differences (the sensors' skew) do not drift
        Q[:n, :n] = qa * s**3 / 3.0 + self.offset_walk**2 * s
        return Q

    def _h(self, theta: float, channel: int, phi: float, omega: float) -> np.ndarray:
        h = np.zeros(self.x.size)
        h[channel] = 1.0
        if self.harmonic:
            h[self.P_], h[self.Q_] = math.sin(theta), math.cos(theta)
        if self.other and math.isfinite(phi):  # (not known: the term left out)
            h[self.U_], h[self.W_] = math.sin(phi), math.cos(phi)
        if self.inertia and math.isfinite(omega):  # (likewise)
            h[self.I_] = 0.5 * omega * omega
        return h

    def innovation(
        self, theta: float, channel: int, z: float, phi: float = math.nan, omega: float = math.nan
    ) -> tuple[float, float]:
        """(z - the fit's prediction at ``theta`` (the second shaft's ``phi``, the shaft's rate
        ``omega``), that difference's variance), the fit unchanged (what :meth:`update` would
        see after its rebase)."""
        dth = theta - self.theta_r
        h = self._h(theta, channel, phi, omega)
        h[self.A] = dth  # the prediction from the present reference angle
        var = float(h @ self.P @ h) + float(self._walk(dth)[channel, channel]) + self.noise**2
        return z - float(h @ self.x), var

    def update(
        self, theta: float, channel: int, z: float, phi: float = math.nan, omega: float = math.nan
    ) -> None:
        """One measurement: the position ``z`` (m) of ``channel`` at shaft angle ``theta`` (the
        second shaft's at ``phi``, the shaft turning at ``omega`` rad/s)."""
        self.rebase(theta)
        h = self._h(theta, channel, phi, omega)
        P = self.P
        Ph = P @ h
        S = float(h @ Ph) + self.noise**2
        k = Ph / S
        self.x = self.x + k * (z - float(h @ self.x))
        self.P = P - np.outer(k, Ph)
        self.P = 0.5 * (self.P + self.P.T)

    # --- what the fit says -----------------------------------------------------------------
    @property
    def scale(self) -> float:
        """m/rad, the effective radius a."""
        return float(self.x[self.A])

    def harmonics(self) -> tuple[float, float]:
        """(p, q), m: 0 when the harmonic is not fitted."""
        if not self.harmonic:
            return 0.0, 0.0
        return float(self.x[self.P_]), float(self.x[self.Q_])

    def other_harmonics(self) -> tuple[float, float]:
        """(u, w), m: the second shaft's; 0 when it is not fitted."""
        if not self.other:
            return 0.0, 0.0
        return float(self.x[self.U_]), float(self.x[self.W_])

    @property
    def inertia_coefficient(self) -> float:
        """b, m s^2: J / C, the shaft's inertia over its contact's creep coefficient (0 when
        not fitted)."""
        return float(self.x[self.I_]) if self.inertia else 0.0

    def inertia_velocity(self, omega: float, alpha: float) -> float:
        """m/s, d/dt of b omega^2 / 2: b omega alpha (0 when not fitted or not known)."""
        if not (self.inertia and math.isfinite(omega) and math.isfinite(alpha)):
            return 0.0
        return self.inertia_coefficient * omega * alpha

    def slope(self, theta: float) -> float:
        """m/rad, dX/dtheta at ``theta``: a + p cos(theta) - q sin(theta)."""
        p, q = self.harmonics()
        return self.scale + p * math.cos(theta) - q * math.sin(theta)

    def other_slope(self, phi: float) -> float:
        """m/rad, dX/dphi at the second shaft's ``phi``: u cos(phi) - w sin(phi)."""
        if not (self.other and math.isfinite(phi)):
            return 0.0
        u, w = self.other_harmonics()
        return u * math.cos(phi) - w * math.sin(phi)

    def position(
        self, theta: float, channel: int = 0, phi: float = math.nan, omega: float = math.nan
    ) -> float:
        """m, X(theta, phi, omega) of ``channel`` (``phi`` or ``omega`` nan: its term left out)."""
        p, q = self.harmonics()
        x = (
            float(self.x[channel])
            + self.scale * (theta - self.theta_r)
            + p * math.sin(theta)
            + q * math.cos(theta)
        )
        if self.other and math.isfinite(phi):
            u, w = self.other_harmonics()
            x += u * math.sin(phi) + w * math.cos(phi)
        if self.inertia and math.isfinite(omega):
            x += self.inertia_coefficient * 0.5 * omega * omega
        return x

    def scale_std(self) -> float:
        """m/rad, the standard deviation of the scale."""
        return math.sqrt(max(float(self.P[self.A, self.A]), 0.0))

    @property
    def creep(self) -> float:
        """1 - a / R (fraction): how far the position falls behind R theta."""
        return 1.0 - self.scale / self.radius

    @property
    def runout(self) -> tuple[float, float]:
        """(amplitude m, phase rad) of the harmonic: p sin + q cos = amp cos(theta - phase)."""
        p, q = self.harmonics()
        return math.hypot(p, q), math.atan2(p, q)
