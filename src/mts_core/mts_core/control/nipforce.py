"""The nip force by the shafts' angles, fitted to the load cells' readings: the force at the
instant the command acts, where a reading is that of an instant past (``force_by_angle``).

The position adjuster holds the driven shaft through a spring, so the nip force follows both
rollers' run-out: N = N0 + k (e1 cos(theta1 + phi1) + e2 cos(theta2 + phi2)), a first
harmonic in each shaft's angle (``mts_core.plant``; on a rig, the eccentricity's first harmonic,
what a roller's run-out mostly is). The load cells read it at 80 Hz (an HX711), and
``force_feedforward`` can read only a conversion stamped before the previous step: 2-15 ms
old. At 150 mm/s the driving shaft turns at 2.7 Hz, so that age is 0.03-0.25 rad of the
force's ripple, the part of the swing the slip map's feed-forward leaves (1 - cos).

The fit: a linear Kalman filter on the readings, each at the shafts' angles of its instant
(interpolated between the controller's roller samples around it),

    N(theta1, theta2) = c + a1 sin(theta1) + b1 cos(theta1) + a2 sin(theta2) + b2 cos(theta2)

the level ``c`` a random walk per reading (the adjuster drifts; a step beyond the gate, a
sheet's thickness entering or leaving the nip, adds the level's prior variance to its own, the
correlations kept, so that reading sets the level and teaches the harmonics little; a single
glitch is two steps, there and back), the harmonics constant
(the rollers'; kept from sheet to sheet). The force where the command acts is the fit's at
the shafts' angles there. Not the newest reading carried by the harmonics from its angles:
that carries its conversion noise too (1.5 mN, piecewise constant at 80 Hz), and at 0.2 N /
150 mm/s fuzzy4 gave 0.36 % steady RMS with it against 0.25 % with the fit's level (the exact
force there: 0.25 %). The harmonics start at 0: until they are learned the fit is the
readings' level.
"""

from __future__ import annotations

import math

import numpy as np

# N: the standard deviation of one reading of the total force (two HX711 channels of 8 counts
# at 7400 counts/N: 1.5 mN; a lab's load-cell amplifier is of that class)
READING_NOISE = 2e-3
LEVEL_PRIOR = 1.0  # N: the level's before any reading, and after a step
# N: the harmonics' prior (k e: 38 mN a roller at 1000 N/m on 38 um)
HARMONIC_PRIOR = 0.05
# N: the level's random walk per reading, 2.7 mN over a second at 80 Hz (a force the adjuster
# drifts by, slow next to the ripple; faster changes are the gate's steps)
LEVEL_WALK = 0.3e-3
# a reading further than this many standard deviations of its innovation from the fit, and
# by more than STEP_MIN, is a step of the level (a sheet entering or leaving the nip: k t,
# 0.1 N at 1000 N/m and 0.1 mm), not the ripple
STEP_SIGMA = 6.0
STEP_MIN = 0.01  # N


class NipForceFit:
    """The force's fit. ``update`` with each reading at its angles; ``force`` at any angles."""

    def __init__(self) -> None:
        self.x = np.zeros(5)  # c, a1, b1, a2, b2 (N)
        self.P = np.diag([LEVEL_PRIOR**2] + [HARMONIC_PRIOR**2] * 4)
        self.fitted = 0  # readings fitted
        self.steps = 0  # of those, steps of the level

    @staticmethod
    def _h(theta1: float, theta2: float) -> np.ndarray:
        return np.array([1.0, math.sin(theta1), math.cos(theta1), math.sin(theta2), math.cos(theta2)])

    def update(self, force: float, theta1: float, theta2: float) -> None:
        """One reading (N) at the shafts' angles (rad; not finite: nothing learned)."""
        if not (math.isfinite(force) and math.isfinite(theta1) and math.isfinite(theta2)):
            return
        h = self._h(theta1, theta2)
        self.P[0, 0] += LEVEL_WALK**2
        Ph = self.P @ h
        S = float(h @ Ph) + READING_NOISE**2
        y = force - float(h @ self.x)
        if self.fitted > 0 and abs(y) > max(STEP_SIGMA * math.sqrt(S), STEP_MIN):
            # a step of the level: the prior's variance added to the level's, so this reading
            # sets it and the harmonics learn from it only what their correlation with it says
            # (the correlations kept: zeroed, what the first readings said of the level and
            # the harmonics together would stay in the harmonics as certainty they do not have)
            self.steps += 1
            self.P[0, 0] += LEVEL_PRIOR**2
            Ph = self.P @ h
            S = float(h @ Ph) + READING_NOISE**2
        k = Ph / S
        self.x = self.x + k * y
        self.P = self.P - np.outer(k, Ph)
        self.P = 0.5 * (self.P + self.P.T)
        self.fitted += 1

    def force(self, theta1: float, theta2: float) -> float:
        """N, the fitted force at the shafts' angles (rad): the level and the harmonics."""
        return float(self._h(theta1, theta2) @ self.x)

    @property
    def amplitudes(self) -> tuple[float, float]:
        """N, the ripple's amplitude by the driving shaft's angle and by the driven's (while the
        two shafts turn together only their sum is known: the split is the prior's until their
        relative angle has moved)."""
        a1, b1, a2, b2 = (float(v) for v in self.x[1:])
        return math.hypot(a1, b1), math.hypot(a2, b2)
