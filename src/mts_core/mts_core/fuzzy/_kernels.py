"""numba kernels behind :class:`mts_core.fuzzy.engine.FuzzyEngine` (the ``numba`` backend).

One compiled rule base is one flat float64 buffer (:class:`Layout` builds it): a header of
offsets, the tables (universes, sampled MFs and their slopes, trapezoid weights, term
supports), a postfix rule program, and scratch space the kernel writes (inputs, membership
values, cuts, outputs, the aggregate, cut-crossing points). Integers (offsets, sizes, op
codes) are stored as floats (exact below 2**53). The kernels are generic: the same machine
code serves every rule base, so ``cache=True`` lets a new process load it from numba's
on-disk cache instead of compiling it (about 1 s here, measured by
``benchmarks/bench_fuzzy.py jit``).

A call from Python costs about as much as everything it computes, so there is one kernel per
number of inputs (``kernel(n)``: ``k(B, x0, .., x{n-1}) -> float``, explicit float64
signature so int arguments are converted, not recompiled for) and ``kernel_buffer()`` for
more inputs (written into the buffer first). They return the crisp output when there is one
centroid output and a rule fired; NaN otherwise, and then the caller reads the buffer
(status, outputs, no-fire flags, cuts).

The arithmetic is that of the pure-Python path (``engine.py``), operation by operation, for
fuzzification and rules; the centroid is the exact area/moment of scikit-fuzzy's upsampled
polyline (grid plus cut-crossing points), computed as the trapezoid sums on the grid plus a
correction on each segment holding crossing points. Only numba's absence changes the
backend; nothing here imports numba at module import if it is missing.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from functools import cache
from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

numba: Any
try:
    import numba as _numba

    numba = _numba
    NUMBA_VERSION: str = str(numba.__version__)
    NUMBA_ERROR = ""
except Exception as _err:  # ImportError, or a broken llvmlite/numpy pairing
    numba = None
    NUMBA_VERSION = ""
    NUMBA_ERROR = f"{type(_err).__name__}: {_err}"

# header slots
H_NIN = 0
H_NOUT = 1
H_STATUS = 2  # written: 0 ok, 1 non-finite input
H_BAD = 3  # written: index of the non-finite input
H_IN = 4  # offset of the inputs (buffer kernel; the arity kernels write them there too)
H_OUTV = 5  # offset of the n_out crisp outputs (written)
H_FLAG = 6  # offset of the n_out flags (written): 0 fired, 1 no rule fired, 2 defuzzify in Python
H_CUTS = 7  # offset of the cuts (written), outputs' rule-named terms back to back
H_MU = 8  # offset of the antecedent membership values (scratch)
H_STACK = 9  # offset of the rule-evaluation stack (scratch)
H_INDESC = 10  # offset of the input descriptors
H_PROG = 11  # offset of the rule program
H_NPROG = 12  # number of program ops
H_OUTDESC = 13  # offset of the output descriptors
H_KQ = 14  # offset of the crossing-point scratch (positions)
H_KS = 15  # offset of the crossing-point scratch (segments)
H_AGG = 16  # offset of the aggregate scratch (one grid, the largest output's)
H_NCUTS = 17
HEADER = 18

IN_DESC = 6  # n, offset X, number of terms, first mu index, offset M (terms x n), offset S
OUT_DESC = (
    10  # method, n, offset X, T, first cut index, default, offset M, offset S, offset W, offset supports
)
OP = 4  # code, a, b, c

# program op codes
PUSH = 0  # push mu[a]
NOT = 1  # top = 1 - top
AND_MIN = 2
AND_PROD = 3
OR_MAX = 4
OR_PROBOR = 5
RULE = 6  # pop the firing strength into the rule register
CONS = 7  # cut[a] (+)= register * b, accumulated by kind c
ACC_SET = 0
ACC_MAX = 1
ACC_PROBOR = 2

METHOD_CENTROID = 0
METHOD_PYTHON = 1

_EPS = float(np.finfo(float).eps)
MAX_ARITY = 6


class Layout:
    """Builds the flat buffer: ``add`` returns the offset of each appended block."""

    def __init__(self) -> None:
        self._blocks: list[FloatArray] = [np.zeros(HEADER)]
        self._size = HEADER
        self.header = self._blocks[0]

    def add(self, values: npt.ArrayLike) -> int:
        a = np.ascontiguousarray(values, dtype=np.float64).ravel()
        off = self._size
        self._blocks.append(a)
        self._size += a.size
        return off

    def reserve(self, n: int) -> int:
        return self.add(np.zeros(max(int(n), 1)))

    def build(self) -> FloatArray:
        return np.ascontiguousarray(np.concatenate(self._blocks))


def _support(m: FloatArray) -> tuple[int, int]:
    nz = np.nonzero(m > 0.0)[0]
    if nz.size == 0:
        return 1, 0  # empty: first > last
    return int(nz[0]), int(nz[-1])


def pack(
    inputs: Sequence[tuple[FloatArray, Sequence[FloatArray]]],
    program: Sequence[tuple[int, float, float, float]],
    n_mu: int,
    stack_depth: int,
    outputs: Sequence[tuple[int, FloatArray, FloatArray, FloatArray, float]],
) -> FloatArray:
    """The buffer for one rule base.

    ``inputs``: per input, its universe and its terms' sampled MFs (mu indices are assigned
    in this order); ``program``: postfix ops; ``outputs``: per output (method code, universe,
    M (T, n) of its rule-named terms, W (2, n) trapezoid weights, no-fire default); the cuts
    of output k's terms follow those of output k-1.
    """
    L = Layout()
    h = L.header
    h[H_NIN] = len(inputs)
    h[H_NOUT] = len(outputs)
    h[H_IN] = L.reserve(len(inputs))
    h[H_OUTV] = L.reserve(len(outputs))
    h[H_FLAG] = L.reserve(len(outputs))
    n_cuts = sum(int(o[2].shape[0]) for o in outputs)
    h[H_NCUTS] = n_cuts
    h[H_CUTS] = L.reserve(n_cuts)
    h[H_MU] = L.reserve(n_mu)
    h[H_STACK] = L.reserve(stack_depth + 1)
    desc: list[float] = []
    mu = 0
    for x, mfs in inputs:
        M = np.array(mfs, dtype=np.float64).reshape(len(mfs), x.size)
        S = np.zeros_like(M)
        S[:, :-1] = np.diff(M, axis=1) / np.diff(x)  # the Python path's slopes, same formula
        desc += [x.size, L.add(x), len(mfs), mu, L.add(M), L.add(S)]
        mu += len(mfs)
    h[H_INDESC] = L.add(desc)
    h[H_PROG] = L.add(np.array(program, dtype=np.float64).reshape(-1, OP)) if program else L.reserve(OP)
    h[H_NPROG] = len(program)
    odesc: list[float] = []
    first_cut = 0
    n_max = 1
    kinks = 1
    for method, x, M, W, default in outputs:
        T, n = M.shape
        S = np.zeros_like(M)
        if T:
            S[:, :-1] = np.diff(M, axis=1) / np.diff(x)
        sup = [v for row in M for v in _support(row)]
        odesc += [
            method,
            n,
            L.add(x),
            T,
            first_cut,
            default,
            L.add(M) if T else L.reserve(1),
            L.add(S) if T else L.reserve(1),
            L.add(W),
            L.add(sup) if T else L.reserve(2),
        ]
        first_cut += T
        n_max = max(n_max, n)
        kinks = max(kinks, T * n)
    h[H_OUTDESC] = L.add(odesc)
    h[H_KQ] = L.reserve(kinks)
    h[H_KS] = L.reserve(kinks)
    h[H_AGG] = L.reserve(n_max)
    return L.build()


# ---------------------------------------------------------------------- kernels (plain Python;
# jitted below when numba imports). Written for numba: scalar loops over the buffer.
def _centroid_py(B: FloatArray, d0: int, cb: int) -> tuple[float, bool]:
    """Exact centroid of scikit-fuzzy's upsampled aggregate for one output (descriptor d0)."""
    n = int(B[d0 + 1])
    ox = int(B[d0 + 2])
    T = int(B[d0 + 3])
    dflt = B[d0 + 5]
    om = int(B[d0 + 6])
    osl = int(B[d0 + 7])
    ow = int(B[d0 + 8])
    osup = int(B[d0 + 9])
    agg = int(B[H_AGG])
    kq = int(B[H_KQ])
    ks = int(B[H_KS])
    lo = n
    hi = -1
    for t in range(T):
        if B[cb + t] > 0.0:
            f = int(B[osup + 2 * t])
            la = int(B[osup + 2 * t + 1])
            if f <= la:
                if f < lo:
                    lo = f
                if la > hi:
                    hi = la
    if hi < lo:
        return dflt, True
    lo = lo - 1 if lo > 0 else 0
    hi = hi + 1 if hi < n - 1 else n - 1
    for i in range(lo, hi + 1):
        B[agg + i] = 0.0
    nk = 0
    for t in range(T):
        c = B[cb + t]
        if c <= 0.0:
            continue
        f = int(B[osup + 2 * t])
        la = int(B[osup + 2 * t + 1])
        if f > la:
            continue
        row = om + t * n
        for i in range(f, la + 1):
            m = B[row + i]
            v = c if c < m else m
            if v > B[agg + i]:
                B[agg + i] = v
        # cut crossings (scikit-fuzzy's _interp_universe_fast: where m >= c changes)
        i0 = f - 1 if f > 0 else 0
        i1 = la if la < n - 1 else n - 2
        above = B[row + i0] >= c
        for i in range(i0, i1 + 1):
            nxt = B[row + i + 1] >= c
            if nxt != above:
                x1 = B[ox + i]
                x2 = B[ox + i + 1]
                m1 = B[row + i]
                q = x1 + (c - m1) * (x2 - x1) / (B[row + i + 1] - m1)
                if x1 < q and q < x2:
                    j = nk
                    while j > 0 and B[kq + j - 1] > q:
                        B[kq + j] = B[kq + j - 1]
                        B[ks + j] = B[ks + j - 1]
                        j -= 1
                    B[kq + j] = q
                    B[ks + j] = i
                    nk += 1
            above = nxt
    sa = 0.0
    sm = 0.0
    nonzero = False
    for i in range(lo, hi + 1):
        y = B[agg + i]
        if y != 0.0:
            nonzero = True
            sa += B[ow + i] * y
            sm += B[ow + n + i] * y
    if not nonzero:
        return dflt, True
    # each segment holding crossing points: refined polyline minus its chord
    j = 0
    while j < nk:
        i = int(B[ks + j])
        e = j + 1
        while e < nk and int(B[ks + e]) == i:
            e += 1
        x1 = B[ox + i]
        x2 = B[ox + i + 1]
        y1 = B[agg + i]
        y2 = B[agg + i + 1]
        pa = 0.0
        pm = 0.0
        xa = x1
        ya = y1
        for g in range(j, e):
            q = B[kq + g]
            d = q - x1
            w = 0.0
            for s in range(T):
                cs = B[cb + s]
                if cs > 0.0:
                    v = B[osl + s * n + i] * d + B[om + s * n + i]
                    if cs < v:
                        v = cs
                    if v > w:
                        w = v
            dx = q - xa
            pa += 0.5 * dx * (ya + w)
            pm += dx * (ya * (2.0 * xa + q) + w * (xa + 2.0 * q)) / 6.0
            xa = q
            ya = w
        dx = x2 - xa
        pa += 0.5 * dx * (ya + y2)
        pm += dx * (ya * (2.0 * xa + x2) + y2 * (xa + 2.0 * x2)) / 6.0
        dx = x2 - x1
        sa += pa - 0.5 * dx * (y1 + y2)
        sm += pm - dx * (y1 * (2.0 * x1 + x2) + y2 * (x1 + 2.0 * x2)) / 6.0
        j = e
    return sm / (sa if sa > _EPS else _EPS), False


