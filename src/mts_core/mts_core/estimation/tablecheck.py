"""Does the line table belong to the sheet being read? The spacing irregularity as a fingerprint.

A sheet's printed lines are spaced ``pitch * (1 + 0.03 n_i)`` (mts_core.lines): the 3 %
irregularity is the sheet's own, and its look-up table (``mts calibrate lut``) records it.
Read through another sheet's table, the estimator's positions are off by the difference of
two random walks (a few tenths of a per cent of speed over the counting window: fuzzy4 1.03 %
RMS through seed 0's table on seed 4's sheet, 0.38 % through its own). So the table is
checked against the edges as they are read.

The check: for each sensor and polarity, the intervals between the edges of consecutive lines,
each divided by the mean of its ``2 k + 1`` neighbours (what the speed does over a few lines
divides out), averaged over the series at each line; the table's spacings normalised the
same way. If the table is the sheet's, the two correlate: with the measured spacing the
table's plus independent timing noise, the correlation is ``r_exp = sd(table) / sd(measured)``
(1 with exact edge times; 0.6 at 60 mm/s and 0.4 at 200 mm/s through the test-bed's 1 kHz
DAQ). Through another sheet's table it is 0 within ``1 / sqrt(n)`` over ``n`` lines. The
verdict, once ``r_exp / 2`` is ``z / sqrt(n)`` away from 0 (``z`` = 3): **match** when
``r >= r_exp / 2`` (a wrong table passes with a chance of about 0.1 %); **mismatch** when
``r`` is also within ``z_zero / sqrt(n)`` of 0 (``z_zero`` = 2), no correlation at all;
otherwise, or when the reading is too noisy to tell (stick-slip, a stalled sheet),
**pending**. The mismatch asks more than the half-way mark because a right table can read low
for a while: at 200 mm/s a line passes every 3 ms, three samples of the 1 kHz DAQ, and the
quantised intervals show the printing only when an edge's phase against the DAQ's grid
crosses a sample (0.02 over the first 100 lines, 0.27 over the sheet). A count that slipped
by a line shows as the match at another lag (``lag``), said, not hidden.

ROS-free; the estimator's stage (mts_core.estimation.stage) runs it beside every method, in
the node and in the core loop alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mts_core.estimation.lut import LineTable
from mts_core.values import frozen_reduce

PENDING, MATCH, MISMATCH = "pending", "match", "mismatch"
# the core loop given the plant's own line positions: nothing to check (it holds by construction)
TRUE_TABLE = "true table"


@dataclass(frozen=True)
class TableCheckConfig:
    """``min_lines``: intervals before any verdict, ``mismatch_lines`` before a mismatch (a
    table noisier than the printing reads low at first); ``neighbours``: k, the half-width of
    the local median each interval is divided by; ``outlier``: a normalised interval beyond
    this (an interval twice its neighbours' or more: a pause, a stall; the 1 kHz DAQ's
    quantisation at 200 mm/s is 0.33) is left out; ``z``: the verdict's margin in standard errors;
    ``z_zero``: a mismatch also needs ``r`` within this many standard errors of 0;
    ``max_lag``: the line offsets the match is also looked for at (a slipped count);
    ``every``: lines of sensor 0 between two evaluations until the verdict is decided (then
    once more at the sheet's end)."""

    min_lines: int = 40
    mismatch_lines: int = 150
    neighbours: int = 4
    outlier: float = 1.0
    z: float = 3.0
    z_zero: float = 2.0
    max_lag: int = 2
    every: int = 25

    def __post_init__(self) -> None:
        if not (self.min_lines >= 10 and self.neighbours >= 1 and self.max_lag >= 0 and self.every >= 1):
            raise ValueError(f"TableCheckConfig out of range: {self}")
        if not (math.isfinite(self.z) and self.z > 0.0):
            raise ValueError(f"TableCheckConfig.z = {self.z}: must be positive")

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        return frozen_reduce(self)  # pickled and copied compiled as interpreted


@dataclass(frozen=True)
class TableVerdict:
    """The check's state for the current (or last) sheet: ``verdict`` (pending | match |
    mismatch), ``r`` the correlation at lag 0, ``expected`` what the sheet's own table gives
    at this noise (``r_exp``), ``lines`` the intervals compared, ``lag`` the line offset of
    the best correlation (``best_r``), ``sheet`` the sheet's count, ``joined`` the sheet was
    joined part-way (its line index unknown: not checked)."""

    verdict: str = PENDING
    r: float = math.nan
    expected: float = math.nan
    lines: int = 0
    lag: int = 0
    best_r: float = math.nan
    sheet: int = 0
    joined: bool = False

    def describe(self) -> str:
        if self.verdict == TRUE_TABLE:
            return "not checked: the estimator reads the simulated sheet's true line positions"
        if self.joined:
            return "not checked: the sheet was joined part-way (its line index unknown)"
        if self.lines == 0:
            return "pending: no lines read yet"
        if self.expected == 0.0:
            return "not checked: the table's spacing is uniform (no fingerprint to compare)"
        fig = f"r {self.r:.2f} (the sheet's own table: {self.expected:.2f}) over {self.lines} lines"
        slipped = self.lag != 0 and self.best_r >= self.expected / 2.0 > self.r
        if slipped:
            fig += f"; at an offset of {self.lag:+d} lines r {self.best_r:.2f}: a count slipped"
        if self.verdict == MATCH:
            return f"matches the sheet: {fig}"
        if self.verdict == MISMATCH:
            return (
                f"does not match the sheet: its spacing does not carry this sheet's fingerprint, {fig}; "
                "it is another sheet's table, or one noisier than the printing: velocities through it "
                "are off by its position errors (a table of this sheet: mts calibrate lut)"
            )
        return f"pending: {fig}"

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        return frozen_reduce(self)  # pickled and copied compiled as interpreted


def normalised(d: NDArray[np.float64], k: int, limit: float = math.inf) -> NDArray[np.float64]:
    """Each of ``d`` divided by the median of its finite neighbours within k (2k + 1 of them
    inside, fewer at the ends), minus 1; nan where ``d`` is, and where the result is beyond
    ``limit`` (a pause or a stall of the sheet: one such interval must neither set its
    neighbours' reference, which the median keeps it from, nor the spread)."""
    n = d.size
    if n == 0:
        return d.copy()
    padded = np.concatenate([np.full(k, np.nan), d, np.full(k, np.nan)])
    # the median of each window's finite values (the lower one of an even count): sorted, nan last
    ranked = np.sort(np.lib.stride_tricks.sliding_window_view(padded, 2 * k + 1), axis=1)
    count = np.isfinite(ranked).sum(axis=1)
    ref = ranked[np.arange(n), np.maximum(count - 1, 0) // 2]
    with np.errstate(invalid="ignore", divide="ignore"):
        out = d / ref - 1.0
    out[~np.isfinite(out) | (np.abs(out) > limit)] = np.nan
    return out


class TableCheck:
    """Feed it every edge (:meth:`on_edge`) with the estimator's sheet count; read
    :attr:`verdict`. ``table``: the estimator's table."""

    def __init__(self, table: LineTable, config: TableCheckConfig | None = None) -> None:
        self.config = config or TableCheckConfig()
        self.table = table
        self._spacing = normalised(np.diff(table.leading), self.config.neighbours)
        # a table of uniform pitch has no fingerprint (its spacing varies in the 15th digit)
        self.uniform = not float(np.nanstd(self._spacing)) > 1e-9
        self.verdict = TableVerdict()
        self.mismatches = 0  # sheets called a mismatch (the current one too: a verdict is kept)
        self.first_mismatch: TableVerdict | None = None
        self.last_match: TableVerdict | None = None
        self._reset(0, 0)

    def _reset(self, sheet: int, joined_sheets: int) -> None:
        # per sensor: line index of the last rising edge (-1: none), the edge times per line
        self._line = [-1, -1]
        self._last_rising: list[bool | None] = [None, None]  # the polarity of the last edge, per sensor
        self._last_t = [-math.inf, -math.inf]  # s, the last edge's time, per sensor
        self._times: list[list[list[float]]] = [[[], []], [[], []]]  # [sensor][falling?][line]
        self._next_eval = self.config.min_lines
        self._joined = False
        self._joined_before = joined_sheets  # the estimator's joined sheets when this sheet began
        self._sheet = sheet
        self.verdict = TableVerdict(sheet=sheet)

    def on_edge(self, t: float, sensor: int, rising: bool, sheet: int, joined_sheets: int = 0) -> None:
        """One edge (time s, sensor 0|1, rising) while the estimator reads sheet ``sheet``
        (its count of sheets started), having joined ``joined_sheets`` part-way: a sheet
        whose join the estimator counts (its line index unknown) is not checked. No method
        decides a join on a sheet's first edge, so a join counted after the last sheet's last
        edge is that sheet's. Edges are placed by their own count of the lines from the
        sheet's first edge."""
        if sheet != self._sheet:
            if self._sheet > 0:
                self.finish()  # the sheet's figures to its last edge
            self._reset(sheet, joined_sheets)
        if joined_sheets > self._joined_before and not self._joined:
            self._joined = True
            self.verdict = TableVerdict(sheet=sheet, joined=True)
        if self._joined or sensor not in (0, 1) or not math.isfinite(t) or sheet <= 0:
            return
        if t < self._last_t[sensor]:
            return  # a stamp before this sensor's last (the estimator drops it too)
        self._last_t[sensor] = t
        # the line of this edge, counted as a counter on the output does: a switch of the
        # polarity it had last time was missed (an edge the estimator dropped, a pulse the
        # DAQ did not see), so two rising edges are two lines, and so are two falling ones
        if rising or self._last_rising[sensor] is not True:
            self._line[sensor] += 1  # a falling edge after a rising one is that line's
        self._last_rising[sensor] = rising
        i = self._line[sensor]
        times = self._times[sensor][0 if rising else 1]
        if i >= self.table.n_lines or len(times) > i:
            return  # past the table
        times.extend([math.nan] * (i - len(times)))
        times.append(t)
        if sensor == 0 and rising and self._line[0] + 1 >= self._next_eval:
            self._next_eval += self.config.every
            if self.verdict.verdict == PENDING:  # decided: its figures are updated at the sheet's end
                self.evaluate()

    def finish(self) -> TableVerdict:
        """Evaluate what the sheet gave (its end, or a run's): the verdict."""
        self.evaluate()
        return self.verdict

    def result(self) -> TableVerdict:
        """The check over every sheet so far, the current one evaluated to its last edge:
        :meth:`summary`."""
        self.finish()
        return self.summary()

    def summary(self) -> TableVerdict:
        """The check over every sheet so far, as it stands: the first mismatch if any sheet
        gave one, else the current sheet's verdict once decided, else the last sheet that
        matched (else the current sheet's, pending)."""
        current = self.verdict
        if self.first_mismatch is not None:
            return self.first_mismatch
        if current.verdict != PENDING or self.last_match is None:
            return current
        return self.last_match

    def evaluate(self) -> None:
        """The verdict from the edges read so far on this sheet (kept once decided: a verdict
        is not taken back by the sheet's tail)."""
        cfg = self.config
        if self._joined:
            return
        measured = self._measured()
        n_all = min(measured.size, self._spacing.size)
        if n_all < cfg.min_lines:
            return
        m = measured[:n_all]
        corr = {}
        for lag in range(-cfg.max_lag, cfg.max_lag + 1):
            lo, hi = max(0, -lag), min(n_all, self._spacing.size - lag)
            a, b = m[lo:hi], self._spacing[lo + lag : hi + lag]
            ok = np.isfinite(a) & np.isfinite(b)
            if ok.sum() >= cfg.min_lines:
                corr[lag] = (_pearson(a[ok], b[ok]), int(ok.sum()))
        if 0 not in corr:
            return
        r, n = corr[0]
        if self.uniform:
            self.verdict = TableVerdict(PENDING, r, 0.0, n, 0, r, self._sheet)
            return
        ok = np.isfinite(m)
        sd_meas = float(np.std(m[ok]))
        sd_table = float(np.nanstd(self._spacing[:n_all][ok]))
        # what the sheet's own table would give: the smaller spread over the larger (the
        # measured spacing is the printing plus timing noise; a measured table carries noise
        # of its own)
        expected = min(sd_table, sd_meas) / max(sd_table, sd_meas) if sd_meas > 0.0 else math.nan
        lag, (best, _) = max(corr.items(), key=lambda kv: kv[1][0])
        verdict = self.verdict.verdict
        if verdict == PENDING and math.isfinite(expected) and expected / 2.0 >= cfg.z / math.sqrt(n):
            if best >= expected / 2.0:
                verdict = MATCH  # at lag 0, or at another: the count slipped, the table is right
            elif n >= cfg.mismatch_lines and r < cfg.z_zero / math.sqrt(n):
                verdict = MISMATCH  # no correlation at all, at no offset
        decided = verdict != self.verdict.verdict
        self.verdict = TableVerdict(verdict, r, expected, n, lag, best, self._sheet)
        if decided and verdict == MISMATCH:
            self.mismatches += 1
            if self.first_mismatch is None:
                self.first_mismatch = self.verdict
        if verdict == MATCH:
            self.last_match = self.verdict

    def _measured(self) -> NDArray[np.float64]:
        """The measured normalised spacing per line interval, averaged over the series."""
        k = self.config.neighbours
        rows = []
        for sensor in self._times:
            for times in sensor:
                if len(times) > 2 * k + 2:
                    d = np.diff(np.asarray(times, dtype=np.float64))
                    rows.append(normalised(d, k, self.config.outlier))
        if not rows:
            return np.empty(0)
        n = max(r.size for r in rows)
        stack = np.full((len(rows), n), np.nan)
        for j, row in enumerate(rows):
            stack[j, : row.size] = row
        ok = np.isfinite(stack)
        cnt = ok.sum(axis=0)
        total = np.where(ok, stack, 0.0).sum(axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(cnt > 0, total / cnt, np.nan)


def _pearson(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    a = a - a.mean()
    b = b - b.mean()
    den = math.sqrt(float(a @ a) * float(b @ b))
    return float(a @ b) / den if den > 0.0 else math.nan
