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