def _core_py(B: FloatArray) -> float:
    """Evaluate the inputs in the buffer; see the module docstring for the result."""
    n_in = int(B[H_NIN])
    off_in = int(B[H_IN])
    for i in range(n_in):
        if not math.isfinite(B[off_in + i]):
            B[H_STATUS] = 1.0
            B[H_BAD] = i
            return math.nan
    B[H_STATUS] = 0.0
    # fuzzification: clip, bisect, np.interp's formula on the sampled MFs
    mu0 = int(B[H_MU])
    desc = int(B[H_INDESC])
    for i in range(n_in):
        d0 = desc + IN_DESC * i
        n = int(B[d0])
        ox = int(B[d0 + 1])
        nt = int(B[d0 + 2])
        mb = mu0 + int(B[d0 + 3])
        om = int(B[d0 + 4])
        osl = int(B[d0 + 5])
        v = B[off_in + i]
        if v < B[ox]:
            v = B[ox]
        elif v > B[ox + n - 1]:
            v = B[ox + n - 1]
        a = 0
        b = n
        while a < b:  # bisect_right
            mid = (a + b) // 2
            if v < B[ox + mid]:
                b = mid
            else:
                a = mid + 1
        j = a - 1
        if j >= n - 1:
            for k in range(nt):
                B[mb + k] = B[om + k * n + n - 1]
        else:
            d = v - B[ox + j]
            for k in range(nt):
                B[mb + k] = B[osl + k * n + j] * d + B[om + k * n + j]
    # rules
    st = int(B[H_STACK])
    cuts = int(B[H_CUTS])
    p = int(B[H_PROG])
    sp = 0
    r = 0.0
    for q in range(int(B[H_NPROG])):
        o = p + OP * q
        code = int(B[o])
        if code == PUSH:
            B[st + sp] = B[mu0 + int(B[o + 1])]
            sp += 1
        elif code == NOT:
            B[st + sp - 1] = 1.0 - B[st + sp - 1]
        elif code <= OR_PROBOR:
            y = B[st + sp - 1]
            x = B[st + sp - 2]
            sp -= 1
            if code == AND_MIN:
                v = x if x < y else y
            elif code == AND_PROD:
                v = x * y
            elif code == OR_MAX:
                v = x if x > y else y
            else:
                v = x + y - x * y
            B[st + sp - 1] = v
        elif code == RULE:
            sp -= 1
            r = B[st + sp]
        else:
            ci = cuts + int(B[o + 1])
            act = r * B[o + 2]
            kind = int(B[o + 3])
            if kind == ACC_SET:
                B[ci] = act
            elif kind == ACC_MAX:
                c = B[ci]
                B[ci] = act if act > c else c
            else:
                c = B[ci]
                B[ci] = act + c - act * c
    # defuzzification
    n_out = int(B[H_NOUT])
    od = int(B[H_OUTDESC])
    outv = int(B[H_OUTV])
    flag = int(B[H_FLAG])
    res = math.nan
    for k in range(n_out):
        d0 = od + OUT_DESC * k
        if int(B[d0]) != METHOD_CENTROID:
            B[flag + k] = 2.0
            continue
        y, nf = _centroid(B, d0, cuts + int(B[d0 + 4]))
        B[outv + k] = y
        B[flag + k] = 1.0 if nf else 0.0
        if n_out == 1 and not nf:
            res = y
    return res


