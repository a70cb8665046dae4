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
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from .defuzz import DEFUZZ_METHODS, EPS, FloatArray, Table, bisector_skfuzzy, poly_sums

__all__ = ["DEFUZZ_METHODS", "EngineError", "Evaluation", "FuzzyEngine", "probor"]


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
    single: list[Table] = field(default_factory=list)
    pairs: list[tuple[int, int, Table]] = field(default_factory=list)
    ml: list[list[float]] = field(default_factory=list)
    sl: list[list[float]] = field(default_factory=list)
    peak: list[int] = field(default_factory=list)  # -1: not unimodal
    rise: list[list[float]] = field(default_factory=list)
    fall_neg: list[list[float]] = field(default_factory=list)
    W: FloatArray = field(default_factory=lambda: np.zeros((2, 0)))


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
        #: the arity kernel ``k(B, x0, .., x{n-1}) -> float`` behind ``_fast`` (None: none, or
        #: the buffer kernel of more inputs)
        self._kernel: Callable[..., float] | None = None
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
                    ra, rm = poly_sums([x1, *qs, x2], [y1, *wq, y2])
                    ca, cm = poly_sums((x1, x2), (y1, y2))
                    sa += ra - ca
                    sm += rm - cm
        return sm / max(sa, EPS), False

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
            sa, sm = poly_sums(u.tolist(), agg.tolist())
            return sm / max(sa, EPS), False
        return bisector_skfuzzy(u, agg), False
