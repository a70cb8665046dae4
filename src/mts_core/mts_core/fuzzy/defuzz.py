"""The defuzzification numerics of the engine (:mod:`.engine`): exact trapezoid sums of a
piecewise-linear aggregate, the look-up tables that give ``sum_i w_i min(c, P_i)`` for any cut
``c`` by one bisection, and scikit-fuzzy's ``bisector`` reproduced bit for bit."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

DEFUZZ_METHODS = ("centroid", "bisector", "mom", "som", "lom")
EPS = float(np.finfo(float).eps)

Table = tuple[list[float], list[float], list[float], list[float], list[float]]


def h_table(P: FloatArray, W: FloatArray) -> Table:
    """Tables giving ``sum_i W[r, i] * min(c, P_i)`` for any c by one bisection.

    Sorted values ``ps``; prefix sums of ``w * P`` over the k smallest, suffix sums of ``w``
    over the rest: ``H(c) = cp[k] + c * sw[k]`` with ``k = bisect_right(ps, c)``.
    """
    order = np.argsort(P, kind="stable")
    ps = P[order]
    out: list[list[float]] = [ps.tolist()]
    cps: list[list[float]] = []
    sws: list[list[float]] = []
    for r in range(2):
        w = W[r][order]
        cps.append(np.concatenate([[0.0], np.cumsum(w * ps)]).tolist())
        sws.append(np.concatenate([np.cumsum(w[::-1])[::-1], [0.0]]).tolist())
    return (out[0], cps[0], cps[1], sws[0], sws[1])


def is_increasing(x: FloatArray) -> bool:
    return bool(x.size >= 2 and np.all(np.diff(x) > 0))


def unimodal_peak(m: FloatArray) -> int:
    """First argmax if ``m`` is non-decreasing up to it and non-increasing after, else -1."""
    p = int(np.argmax(m))
    if np.all(np.diff(m[: p + 1]) >= 0) and np.all(np.diff(m[p:]) <= 0):
        return p
    return -1


def grid_weights(x: FloatArray) -> FloatArray:
    """Rows (area, moment): trapezoid sums over the grid are ``W @ y`` for grid values y."""
    dx = np.diff(x)
    x1, x2 = x[:-1], x[1:]
    wa = np.zeros_like(x)
    wm = np.zeros_like(x)
    wa[:-1] += 0.5 * dx
    wa[1:] += 0.5 * dx
    wm[:-1] += dx * (2.0 * x1 + x2) / 6.0
    wm[1:] += dx * (x1 + 2.0 * x2) / 6.0
    return np.ascontiguousarray(np.vstack([wa, wm]))


def poly_sums(u: Sequence[float], w: Sequence[float]) -> tuple[float, float]:
    """Exact area and first moment of the polyline through (u_k, w_k)."""
    area = 0.0
    mom = 0.0
    for k in range(len(u) - 1):
        x1, x2, y1, y2 = u[k], u[k + 1], w[k], w[k + 1]
        dx = x2 - x1
        area += 0.5 * dx * (y1 + y2)
        mom += dx * (y1 * (2.0 * x1 + x2) + y2 * (x1 + 2.0 * x2)) / 6.0
    return area, mom


def bisector_skfuzzy(x: FloatArray, y: FloatArray) -> float:
    """scikit-fuzzy's ``bisector`` (including its zero-segment bookkeeping), vectorised."""
    if len(x) == 1:
        return float(x[0])
    dx = np.diff(x)
    y1, y2 = y[:-1], y[1:]
    skip = ((y1 == 0.0) & (y2 == 0.0)) | (dx == 0.0)
    area = np.where(skip, 0.0, 0.5 * dx * (y1 + y2))
    # rectangle / triangle cases of skfuzzy give the same products bit for bit
    rect = (~skip) & (y1 == y2)
    area = np.where(rect, dx * y1, area)
    run = np.cumsum(area)
    total = float(run[-1])
    accum = np.where(skip, 0.0, run)
    index = int(np.nonzero(accum >= total / 2.0)[0][0])
    sub = 0.0 if index == 0 else float(accum[index - 1])
    xa, xb, ya, yb = float(x[index]), float(x[index + 1]), float(y[index]), float(y[index + 1])
    sub = total / 2.0 - sub
    w = xb - xa
    if ya == yb:
        return sub / ya + xa
    if ya == 0.0 and yb != 0.0:
        return xa + math.sqrt(2.0 * sub * w / yb)
    if yb == 0.0 and ya != 0.0:
        return xb - math.sqrt(w * w - (2.0 * sub * w / ya))
    m = (yb - ya) / w
    return xa - (ya - math.sqrt(ya * ya + 2.0 * m * sub)) / m
