"""Loop latency over a sliding window: the plant's measure of sample -> actuation time."""

from __future__ import annotations

import numpy as np


class LatencyWindow:
    """The last ``size`` latencies (s) in a ring buffer; percentiles over what it holds."""

    def __init__(self, size: int) -> None:
        if size < 1:
            raise ValueError(f"latency window size must be >= 1 sample, got {size}")
        self._buf = np.empty(int(size), dtype=np.float64)
        self._n = 0  # samples ever added

    def add(self, latency: float) -> None:
        self._buf[self._n % self._buf.size] = latency
        self._n += 1

    @property
    def count(self) -> int:
        """Samples in the window."""
        return min(self._n, self._buf.size)

    def stats(self) -> dict[str, float]:
        """p50, p99 and max (s) over the window; empty when nothing was added."""
        if self._n == 0:
            return {}
        held = self._buf[: self.count]
        p50, p99 = np.percentile(held, [50.0, 99.0])
        return {"p50": float(p50), "p99": float(p99), "max": float(held.max())}