def _with_inputs_py(B: FloatArray, x: tuple[float, ...]) -> float:
    """Write the inputs ``x`` into the buffer's input slots, then evaluate (``_core``).

    The arity kernels hand their arguments over as one tuple. numba inlines this into each
    of them (``inline="always"``: typed for the kernel's tuple length inside the kernel's own
    compilation, no separate function to compile or cache), so a kernel compiles and runs as
    fast as one with its stores written out."""
    o = int(B[H_IN])
    for i in range(len(x)):
        B[o + i] = x[i]
    return _core(B)


def _k1(B: FloatArray, x0: float) -> float:
    return _with_inputs(B, (x0,))


def _k2(B: FloatArray, x0: float, x1: float) -> float:
    return _with_inputs(B, (x0, x1))


def _k3(B: FloatArray, x0: float, x1: float, x2: float) -> float:
    return _with_inputs(B, (x0, x1, x2))


def _k4(B: FloatArray, x0: float, x1: float, x2: float, x3: float) -> float:
    return _with_inputs(B, (x0, x1, x2, x3))


def _k5(B: FloatArray, x0: float, x1: float, x2: float, x3: float, x4: float) -> float:
    return _with_inputs(B, (x0, x1, x2, x3, x4))


def _k6(B: FloatArray, x0: float, x1: float, x2: float, x3: float, x4: float, x5: float) -> float:
    return _with_inputs(B, (x0, x1, x2, x3, x4, x5))


