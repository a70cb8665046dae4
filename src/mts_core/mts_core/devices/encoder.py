"""Quadrature encoder counts to shaft angle, angular velocity and roller surface speed.

Counts arrive as a free-running register latched at sample instants (sim/encoders, or the
Linux counter subsystem), wrapping modulo 2^32. Consecutive readings are differenced in
modulo arithmetic (:func:`wrap_delta`), so a wrap is invisible as long as fewer than 2^31
counts pass between two samples (at 150 mm/s that is about 25 hours).

Velocity method (docs/drivers.md has the numbers): the counter is read at fixed instants and
no edge timestamps exist at this boundary, so the T and M/T methods (which time edges) are
not available; the estimator is the M method over an adaptive sliding window: the shortest
window of past samples holding at least ``min_counts`` counts, capped at ``max_window``:

    omega = 2 pi / N_rev * (n_k - n_j) / (t_k - t_j)        (rad/s)

The quantisation error of a count difference is below one count, so the relative error of
one estimate is below 1 / min_counts (0.25 % for the default 400) whenever the speed fills
the window, and the window (the estimate's lag is half of it) shrinks as speed grows.
"""

from __future__ import annotations

import math
from bisect import bisect_left, bisect_right
from typing import NamedTuple

COUNTS_PER_REV = 10_000  # 2500 pulses/rev, x4 quadrature
ROLLER_RADIUS = 0.010  # m
COUNT_MODULUS = 2**32
MIN_COUNTS = 400  # counts in the velocity window: < 0.25 % quantisation
MAX_WINDOW = 0.1  # s


def wrap_delta(new: int, old: int, modulus: int = COUNT_MODULUS) -> int:
    """Signed count difference new - old of a register wrapping modulo ``modulus``.

    The result lies in [-modulus/2, modulus/2): the shortest way round.
    """
    d = (new - old) % modulus
    if d >= modulus // 2:
        d -= modulus
    return d


class EncoderSample(NamedTuple):
    """One shaft at one instant.

    Attributes:
        t: s, sample instant.
        position: rad, shaft angle (unwrapped, since the first sample, plus that sample's
            register value read as a signed number).
        velocity: rad/s, angular velocity (M method over the window).
        surface_speed: m/s, R * velocity (positive = feeding).
        window: s, span of the velocity window used (0 before two samples exist).
    """

    t: float
    position: float
    velocity: float
    surface_speed: float
    window: float


