"""MATLAB ``evalfis`` semantics for a Mamdani system (Fuzzy Logic Toolbox).

What differs from scikit-fuzzy's ``compute()``:

* inputs are *not* clipped to their ranges (MATLAB warns; the MFs are evaluated as is);
* input MFs are evaluated analytically at the crisp value (not interpolated from samples);
* each rule's implication (min or prod) is applied to its consequent MF sampled at
  ``NumSamplePoints`` (default 101) points ``linspace(lo, hi, n)`` of the output range, the
  rule outputs are aggregated (max, sum or probor) and the aggregate is defuzzified on those
  samples: centroid ``sum(x*mu)/sum(mu)``; bisector the first sample where the running sum
  reaches half the total; mom the mean of the maximising samples; som/lom the maximising
  sample of smallest/largest absolute value (as MATLAB's ``defuzz``);
* a rule weight multiplies its firing strength; a negative antecedent index is NOT
  (``1 - mu``), a negative consequent index uses ``1 - mf``;
* when the aggregate has zero area ("no rule fired") the output is the midpoint of the
  output range (documented MATLAB behaviour), and the no-fire flag is set.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .engine import Evaluation
from .membership import eval_matlab, sample_matlab, skfuzzy_to_matlab
from .model import FuzzyModel


class MatlabEngine:
    """Evaluates a :class:`FuzzyModel` as ``evalfis`` would (normalised units)."""

    def __init__(self, model: FuzzyModel, num_points: int = 101) -> None:
        if num_points < 2:
            raise ValueError(f"NumSamplePoints must be > 1, got {num_points}")
        self.model = model
        self.num_points = int(num_points)
        self.input_names = model.input_names
        self.output_names = model.output_names
        self._in = [[(t.kind, skfuzzy_to_matlab(t.kind, t.params)) for t in v.terms] for v in model.inputs]
        self._x = [np.linspace(v.lo, v.hi, self.num_points) for v in model.outputs]
        self._mf = [
            np.array([sample_matlab(t.kind, skfuzzy_to_matlab(t.kind, t.params), x) for t in v.terms])
            for v, x in zip(model.outputs, self._x, strict=True)
        ]

    def _node(self, node: Any, mu: list[list[float]]) -> float:
        k = node[0]
        if k == "term":
            return mu[node[1]][node[2]]
        if k == "not":
            return 1.0 - self._node(node[1], mu)
        a = self._node(node[1], mu)
        b = self._node(node[2], mu)
        if k == "and":
            return min(a, b) if self.model.and_method == "min" else a * b
        return max(a, b) if self.model.or_method == "max" else a + b - a * b

    def evaluate(self, values: Sequence[float]) -> Evaluation:
        m = self.model
        if len(values) != len(self.input_names):
            raise ValueError(f"expected {len(self.input_names)} inputs {self.input_names}, got {len(values)}")
        for name, v in zip(self.input_names, values, strict=True):
            if not math.isfinite(v):  # NaN compares false everywhere: it would read as a membership
                raise ValueError(f"input {name} = {v} is not finite")
        mu = [
            [eval_matlab(kind, p, float(v)) for kind, p in terms]
            for terms, v in zip(self._in, values, strict=True)
        ]
        agg = [np.zeros(self.num_points) for _ in m.outputs]
        for r in m.rules:
            w = r.weight * self._node(r.antecedent, mu)
            for q in r.consequents:
                mf = self._mf[q.output][q.term]
                if q.negated:
                    mf = 1.0 - mf
                out = np.minimum(w, mf) if m.imp_method == "min" else w * mf
                a = agg[q.output]
                if m.agg_method == "max":
                    np.maximum(a, out, out=a)
                elif m.agg_method == "sum":
                    a += out
                else:
                    agg[q.output] = a + out - a * out
        outs: list[float] = []
        flags: list[bool] = []
        for var, x, a in zip(m.outputs, self._x, agg, strict=True):
            total = float(a.sum())
            if total == 0.0:
                outs.append(0.5 * (var.lo + var.hi) if var.no_fire is None else var.no_fire)
                flags.append(True)
                continue
            meth = var.defuzzify
            if meth == "centroid":
                y = float((x * a).sum() / total)
            elif meth == "bisector":
                k = int(np.nonzero(np.cumsum(a) >= total / 2.0)[0][0])
                y = float(x[k])
            else:
                sel = x[a == a.max()]
                if meth == "mom":
                    y = float(sel.mean())
                elif meth == "som":
                    y = float(sel[np.argmin(np.abs(sel))])
                else:
                    y = float(sel[np.argmax(np.abs(sel))])
            outs.append(y)
            flags.append(False)
        return Evaluation(outs, flags)
