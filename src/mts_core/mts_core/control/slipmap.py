"""The slip map of the ``slipmap`` law: the roller speed a sheet speed needs, from ``mts sweep``
results (m/s, N)."""

from __future__ import annotations

import csv
import math
from bisect import bisect_right
from pathlib import Path


class SlipMap:
    """Roller speed needed for a sheet speed, from measured open-loop runs (m/s, N).

    Rows (normal force N, roller speed, sheet speed) as ``mts sweep`` writes them
    (results.csv: normal_force_n, roller_speed_mps, sheet_speed_mps; other columns and
    '#' comment lines are ignored). For a force the sheet
    speed rises with the roller speed, so the map is inverted by linear interpolation
    (beyond the measured speeds: the nearest row's ratio); between forces it is interpolated
    linearly in N (outside: the nearest force).
    """

    def __init__(self, rows: list[tuple[float, float, float]], source: str = "") -> None:
        by_force: dict[float, list[tuple[float, float]]] = {}
        for n, vr, vs in rows:
            if not all(math.isfinite(x) for x in (n, vr, vs)) or vr <= 0 or vs <= 0:
                raise ValueError(f"{source}: slip map row ({n}, {vr}, {vs}) must be finite and positive")
            by_force.setdefault(float(n), []).append((float(vs), float(vr)))
        if not by_force:
            raise ValueError(f"{source}: the slip map has no rows")
        self.forces = sorted(by_force)
        self._curves = {f: sorted(by_force[f]) for f in self.forces}
        for f, pts in self._curves.items():
            if any(b[1] <= a[1] for a, b in zip(pts, pts[1:], strict=False)):
                raise ValueError(f"{source}: at {f} N the sheet speed does not rise with the roller speed")

    @classmethod
    def load(cls, path: str | Path) -> SlipMap:
        p = Path(path)
        try:
            with open(p, newline="", encoding="utf-8") as f:
                lines = [ln for ln in f if ln.strip() and not ln.lstrip().startswith("#")]
            rows = [
                (float(r["normal_force_n"]), float(r["roller_speed_mps"]), float(r["sheet_speed_mps"]))
                for r in csv.DictReader(lines)
            ]
        except (OSError, KeyError, ValueError) as e:
            raise ValueError(
                f"{p}: cannot read the slip map (normal_force_n, roller_speed_mps, sheet_speed_mps): {e}"
            ) from e
        return cls(rows, str(p))

    def roller_speeds(self) -> list[float]:
        """m/s, the roller speeds of the map's rows over every force, sorted: what its sweep ran."""
        return sorted({vr for pts in self._curves.values() for _, vr in pts})

    def _at_force(self, f: float, sheet_speed: float) -> float:
        pts = self._curves[f]
        vs = [p[0] for p in pts]
        if sheet_speed <= vs[0]:
            return sheet_speed * pts[0][1] / pts[0][0]
        if sheet_speed >= vs[-1]:
            return sheet_speed * pts[-1][1] / pts[-1][0]
        i = bisect_right(vs, sheet_speed)
        (s0, r0), (s1, r1) = pts[i - 1], pts[i]
        return r0 + (r1 - r0) * (sheet_speed - s0) / (s1 - s0)

    def roller_speed(self, normal_force: float, sheet_speed: float) -> float:
        """m/s, the roller speed for ``sheet_speed`` (m/s) at ``normal_force`` (N)."""
        fs = self.forces
        if normal_force <= fs[0] or len(fs) == 1:
            return self._at_force(fs[0], sheet_speed)
        if normal_force >= fs[-1]:
            return self._at_force(fs[-1], sheet_speed)
        i = bisect_right(fs, normal_force)
        f0, f1 = fs[i - 1], fs[i]
        w = (normal_force - f0) / (f1 - f0)
        return (1 - w) * self._at_force(f0, sheet_speed) + w * self._at_force(f1, sheet_speed)

    # m/s, half the span of the secant plant_gain takes: about one speed step of the shipped
    # map (30 mm/s), so the slope is the map's between its rows, not one segment's
    GAIN_SPAN = 0.015

    def _gain_at_force(self, f: float, sheet_speed: float) -> float:
        pts = self._curves[f]
        if len(pts) == 1:  # one row: the ratio is all the map knows
            return pts[0][0] / pts[0][1]
        lo = max(pts[0][0], min(pts[-1][0] - 2 * self.GAIN_SPAN, sheet_speed - self.GAIN_SPAN))
        hi = min(pts[-1][0], lo + 2 * self.GAIN_SPAN)
        return (hi - lo) / (self._at_force(f, hi) - self._at_force(f, lo))

    def plant_gain(self, normal_force: float, sheet_speed: float) -> float:
        """d(sheet speed)/d(roller speed) at ``normal_force`` (N) and ``sheet_speed`` (m/s): the
        nip's static loop gain, 1 - slip - roller speed x d(slip)/d(roller speed), the inverse
        of the map's slope, a secant over +-GAIN_SPAN kept within the map's measured speeds;
        between forces interpolated linearly in N (outside: the nearest force), as
        :meth:`roller_speed`."""
        fs = self.forces
        if normal_force <= fs[0] or len(fs) == 1:
            return self._gain_at_force(fs[0], sheet_speed)
        if normal_force >= fs[-1]:
            return self._gain_at_force(fs[-1], sheet_speed)
        i = bisect_right(fs, normal_force)
        f0, f1 = fs[i - 1], fs[i]
        w = (normal_force - f0) / (f1 - f0)
        return (1 - w) * self._gain_at_force(f0, sheet_speed) + w * self._gain_at_force(f1, sheet_speed)

    def force_exponent(self, normal_force: float, sheet_speed: float) -> float:
        """p, how the slip ratio 1 - sheet / roller speed falls with the force around
        ``normal_force`` (N) at ``sheet_speed`` (m/s): slip ~ N^-p, from the map's two forces
        either side of it (at or above a force of the map: it and the next; at the top force:
        it and the one below), 0 where the map cannot tell (one force, a slip that is not
        positive). The creep law gives p about 1/2 (the contact's stiffness grows as sqrt N:
        docs/plant.md); a row dominated by stick-slip (0.1 N on the shipped test-bed) is not a
        creep and is not read below the force it brackets from above."""
        fs = self.forces
        if len(fs) < 2:
            return 0.0
        i = min(max(bisect_right(fs, normal_force) - 1, 0), len(fs) - 2)
        f0, f1 = fs[i], fs[i + 1]
        s0 = 1.0 - sheet_speed / self._at_force(f0, sheet_speed)
        s1 = 1.0 - sheet_speed / self._at_force(f1, sheet_speed)
        if not (s0 > 0.0 and s1 > 0.0):
            return 0.0
        p = -math.log(s1 / s0) / math.log(f1 / f0)
        return p if math.isfinite(p) else 0.0

    def roller_speed_at_force(self, normal_force: float, force: float, sheet_speed: float) -> float:
        """m/s, the roller speed for ``sheet_speed`` (m/s) with the nip at ``force`` (N, as the
        load cells measure it) around the adjuster's ``normal_force`` (N): the map's slip ratio
        at ``normal_force`` (:meth:`roller_speed`) carried to ``force`` by the local power law
        slip ~ N^-p (:meth:`force_exponent`). At ``force`` == ``normal_force`` it is
        :meth:`roller_speed` exactly."""
        r0 = self.roller_speed(normal_force, sheet_speed)
        if force == normal_force or sheet_speed <= 0.0 or not (normal_force > 0.0 and force > 0.0):
            return r0
        s0 = 1.0 - sheet_speed / r0
        s = s0 * (force / normal_force) ** -self.force_exponent(normal_force, sheet_speed)
        return sheet_speed / (1.0 - s) if s < 1.0 else r0
