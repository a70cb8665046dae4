"""A fast, exact evaluator for scikit-fuzzy Mamdani control systems.

:func:`compile_control_system` turns a ``skfuzzy.control.ControlSystem`` into a
:class:`FuzzyEngine` whose :meth:`FuzzyEngine.evaluate` reproduces
``ControlSystemSimulation(ctrl).compute()`` (default ``clip_to_bounds=True``) to within
rounding (|difference| well below 1e-9), at a small fraction of its cost.

What ``compute()`` does, and what is reproduced (scikit-fuzzy 0.5.0, ``skfuzzy/control``):

1. Each crisp input is clipped to its antecedent's universe ``[min, max]``.
2. Fuzzification: every term's membership is ``np.interp(value, universe, term.mf)``
   (linear interpolation of the *sampled* MF, zero outside).
3. Rules, in ``ctrl.rules`` order: the antecedent tree is combined with the rule's
   ``and_func`` / ``or_func`` (NOT is ``1 - mu``); the firing strength times the consequent
   weight is the activation; a term's cut is the accumulation (``fmax``) of its activations.
   Terms no rule names take no part.
4. Output: the universe is upsampled with the points where each term's sampled MF crosses
   its cut (``_interp_universe_fast``, ``np.union1d``); the aggregate is
   ``max_t min(cut_t, interp(term_t))`` on that universe, defuzzified by the exact
   piecewise-linear centroid (or bisector, mom, som, lom).
5. If the aggregate is identically zero ("no rule fired") ``compute()`` raises for
   centroid/bisector (the output is missing from ``sim.output``). Here the output takes a
   defined value instead -- the midpoint of the output universe, as MATLAB's ``evalfis``
   does -- and :attr:`Evaluation.no_fire` is set. (For mom/som/lom scikit-fuzzy returns a
   value of its own in that case; it is reproduced, and the flag is set too.)

How it is made fast (one input vector per call, the 500 Hz loop case). Two backends,
``FuzzyEngine.backend``:

* ``numba`` (default when numba imports): one compiled kernel does everything, see
  :mod:`._kernels`; about 1.3 us a call for fuzzy2 (docs/fuzzy.md, "Measured").
* ``python`` (the fallback, and for custom and/or/accumulation functions), below.

The python backend:

* The fuzzification and the rule base are generated as one straight-line Python function
  (no numpy scalars: numpy's per-call overhead dominates at this size).
* The centroid needs no upsampled universe: the trapezoid sums on the original grid are
  linear in the grid values (two precomputed weight vectors and one ``W @ y``), and each
  inserted cut-crossing point only changes its own grid segment, by a correction computed
  in closed form. Crossings of a unimodal sampled MF are found by bisection.
  Points inserted for zero cuts lie on (or within an ulp of) grid points and change the
  trapezoid sums by less than 1e-15; they are ignored on this path only.
* bisector, mom, som and lom use the exact upsampled path (vectorised numpy).
"""

from __future__ import annotations

import bisect
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

DEFUZZ_METHODS = ("centroid", "bisector", "mom", "som", "lom")
_EPS = float(np.finfo(float).eps)


def probor(a: Any, b: Any) -> Any:
    """Probabilistic OR, ``a + b - a*b`` (MATLAB's ``probor``); usable as a Rule ``or_func``."""
    return a + b - a * b


class EngineError(ValueError):
    """The control system cannot be compiled (names the variable/rule and the reason)."""


@dataclass(slots=True)
class Evaluation:
    """Result of one evaluation: crisp outputs (in output order) and per-output no-fire flags."""

    outputs: list[float]
    no_fire: list[bool]

    @property
    def any_no_fire(self) -> bool:
        return any(self.no_fire)