def _kb(B: FloatArray) -> float:
    return _core(B)


_ARITY: dict[int, Callable[..., float]] = {1: _k1, 2: _k2, 3: _k3, 4: _k4, 5: _k5, 6: _k6}

# the plain functions call each other through these names; numba resolves them at compile
# time, so they are rebound to dispatchers when numba is present
_centroid: Any = _centroid_py
_core: Any = _core_py
_with_inputs: Any = _with_inputs_py
if numba is not None:
    _centroid = numba.njit(cache=True)(_centroid_py)
    _core = numba.njit(cache=True)(_core_py)
    _with_inputs = numba.njit(inline="always")(_with_inputs_py)


@cache
def kernel(n_inputs: int) -> Callable[..., float]:
    """The compiled kernel ``k(B, x0, .., x{n-1}) -> float`` (compiles, or loads the cache)."""
    if numba is None:
        raise RuntimeError(f"numba is not available ({NUMBA_ERROR})")
    f = _ARITY[n_inputs]
    sig = numba.float64(numba.float64[::1], *([numba.float64] * n_inputs))
    return numba.njit(sig, cache=True)(f)


@cache
def kernel_buffer() -> Callable[[FloatArray], float]:
    """The compiled kernel ``k(B) -> float`` reading the inputs from the buffer."""
    if numba is None:
        raise RuntimeError(f"numba is not available ({NUMBA_ERROR})")
    return numba.njit(numba.float64(numba.float64[::1]), cache=True)(_kb)
