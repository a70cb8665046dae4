"""Run-out feed-forward, indexed by the shafts' angles: what every feedback law's command is
multiplied by, so the sheet does not carry the rollers' run-out.

The driving roller's contact radius is R + e cos(theta1 + phase) (38 um on 10 mm on the paper's
rig: +-0.38 %), and the adjuster makes the nip force, and with it the creep, follow both
rollers round (the driven one turns out of step with the driving one by the creep): at a
constant shaft speed the sheet's speed ripples once per turn of each (1 Hz at 60 mm/s,
2.4 Hz at 150), faster than the laws' trim follows. The ripple is periodic in the shaft
angles, which the encoders measure exactly.

Adaptive feed-forward cancellation, in the angle domain: the command is multiplied by
1 + w . phi(theta1, theta2), phi = (cos theta1, sin theta1, cos theta2, sin theta2), and the
weights descend the measured relative error of the sheet speed, e = v / target - 1, per radian
the driving shaft turns:

    w <- w - g * e * phi(theta - lag) * dtheta1,    g = min(gain, max_rate / omega1)

(``lag``: the estimate's, in angle; ``omega1`` the driving shaft's rate: per radian ``gain``
until the learning is ``max_rate`` per second, above which the per-radian gain falls with the
speed, so the learning does not outrun the loop at speed). It needs no model of how the creep answers the force (at
0.3 N a 13 % force ripple moves the creep far from any geometric prediction): what remains of
the ripple in the measurement is what it removes. Its weights are the rollers', kept from
sheet to sheet; it learns only while the sheet is measured, and each weight stays within
``limit``.
"""

from __future__ import annotations

import math

ROLLER_RADIUS = 0.010  # m, the rollers' nominal radius (as the stepper driver's)
LAG = 0.06  # rad, the estimate's lag in shaft angle: half the fused estimate's rate window


class RunoutFeedforward:
    """The weights and the factor. ``observe`` each sample the sheet is measured; ``factor``
    for the command."""

    def __init__(self, limit: float = 0.02, gain: float = 0.2, max_rate: float = 1.8) -> None:
        self.limit = limit
        self.gain = gain  # per rad turned
        self.max_rate = max_rate  # per s
        self.w = [0.0, 0.0, 0.0, 0.0]
        self._last: float | None = None  # the driving shaft's angle at the last observation
        self.turned = 0.0  # rad learned over

    @staticmethod
    def _phi(a1: float, a2: float) -> tuple[float, float, float, float]:
        return (math.cos(a1), math.sin(a1), math.cos(a2), math.sin(a2))

    def observe(self, angle: float, driven_angle: float, error: float, rate: float) -> None:
        """The shafts' angles (rad, unwrapped), the sheet speed's relative error at one
        instant, the sheet measured, and the driving shaft's rate (rad/s)."""
        if not (math.isfinite(angle) and math.isfinite(driven_angle) and math.isfinite(error)):
            return
        last, self._last = self._last, angle
        if last is None:
            return
        d = angle - last
        if not 0.0 < d < 0.5:  # stopped, backwards, or a gap: no step
            return
        self.turned += d
        g = min(self.gain, self.max_rate / rate) if rate > 0.0 else self.gain
        phi = self._phi(angle - LAG, driven_angle - LAG)
        for i in range(4):
            self.w[i] = min(self.limit, max(-self.limit, self.w[i] - g * error * phi[i] * d))

    def forget_sheet(self) -> None:
        """The sheet has gone: the next observation starts a new step."""
        self._last = None

    def factor(self, angle: float, driven_angle: float) -> float:
        """The command's multiplier at the shafts' angles (rad), within 1 +- limit."""
        if not (math.isfinite(angle) and math.isfinite(driven_angle)):
            return 1.0
        phi = self._phi(angle, driven_angle)
        k = 1.0 + sum(w * p for w, p in zip(self.w, phi, strict=True))
        return min(1.0 + self.limit, max(1.0 - self.limit, k))