@dataclass
class _Output:
    name: str
    method: str
    x: FloatArray
    xl: list[float]
    default: float
    term_names: list[str]
    M: FloatArray  # (T, N) sampled MFs of the terms rules name, in the variable's term order
    rows: list[FloatArray] = field(default_factory=list)  # the rows of M, contiguous
    tmp: FloatArray = field(default_factory=lambda: np.zeros(0))  # scratch, one row
    # inclusion-exclusion tables (empty when more than two terms overlap somewhere)
    single: list[_Table] = field(default_factory=list)
    pairs: list[tuple[int, int, _Table]] = field(default_factory=list)
    ml: list[list[float]] = field(default_factory=list)
    sl: list[list[float]] = field(default_factory=list)
    peak: list[int] = field(default_factory=list)  # -1: not unimodal
    rise: list[list[float]] = field(default_factory=list)
    fall_neg: list[list[float]] = field(default_factory=list)
    W: FloatArray = field(default_factory=lambda: np.zeros((2, 0)))


_Table = tuple[list[float], list[float], list[float], list[float], list[float]]


def _h_table(P: FloatArray, W: FloatArray) -> _Table:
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


def _is_increasing(x: FloatArray) -> bool:
    return bool(x.size >= 2 and np.all(np.diff(x) > 0))


def _unimodal_peak(m: FloatArray) -> int:
    """First argmax if ``m`` is non-decreasing up to it and non-increasing after, else -1."""
    p = int(np.argmax(m))
    if np.all(np.diff(m[: p + 1]) >= 0) and np.all(np.diff(m[p:]) <= 0):
        return p
    return -1


def _grid_weights(x: FloatArray) -> FloatArray:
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


def _poly_sums(u: Sequence[float], w: Sequence[float]) -> tuple[float, float]:
    """Exact area and first moment of the polyline through (u_k, w_k)."""
    area = 0.0
    mom = 0.0
    for k in range(len(u) - 1):
        x1, x2, y1, y2 = u[k], u[k + 1], w[k], w[k + 1]
        dx = x2 - x1
        area += 0.5 * dx * (y1 + y2)
        mom += dx * (y1 * (2.0 * x1 + x2) + y2 * (x1 + 2.0 * x2)) / 6.0
    return area, mom


_AND = {
    "fmin": "min",
    "minimum": "min",
    "min": "min",
    "multiply": "prod",
    "accumulation_mult": "prod",
    "mult": "prod",
    "prod": "prod",
}
_OR = {"fmax": "max", "maximum": "max", "max": "max", "accumulation_max": "max", "probor": "probor"}


def _func_kind(f: Callable[..., Any], table: dict[str, str]) -> str | None:
    if f is probor:
        return "probor"
    name = getattr(f, "__name__", "")
    mod = getattr(f, "__module__", "") or ""
    if name in table and (
        mod.startswith(("numpy", "skfuzzy", "builtins", __name__)) or isinstance(f, np.ufunc)
    ):
        return table[name]
    return None


