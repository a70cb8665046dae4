"""Device models at the simulation/hardware boundary: what the drivers would read on the rig.

* Quadrature encoder: a 32-bit up/down counter of x4 quadrature edges, wrapping modulo 2^32.
* HX711-class load-cell ADC: 24-bit two's complement counts = offset + scale * F + noise,
  one conversion every 1 / rate s.
* Laser line sensor: a spot of diameter ``spot`` over printed dark lines; the output switches
  when the dark fraction of the spot crosses ``threshold``, so an edge is reported when the
  spot centre is ``(threshold - 1/2) * spot`` inside a line edge; timestamps carry jitter.
"""

from __future__ import annotations

import math
import random
from bisect import bisect_right

from mts_core.lines import LinePattern

ADC_MIN = -(2**23)
ADC_MAX = 2**23 - 1
U32 = 0xFFFFFFFF


def encoder_count(angle: float, counts_per_rev: int) -> int:
    """uint32 counter value for a shaft at ``angle`` rad (x4 counts, wraps modulo 2^32)."""
    return math.floor(angle * counts_per_rev / (2.0 * math.pi)) & U32


def _gauss(rng: random.Random, mu: float, sigma: float) -> float:
    """``rng.gauss(mu, sigma)``: the same draw from the same stream, by CPython's own
    algorithm (Box-Muller with the second value kept in ``rng.gauss_next``, which the two
    share), compiled (mts_core.compiled: 80 ns where the library's Python method takes 320;
    the plant draws one per line edge). :data:`gauss` is this only when it gives the
    library's draws exactly (checked at import), else the library's method."""
    z = getattr(rng, "gauss_next")  # noqa: B009 (not in the library's stubs)
    setattr(rng, "gauss_next", None)  # noqa: B010
    if z is None:
        x2pi = rng.random() * (2.0 * math.pi)
        g2rad = math.sqrt(-2.0 * math.log(1.0 - rng.random()))
        z = math.cos(x2pi) * g2rad
        setattr(rng, "gauss_next", math.sin(x2pi) * g2rad)  # noqa: B010
    return mu + float(z) * sigma


def _library_gauss(rng: random.Random, mu: float, sigma: float) -> float:
    return rng.gauss(mu, sigma)


def _same_draws() -> bool:
    """Does :func:`_gauss` give ``random.Random.gauss``'s draws, interleaved with the
    library's own calls and ``random()``, to the bit?"""
    ours, lib = random.Random(2027), random.Random(2027)
    for k in range(64):
        if k % 5 == 4:
            if ours.gauss(0.0, 1.0) != lib.gauss(0.0, 1.0) or ours.random() != lib.random():
                return False
        elif _gauss(ours, 0.25, 1e-3 * (k + 1)) != lib.gauss(0.25, 1e-3 * (k + 1)):
            return False
    return True


gauss = _gauss if _same_draws() else _library_gauss


def hx711_counts(force: float, offset: int, scale: float, noise: float, rng: random.Random) -> int:
    """int24 ADC reading for ``force`` N: offset + scale * force + N(0, noise), clipped."""
    v = offset + scale * force + (gauss(rng, 0.0, noise) if noise > 0.0 else 0.0)
    return max(ADC_MIN, min(ADC_MAX, int(round(v))))


class LineSensorModel:
    """Edge positions of the printed pattern as one laser sensor sees them.

    ``positions`` (m from the sheet's leading edge, ascending) and ``starts`` (True where the
    edge is the start of a dark line in the sheet's own direction) for a sensor whose view of
    the pattern is shifted by ``shift`` m (the second sensor: spacing * tan(skew)).
    """

    def __init__(self, lines: LinePattern, spot: float, threshold: float, shift: float = 0.0) -> None:
        inset = (threshold - 0.5) * spot
        edges: list[tuple[float, bool]] = []
        for lead, trail in zip(lines.leading.tolist(), lines.trailing.tolist(), strict=True):
            edges.append((lead + inset + shift, True))
            edges.append((trail - inset + shift, False))
        edges.sort()
        self.positions = [e[0] for e in edges]
        self.starts = [e[1] for e in edges]

    def crossings(self, u0: float, u1: float) -> list[tuple[float, bool]]:
        """Edges crossed as the spot moves from sheet coordinate u0 to u1 (m): a list of
        (fraction of the way from u0 to u1, rising), in the order they are crossed. The
        reference of the plant step's compiled search (:func:`mts_core.plant.kernel.line_edges`,
        substep by substep along a sample; the tests compare the two)."""
        if u1 == u0:
            return []
        pos = self.positions
        if u1 > u0:
            i, j = bisect_right(pos, u0), bisect_right(pos, u1)
            if i == j:
                return []
            d = u1 - u0
            return [((pos[k] - u0) / d, self.starts[k]) for k in range(i, j)]
        i, j = bisect_right(pos, u1), bisect_right(pos, u0)
        if i == j:
            return []
        d = u0 - u1
        return [((u0 - pos[k]) / d, not self.starts[k]) for k in range(j - 1, i - 1, -1)]