class EncoderChannel:
    """One incremental encoder: wrap handling, angle, and the windowed M-method velocity.

    ``direction`` (+1 or -1) maps the counting direction to "positive when feeding".
    ``update`` returns None (and says why in ``last_rejection``) for a sample that must be
    dropped: a count that is negative or not an integer, or a time that is not after the
    previous sample's.
    """

    def __init__(
        self,
        counts_per_rev: int = COUNTS_PER_REV,
        radius: float = ROLLER_RADIUS,
        direction: int = 1,
        modulus: int = COUNT_MODULUS,
        min_counts: int = MIN_COUNTS,
        max_window: float = MAX_WINDOW,
    ) -> None:
        if counts_per_rev <= 0:
            raise ValueError(f"counts_per_rev must be > 0, got {counts_per_rev}")
        if not (math.isfinite(radius) and radius > 0.0):
            raise ValueError(f"radius must be > 0 m, got {radius}")
        if direction not in (1, -1):
            raise ValueError(f"direction must be +1 or -1, got {direction}")
        if modulus < 2:
            raise ValueError(f"modulus must be >= 2, got {modulus}")
        if min_counts < 1:
            raise ValueError(f"min_counts must be >= 1, got {min_counts}")
        if not (math.isfinite(max_window) and max_window > 0.0):
            raise ValueError(f"max_window must be > 0 s, got {max_window}")
        self.counts_per_rev = counts_per_rev
        self.radius = radius
        self.direction = direction
        self.modulus = modulus
        self.min_counts = min_counts
        self.max_window = max_window
        self.last_rejection = ""
        self.reset()

    def reset(self) -> None:
        self._raw: int | None = None
        self._count = 0  # unwrapped, in counting direction
        # the samples of the window, oldest first, from index _first (the lists are
        # compacted now and then instead of popped from the front)
        self._times: list[float] = []
        self._counts: list[int] = []
        self._first = 0
        # from this index on the counts never decrease (index > len: they did, lately)
        self._rising_from = 0
        self._rpc = 2.0 * math.pi / self.counts_per_rev  # rad per count

    @property
    def rad_per_count(self) -> float:
        return self._rpc

    def update(self, raw: object, t: float) -> EncoderSample | None:
        """Take register value ``raw`` latched at time ``t`` (s). ``raw`` is typed ``object``:
        what is not an integer count is refused here (``bad_count``), not at the call (the
        module is compiled, mts_core.compiled, and would check an ``int`` annotation itself,
        taking a bool for one)."""
        if isinstance(raw, bool) or not isinstance(raw, int):
            self.last_rejection = "bad_count"
            return None
        if raw < 0 or raw >= self.modulus:
            self.last_rejection = "negative_count" if raw < 0 else "count_out_of_range"
            return None
        if not math.isfinite(t):
            self.last_rejection = "bad_time"
            return None
        times, counts = self._times, self._counts
        if len(times) > self._first and t <= times[-1]:
            self.last_rejection = "time_backwards"
            return None
        if self._raw is None:
            signed = raw - self.modulus if raw >= self.modulus // 2 else raw
            self._count = signed
        else:
            self._count += wrap_delta(raw, self._raw, self.modulus)
        self._raw = raw
        if len(times) > self._first and self._count < counts[-1]:
            self._rising_from = len(times)  # a fall: the rising run starts with this sample
        times.append(t)
        counts.append(self._count)
        first = self._first
        while len(times) - first > 2 and t - times[first + 1] >= self.max_window:
            first += 1
        if first > 256 and first * 2 > len(times):  # compact: drop what left the window
            del times[:first], counts[:first]
            self._rising_from = max(0, self._rising_from - first)
            first = 0
        self._first = first
        omega, window = self._velocity()
        sign = self.direction
        return EncoderSample(
            t,
            sign * self._count * self._rpc,
            sign * omega,
            sign * omega * self.radius,
            window,
        )

    def _velocity(self) -> tuple[float, float]:
        """(rad/s in counting direction, window s): M method over the adaptive window.

        The window starts at the newest sample j (j < k, k the newest) that is at least
        ``min_counts`` away from k, or whose predecessor is more than ``max_window`` before
        k, else at the oldest: the scan back from k. While the counts have not fallen over
        the window both tests are monotone in j, and bisection finds the same j."""
        times, counts, first = self._times, self._counts, self._first
        n = len(times)
        if n - first < 2:
            return 0.0, 0.0
        t_k, n_k = times[-1], counts[-1]
        if self._rising_from <= first:
            # counts[first:] never decrease. A(j): n_k - n_j >= min_counts holds for j <= ja;
            # B(j): t_k - t_{j-1} > max_window for j <= jb; the scan stops at max(ja, jb)
            ja = bisect_right(counts, n_k - self.min_counts, first, n - 1) - 1
            w = self.max_window
            i = bisect_left(times, t_k - w, first, n - 2) - 1  # about the last t_i < t_k - W
            while i >= first and not t_k - times[i] > w:
                i -= 1  # the test is t_k - t_i > W: settle bisect's rounding both ways
            while i + 1 <= n - 3 and t_k - times[i + 1] > w:
                i += 1
            j = max(ja, i + 1 if i >= first else first)
            if j <= first:
                j = first
        else:
            j = n - 2
            while j > first:
                n_j = counts[j]
                if abs(n_k - n_j) >= self.min_counts or t_k - times[j - 1] > self.max_window:
                    break
                j -= 1
        t_j, n_j = times[j], counts[j]
        dt = t_k - t_j
        return (n_k - n_j) * self._rpc / dt, dt