class FuzzyEngine:
    """A compiled Mamdani system. Build with :func:`compile_control_system`."""

    def __init__(self) -> None:
        self.input_names: list[str] = []
        self.output_names: list[str] = []
        self.input_ranges: list[tuple[float, float]] = []
        self._outputs: list[_Output] = []
        self._cuts: Callable[..., tuple[float, ...]] = lambda *a: ()
        self._cut_slices: list[tuple[int, int]] = []
        self.source = ""
        self._single_centroid = False
        #: "numba" (compiled kernel, :mod:`._kernels`) or "python" (generated Python + numpy)
        self.backend = "python"
        #: why the backend is "python" ("" when numba is used)
        self.backend_reason = ""
        #: seconds this compilation spent getting the numba kernel ready (compile or cache
        #: load, and the first call); 0 when the process had it already
        self.kernel_seconds = 0.0
        self._fast: Callable[[Sequence[float]], Evaluation] | None = None
        self._B: FloatArray = np.zeros(0)

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, values: Sequence[float]) -> Evaluation:
        """Evaluate one input vector (in :attr:`input_names` order). Values must be finite."""
        fast = self._fast
        if fast is not None:
            return fast(values)
        return self._evaluate_python(values)

    def _evaluate_python(self, values: Sequence[float]) -> Evaluation:
        if len(values) != len(self.input_names):
            raise ValueError(f"expected {len(self.input_names)} inputs {self.input_names}, got {len(values)}")
        if not math.isfinite(math.fsum(values)):
            for name, v in zip(self.input_names, values, strict=True):
                if not math.isfinite(v):
                    raise ValueError(f"input {name} = {v} is not finite")
        cuts = self._cuts(*values)
        if self._single_centroid:
            v, nf = self._centroid_fast(self._outputs[0], cuts)
            return Evaluation([v], [nf])
        outs: list[float] = []
        flags: list[bool] = []
        for o, (a, b) in zip(self._outputs, self._cut_slices, strict=True):
            c = cuts[a:b]
            if o.method == "centroid":
                v, nf = self._centroid_fast(o, c)
            else:
                v, nf = self._defuzz_exact(o, c)
            outs.append(v)
            flags.append(nf)
        return Evaluation(outs, flags)

    def _bad_length(self, values: Sequence[float]) -> None:
        raise ValueError(f"expected {len(self.input_names)} inputs {self.input_names}, got {len(values)}")

    def _finish_numba(self, values: Sequence[float]) -> Evaluation:
        """The kernel returned NaN: a non-finite input, no rule fired, or several outputs."""
        from . import _kernels as K

        B = self._B
        if B[K.H_STATUS] == 1.0:
            i = int(B[K.H_BAD])
            raise ValueError(f"input {self.input_names[i]} = {values[i]} is not finite")
        outv = int(B[K.H_OUTV])
        flag = int(B[K.H_FLAG])
        cuts = int(B[K.H_CUTS])
        outs: list[float] = []
        flags: list[bool] = []
        for k, (o, (a, b)) in enumerate(zip(self._outputs, self._cut_slices, strict=True)):
            f = float(B[flag + k])
            if f == 2.0:
                v, nf = self._defuzz_exact(o, B[cuts + a : cuts + b].tolist())
            else:
                v, nf = float(B[outv + k]), f == 1.0
            outs.append(v)
            flags.append(nf)
        return Evaluation(outs, flags)

    def __call__(self, *values: float) -> float:
        """First output for one input vector (no-fire gives the documented default)."""
        return self.evaluate(values).outputs[0]

    def evaluate_many(self, X: npt.ArrayLike) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
        """Rows of inputs -> (outputs (n, n_out), no_fire (n, n_out))."""
        A = np.asarray(X, dtype=np.float64)
        if A.ndim != 2 or A.shape[1] != len(self.input_names):
            raise ValueError(f"expected an (n, {len(self.input_names)}) array, got shape {A.shape}")
        Y = np.empty((A.shape[0], len(self.output_names)))
        F = np.zeros((A.shape[0], len(self.output_names)), dtype=bool)
        for i, row in enumerate(A.tolist()):
            r = self.evaluate(row)
            Y[i] = r.outputs
            F[i] = r.no_fire
        return Y, F

    def cuts(self, values: Sequence[float]) -> list[list[float]]:
        """Per output, the cut (accumulated activation) of each rule-named term."""
        c = self._cuts(*values)
        return [list(c[a:b]) for a, b in self._cut_slices]

    # ------------------------------------------------------------------ defuzzification
    def _centroid_fast(self, o: _Output, c: Sequence[float]) -> tuple[float, bool]:
        fired = [t for t in range(len(c)) if c[t] > 0.0]
        if not fired:
            return o.default, True
        ml = o.ml
        if o.single:
            # inclusion-exclusion: max(z_t, z_s) = z_t + z_s - min(z_t, z_s) wherever at most
            # two terms overlap; each sum is a precomputed piecewise-linear function of a cut
            sa = 0.0
            sm = 0.0
            for t in fired:
                ct = c[t]
                ps, cpa, cpm, swa, swm = o.single[t]
                k = bisect.bisect_right(ps, ct)
                sa += cpa[k] + ct * swa[k]
                sm += cpm[k] + ct * swm[k]
            if len(fired) > 1:
                for t, s_, tab in o.pairs:
                    ct = c[t]
                    cs = c[s_]
                    if ct > 0.0 and cs > 0.0:
                        if cs < ct:
                            ct = cs
                        ps, cpa, cpm, swa, swm = tab
                        k = bisect.bisect_right(ps, ct)
                        sa -= cpa[k] + ct * swa[k]
                        sm -= cpm[k] + ct * swm[k]
            if sa <= 0.0 and not any(max(ml[t]) > 0.0 for t in fired):
                return o.default, True
        else:
            rows = o.rows
            t0 = fired[0]
            y = np.minimum(rows[t0], c[t0])
            if len(fired) > 1:
                tmp = o.tmp
                for t in fired[1:]:
                    np.minimum(rows[t], c[t], out=tmp)
                    np.maximum(y, tmp, out=y)
            sa, sm = (o.W @ y).tolist()
            if sa == 0.0 and not np.any(y):
                return o.default, True
        # inserted cut-crossing points: (segment, point)
        xl = o.xl
        n = len(xl)
        kinks: list[tuple[int, float]] = []
        for t in fired:
            ct = c[t]
            m = ml[t]
            p = o.peak[t]
            if p >= 0:
                lo = bisect.bisect_left(o.rise[t], ct)
                if lo > p:
                    continue  # cut above the sampled maximum: no crossing
                hi = p + bisect.bisect_right(o.fall_neg[t], -ct) - 1
                if lo > 0:
                    i = lo - 1
                    q = xl[i] + (ct - m[i]) * (xl[i + 1] - xl[i]) / (m[i + 1] - m[i])
                    if xl[i] < q < xl[i + 1]:
                        kinks.append((i, q))
                if hi < n - 1:
                    i = hi
                    q = xl[i] + (ct - m[i]) * (xl[i + 1] - xl[i]) / (m[i + 1] - m[i])
                    if xl[i] < q < xl[i + 1]:
                        kinks.append((i, q))
            else:
                for i in np.nonzero(np.diff(o.M[t] >= ct))[0].tolist():
                    q = xl[i] + (ct - m[i]) * (xl[i + 1] - xl[i]) / (m[i + 1] - m[i])
                    if xl[i] < q < xl[i + 1]:
                        kinks.append((i, q))
        if kinks:
            sl = o.sl
            if len(kinks) > 1:
                kinks.sort()
            segs = [k_[0] for k_ in kinks]
            shared = len(set(segs)) != len(segs)
            j = 0
            while j < len(kinks):
                i = kinks[j][0]
                qs = [kinks[j][1]]
                j += 1
                while shared and j < len(kinks) and kinks[j][0] == i:
                    qs.append(kinks[j][1])
                    j += 1
                x1 = xl[i]
                x2 = xl[i + 1]
                y1 = 0.0
                y2 = 0.0
                for s_ in fired:
                    cs = c[s_]
                    v = ml[s_][i]
                    v = cs if cs < v else v
                    if v > y1:
                        y1 = v
                    v = ml[s_][i + 1]
                    v = cs if cs < v else v
                    if v > y2:
                        y2 = v
                wq = []
                for q in qs:
                    d = q - x1
                    best = 0.0
                    for s_ in fired:
                        v = sl[s_][i] * d + ml[s_][i]
                        cs = c[s_]
                        if cs < v:
                            v = cs
                        if v > best:
                            best = v
                    wq.append(best)
                if len(qs) == 1:
                    # refined minus coarse polyline: one triangle (x1,y1), (q,yq), (x2,y2)
                    q = qs[0]
                    da = 0.5 * (x2 - x1) * (wq[0] - (y1 + (y2 - y1) * (q - x1) / (x2 - x1)))
                    sa += da
                    sm += da * (x1 + q + x2) / 3.0
                else:
                    ra, rm = _poly_sums([x1, *qs, x2], [y1, *wq, y2])
                    ca, cm = _poly_sums((x1, x2), (y1, y2))
                    sa += ra - ca
                    sm += rm - cm
        return sm / max(sa, _EPS), False

    def _aggregate_exact(self, o: _Output, c: Sequence[float]) -> tuple[FloatArray, FloatArray]:
        """scikit-fuzzy's find_memberships(): upsampled universe and aggregate, bit-exact."""
        new_values: list[float] = []
        for t in range(len(c)):
            ct = float(c[t])
            m = o.M[t]
            d = np.diff(m > ct) if ct == 0.0 else np.diff(m >= ct)
            idx = np.where(d)[0]
            pts = o.x[idx] + (ct - m[idx]) * (o.x[idx + 1] - o.x[idx]) / (m[idx + 1] - m[idx])
            new_values.extend(pts.tolist())
        u = np.union1d(o.x, new_values)
        agg = np.zeros_like(u)
        for t in range(len(c)):
            np.maximum(agg, np.minimum(c[t], np.interp(u, o.x, o.M[t], left=0.0, right=0.0)), out=agg)
        return u, agg

    def _defuzz_exact(self, o: _Output, c: Sequence[float]) -> tuple[float, bool]:
        if len(c) == 0:
            return o.default, True
        u, agg = self._aggregate_exact(o, c)
        empty = bool(agg.sum() == 0)
        if o.method in ("mom", "som", "lom"):
            sel = u[agg == agg.max()]
            v = float(np.mean(sel) if o.method == "mom" else (sel.min() if o.method == "som" else sel.max()))
            return v, empty
        if empty:
            return o.default, True
        if o.method == "centroid":
            sa, sm = _poly_sums(u.tolist(), agg.tolist())
            return sm / max(sa, _EPS), False
        return _bisector_skfuzzy(u, agg), False


def _bisector_skfuzzy(x: FloatArray, y: FloatArray) -> float:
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


# ---------------------------------------------------------------------- compilation
BACKENDS = ("auto", "numba", "python")


class _NoKernel(Exception):
    """The rule base uses something the numba kernel does not implement (a custom function)."""


def compile_control_system(
    ctrl: Any,
    input_order: Sequence[str] | None = None,
    defaults: dict[str, float] | None = None,
    backend: str | None = None,
) -> FuzzyEngine:
    """Compile a ``skfuzzy.control.ControlSystem`` into a :class:`FuzzyEngine`.

    ``input_order`` fixes the order of :meth:`FuzzyEngine.evaluate`'s arguments (default:
    antecedent labels sorted). ``defaults`` overrides the no-fire value of an output (default:
    the midpoint of its universe). ``backend``: ``auto`` (numba when it imports and the rule
    base uses only built-in and/or/accumulation functions, else python), ``numba`` (fail
    with :class:`EngineError` if it cannot be used) or ``python``; default: the environment
    variable ``MTS_FUZZY_BACKEND``, else ``auto``. :attr:`FuzzyEngine.backend` tells which
    one runs and :attr:`FuzzyEngine.backend_reason` why python was chosen.
    """
    if backend is None:
        backend = os.environ.get("MTS_FUZZY_BACKEND", "") or "auto"
    if backend not in BACKENDS:
        raise EngineError(f"backend {backend!r} must be one of {', '.join(BACKENDS)}")
    from skfuzzy.control import Antecedent, Consequent
    from skfuzzy.control.term import Term, TermAggregate

    rules = list(ctrl.rules)
    if not rules:
        raise EngineError("the control system has no rules")
    antecedents = {a.label: a for a in ctrl.antecedents}
    consequents = list(ctrl.consequents)
    names = list(input_order) if input_order is not None else sorted(antecedents)
    if sorted(names) != sorted(antecedents):
        raise EngineError(f"input_order {names} does not match the antecedents {sorted(antecedents)}")
    eng = FuzzyEngine()
    eng.input_names = names
    eng.output_names = [c.label for c in consequents]
    consts: dict[str, Any] = {"_bisect_right": bisect.bisect_right}
    src: list[str] = [f"def _cuts({', '.join(f'v{i}' for i in range(len(names)))}):"]
    mu_name: dict[int, str] = {}  # id(term) -> local variable
    mu_index: dict[int, int] = {}  # id(term) -> index in the kernel's membership values
    kin: list[tuple[FloatArray, list[FloatArray]]] = []  # kernel: universe, sampled MFs
    for i, name in enumerate(names):
        var = antecedents[name]
        x = np.asarray(var.universe, dtype=np.float64).ravel()
        if not _is_increasing(x):
            raise EngineError(f"antecedent {name}: universe must be strictly increasing with >= 2 points")
        lo, hi = float(x.min()), float(x.max())
        eng.input_ranges.append((lo, hi))
        consts[f"X{i}"] = x.tolist()
        n = len(x)
        src.append(f"    if v{i} < {lo!r}: v{i} = {lo!r}")
        src.append(f"    elif v{i} > {hi!r}: v{i} = {hi!r}")
        src.append(f"    j = _bisect_right(X{i}, v{i}) - 1")
        terms = list(var.terms.values())
        last: list[str] = []
        mid: list[str] = []
        kin.append((x, []))
        for k, term in enumerate(terms):
            m = np.asarray(term.mf, dtype=np.float64).ravel()
            if m.size != n:
                raise EngineError(f"antecedent {name}[{term.label}]: MF has {m.size} samples, universe {n}")
            s = (np.diff(m) / np.diff(x)).tolist() + [0.0]
            consts[f"M{i}_{k}"] = m.tolist()
            consts[f"S{i}_{k}"] = s
            mv = f"m{i}_{k}"
            mu_name[id(term)] = mv
            mu_index[id(term)] = len(mu_index)
            kin[-1][1].append(m)
            last.append(f"{mv} = {float(m[-1])!r}")
            mid.append(f"{mv} = S{i}_{k}[j] * d + M{i}_{k}[j]")
        src.append(f"    if j >= {n - 1}:")
        src += [f"        {s_}" for s_ in last]
        src.append("    else:")
        src.append(f"        d = v{i} - X{i}[j]")
        src += [f"        {s_}" for s_ in mid]

    generic: list[Callable[..., Any]] = []

    def fn(kind: str | None, f: Callable[..., Any], a: str, b: str) -> str:
        if kind == "min":
            return (
                f"({a} if {a} < {b} else {b})" if a.isidentifier() and b.isidentifier() else f"min({a}, {b})"
            )
        if kind == "prod":
            return f"({a} * {b})"
        if kind == "max":
            return (
                f"({a} if {a} > {b} else {b})" if a.isidentifier() and b.isidentifier() else f"max({a}, {b})"
            )
        if kind == "probor":
            return f"({a} + {b} - {a} * {b})"
        generic.append(f)
        return f"float(_G{len(generic) - 1}({a}, {b}))"

    def expr(node: Any, and_f: Callable[..., Any], or_f: Callable[..., Any], rlabel: str) -> str:
        if isinstance(node, Term):
            if not isinstance(node.parent, Antecedent):
                raise EngineError(
                    f"rule {rlabel}: {node.full_label} is not an antecedent term "
                    "(intermediate variables are not supported)"
                )
            return mu_name[id(node)]
        if isinstance(node, TermAggregate):
            if node.kind == "not":
                return f"(1.0 - {expr(node.term1, and_f, or_f, rlabel)})"
            a = expr(node.term1, and_f, or_f, rlabel)
            b = expr(node.term2, and_f, or_f, rlabel)
            if node.kind == "and":
                return fn(_func_kind(and_f, _AND), and_f, a, b)
            return fn(_func_kind(or_f, _OR), or_f, a, b)
        raise EngineError(f"rule {rlabel}: unsupported antecedent {node!r}")

    from . import _kernels as K

    op_of = {"min": K.AND_MIN, "prod": K.AND_PROD, "max": K.OR_MAX, "probor": K.OR_PROBOR}

    def post(node: Any, and_f: Callable[..., Any], or_f: Callable[..., Any], rlabel: str) -> list[float]:
        """The antecedent as postfix kernel ops (flattened code, a, b, c)."""
        if isinstance(node, Term):
            return [K.PUSH, mu_index[id(node)], 0.0, 0.0]
        if node.kind == "not":
            return [*post(node.term1, and_f, or_f, rlabel), K.NOT, 0.0, 0.0, 0.0]
        f = and_f if node.kind == "and" else or_f
        kind = _func_kind(f, _AND if node.kind == "and" else _OR)
        if kind is None:
            raise _NoKernel(
                f"rule {rlabel} uses a custom {node.kind} function {getattr(f, '__qualname__', repr(f))}"
            )
        a = post(node.term1, and_f, or_f, rlabel)
        b = post(node.term2, and_f, or_f, rlabel)
        return [*a, *b, float(op_of[kind]), 0.0, 0.0, 0.0]

    prog: list[float] = []  # flat ops; CONS ops hold id(term) until the cut layout is known
    cons_at: list[tuple[int, int]] = []  # (position in prog, id(term))
    no_kernel = ""

    # cuts: one local per rule-named consequent term
    cut_var: dict[int, str] = {}

    for r_i, rule in enumerate(rules):
        label = str(rule.label)
        src.append(f"    r{r_i} = {expr(rule.antecedent, rule.and_func, rule.or_func, label)}")
        if not no_kernel:
            try:
                prog += post(rule.antecedent, rule.and_func, rule.or_func, f"{r_i + 1} ({label})")
                prog += [K.RULE, 0.0, 0.0, 0.0]
            except _NoKernel as why:
                no_kernel = str(why)
        for wt in rule.consequent:
            term = wt.term
            if not isinstance(term.parent, Consequent):
                raise EngineError(f"rule {label}: consequent {term.full_label} is not a Consequent term")
            act = f"r{r_i} * {float(wt.weight)!r}"
            acc = K.ACC_SET
            if id(term) not in cut_var:
                cv = f"c{len(cut_var)}"
                cut_var[id(term)] = cv
                src.append(f"    {cv} = {act}")
            else:
                cv = cut_var[id(term)]
                accu = term.parent.accumulation_method
                kind = _func_kind(accu, _OR)
                src.append(f"    a_ = {act}")
                src.append(f"    {cv} = {fn(kind, accu, 'a_', cv)}")
                if kind == "max":
                    acc = K.ACC_MAX
                elif kind == "probor":
                    acc = K.ACC_PROBOR
                elif not no_kernel:
                    no_kernel = (
                        f"consequent {term.parent.label} uses a custom accumulation "
                        f"{getattr(accu, '__qualname__', repr(accu))}"
                    )
            cons_at.append((len(prog), id(term)))
            prog += [K.CONS, 0.0, float(wt.weight), float(acc)]
    ret: list[str] = []
    start = 0
    kout: list[tuple[int, FloatArray, FloatArray, FloatArray, float]] = []
    cut_index: dict[int, int] = {}
    for cons in consequents:
        x = np.asarray(cons.universe, dtype=np.float64).ravel()
        if not _is_increasing(x):
            raise EngineError(
                f"consequent {cons.label}: universe must be strictly increasing with >= 2 points"
            )
        method = str(cons.defuzzify_method).lower()
        if method not in DEFUZZ_METHODS:
            raise EngineError(
                f"consequent {cons.label}: defuzzify method {method!r} not one of {DEFUZZ_METHODS}"
            )
        used = [t for t in cons.terms.values() if id(t) in cut_var]
        M = np.array([np.asarray(t.mf, dtype=np.float64).ravel() for t in used]).reshape(len(used), x.size)
        default = (defaults or {}).get(cons.label, 0.5 * (float(x.min()) + float(x.max())))
        o = _Output(cons.label, method, x, x.tolist(), float(default), [t.label for t in used], M)
        o.rows = [np.ascontiguousarray(r) for r in M]
        o.tmp = np.zeros(x.size)
        for row in M:
            o.ml.append(row.tolist())
            o.sl.append((np.diff(row) / np.diff(x)).tolist() + [0.0])
            p = _unimodal_peak(row)
            o.peak.append(p)
            o.rise.append(row[: p + 1].tolist() if p >= 0 else [])
            o.fall_neg.append((-row[p:]).tolist() if p >= 0 else [])
        o.W = _grid_weights(x)
        if len(used) and int((M > 0).sum(axis=0).max()) <= 2:
            o.single = [_h_table(row, o.W) for row in M]
            for t in range(len(used)):
                for u_ in range(t + 1, len(used)):
                    P = np.minimum(M[t], M[u_])
                    if np.any(P > 0):
                        o.pairs.append((t, u_, _h_table(P, o.W)))
        eng._outputs.append(o)
        method_code = K.METHOD_CENTROID if method == "centroid" else K.METHOD_PYTHON
        kout.append((method_code, x, M, o.W, o.default))
        for k_, t in enumerate(used):
            cut_index[id(t)] = start + k_
        ret += [cut_var[id(t)] for t in used]
        eng._cut_slices.append((start, start + len(used)))
        start += len(used)
    src.append(f"    return ({', '.join(ret)}{',' if len(ret) == 1 else ''})")
    for g_i, g in enumerate(generic):
        consts[f"_G{g_i}"] = g
    code = "\n".join(src)
    ns: dict[str, Any] = dict(consts)
    exec(compile(code, "<mts_core.fuzzy compiled rule base>", "exec"), ns)  # noqa: S102 - generated from the rule base
    eng._cuts = ns["_cuts"]
    eng._single_centroid = len(eng._outputs) == 1 and eng._outputs[0].method == "centroid"
    eng.source = code
    if backend == "python":
        eng.backend_reason = "backend 'python' requested"
        return eng
    if K.numba is None:
        no_kernel = f"numba is not available ({K.NUMBA_ERROR})"
    if not no_kernel:
        for pos, tid in cons_at:
            prog[pos + 1] = float(cut_index[tid])
        try:
            _attach_kernel(eng, K.pack(kin, _as_ops(prog), len(mu_index), _stack_depth(prog), kout))
        except Exception as err:  # numba failed to compile/load: keep the Python path
            no_kernel = f"numba kernel failed: {type(err).__name__}: {err}"
            eng._fast = None
    if no_kernel:
        if backend == "numba":
            raise EngineError(f"backend 'numba' unavailable: {no_kernel}")
        eng.backend_reason = no_kernel
        return eng
    eng.backend = "numba"
    return eng


def _as_ops(flat: list[float]) -> list[tuple[int, float, float, float]]:
    return [(int(flat[i]), flat[i + 1], flat[i + 2], flat[i + 3]) for i in range(0, len(flat), 4)]


def _stack_depth(flat: list[float]) -> int:
    from . import _kernels as K

    depth = 0
    worst = 0
    for i in range(0, len(flat), 4):
        code = int(flat[i])
        if code == K.PUSH:
            depth += 1
        elif code in (K.AND_MIN, K.AND_PROD, K.OR_MAX, K.OR_PROBOR, K.RULE):
            depth -= 1
        worst = max(worst, depth)
    return worst


def _attach_kernel(eng: FuzzyEngine, B: FloatArray) -> None:
    """Generate the Python wrapper around the kernel for this arity, then call it once."""
    from . import _kernels as K

    n = len(eng.input_names)
    t0 = time.perf_counter()
    args = ", ".join(f"values[{i}]" for i in range(n))
    ns: dict[str, Any] = {"_B": B, "_E": Evaluation, "_bad": eng._bad_length, "_slow": eng._finish_numba}
    lines = ["def _fast(values):", f"    if len(values) != {n}:", "        _bad(values)"]
    if n <= K.MAX_ARITY:
        ns["_k"] = K.kernel(n)
        lines.append(f"    y = _k(_B, {args})")
    else:
        ns["_k"] = K.kernel_buffer()
        off = int(B[K.H_IN])
        lines += [f"    _B[{off + i}] = values[{i}]" for i in range(n)]
        lines.append("    y = _k(_B)")
    lines += ["    if y == y:", "        return _E([y], [False])", "    return _slow(values)"]
    exec(compile("\n".join(lines), "<mts_core.fuzzy numba wrapper>", "exec"), ns)  # noqa: S102
    eng._B = B
    eng._fast = ns["_fast"]
    eng._fast([0.5 * (lo + hi) for lo, hi in eng.input_ranges])  # compile/cache load happen here
    eng.kernel_seconds = time.perf_counter() - t0
