"""Evaluators of a :class:`~mts_core.fuzzy.model.FuzzyModel` in physical units.

:func:`evaluator` builds the engine the semantics name -- ``skfuzzy`` (the compiled
scikit-fuzzy-exact engine, :mod:`.engine`) or ``matlab`` (an ``evalfis`` evaluator,
:mod:`.matlab`) -- and wraps it with the model's scaling gains (:class:`ScaledEvaluator`).
The model itself knows no engine, so model, engines and this module import one way.
"""

from __future__ import annotations

import math
import os
import threading
from collections import OrderedDict
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from .model import FloatArray, FuzzyModel, ModelError


def evaluator(model: FuzzyModel, semantics: str = "skfuzzy", points: int | None = None) -> ScaledEvaluator:
    """An evaluator of ``model`` in physical units: ``semantics`` is ``skfuzzy`` or ``matlab``.

    For ``matlab``, ``points`` is evalfis' NumSamplePoints (default 101).
    """
    model.validate()
    if semantics == "skfuzzy":
        from .compile import compile_system, system_of_model

        defaults = {}
        for v in model.outputs:
            if v.no_fire is not None:
                defaults[v.name] = v.no_fire
        # what compile_control_system(model.control_system(points)) builds, without the
        # scikit-fuzzy ControlSystem (its import alone is 0.6 s of a node's start)
        eng = compile_system(system_of_model(model, points), defaults)
        return ScaledEvaluator(model, eng.evaluate, eng)
    if semantics == "matlab":
        from .matlab import MatlabEngine

        m = MatlabEngine(model, points if points is not None else 101)
        return ScaledEvaluator(model, m.evaluate, m)
    raise ModelError(f"semantics {semantics!r} must be skfuzzy or matlab")


_SHARED = threading.local()  # per thread: an engine's buffers are its scratch space
SHARED_MAX = 16  # engines kept per thread (a tuning run compiles one per candidate)


def shared_evaluator(
    model: FuzzyModel, semantics: str = "skfuzzy", points: int | None = None
) -> ScaledEvaluator:
    """:func:`evaluator`, compiled once per process and thread for models of equal content
    (the key is the model's full repr, with ``semantics``, ``points`` and the backend the
    environment asks for), the ``SHARED_MAX`` most recent kept. An evaluator is stateless
    between calls, so controllers built one after another (a batch's runs: 42 ms each for
    fuzzy4) share one; two threads never share one, as an engine writes its buffers."""
    key = (repr(model), semantics, points, os.environ.get("MTS_FUZZY_BACKEND", ""))
    cache: OrderedDict[tuple[Any, ...], ScaledEvaluator] | None = getattr(_SHARED, "engines", None)
    if cache is None:
        cache = _SHARED.engines = OrderedDict()
    ev = cache.get(key)
    if ev is None:
        ev = cache[key] = evaluator(model, semantics, points)
        while len(cache) > SHARED_MAX:
            cache.popitem(last=False)
    else:
        cache.move_to_end(key)
    return ev


_BIG = 1e300  # a scaled input beyond the float range is held here (same memberships as inf)


class ScaledEvaluator:
    """Applies the model's scaling gains around an engine (physical units in and out)."""

    def __init__(self, model: FuzzyModel, fn: Any, engine: Any) -> None:
        self.model = model
        self.engine = engine
        self._fn = fn
        self.input_names = model.input_names
        self.output_names = model.output_names
        self._gin = [v.gain for v in model.inputs]
        self._gout = [v.gain for v in model.outputs]
        self._unity = all(g == 1.0 for g in self._gin + self._gout)
        fast = _straight_line(self)
        if fast is not None:
            self.evaluate = fast  # type: ignore[method-assign]

    def evaluate(self, values: Sequence[float]) -> tuple[list[float], list[bool]]:
        """Physical inputs -> (physical outputs, no-fire flags). (An engine with one centroid
        output on its numba arity kernel gets the same steps as generated straight-line code,
        :func:`_straight_line`.)"""
        if self._unity:
            r = self._fn(values)
            return r.outputs, r.no_fire
        scaled = []
        for name, g, v in zip(self.input_names, self._gin, values, strict=True):
            if not math.isfinite(v):
                raise ValueError(f"input {name} = {v} is not finite")
            s = g * v
            # a huge finite input times its gain must not become inf: every MF is flat that far out
            scaled.append(s if math.isfinite(s) else math.copysign(_BIG, s))
        r = self._fn(scaled)
        return [g * v for g, v in zip(self._gout, r.outputs, strict=True)], r.no_fire

    def _evaluate_generic(self, values: Sequence[float]) -> tuple[list[float], list[bool]]:
        return ScaledEvaluator.evaluate(self, values)

    def evaluate_many(self, X: npt.ArrayLike) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
        A = np.asarray(X, dtype=np.float64)
        if A.ndim != 2 or A.shape[1] != len(self.input_names):
            raise ValueError(
                f"expected an (n, {len(self.input_names)}) array of {self.input_names}, got {A.shape}"
            )
        Y = np.empty((A.shape[0], len(self.output_names)))
        F = np.zeros(Y.shape, dtype=bool)
        for i, row in enumerate(A.tolist()):
            y, f = self.evaluate(row)
            Y[i] = y
            F[i] = f
        return Y, F


def _straight_line(ev: ScaledEvaluator) -> Any:
    """``evaluate`` for the common case, one centroid output on the numba arity kernel, as
    straight-line code generated for the model's arity and gains: the generic steps (each
    input checked finite and scaled, a scaled overflow held at +-1e300, the kernel, the
    engine's own finish when it answers NaN, the output scaled) without the loops, lists and
    the engine's wrapper between them (fuzzy4 2.9 -> 1.85 us a call: a batch run makes
    2000). None when the engine is not that case (the MATLAB evaluator, the python backend,
    more inputs than the arity kernels take, several outputs)."""
    from .engine import FuzzyEngine

    eng = ev.engine
    if (
        not isinstance(eng, FuzzyEngine)
        or eng._kernel is None
        or eng._fast is None
        or len(ev.output_names) != 1
    ):
        return None
    kernel = eng._kernel
    n = len(ev.input_names)
    ns: dict[str, Any] = {"_k": kernel, "_B": eng._B, "_slow": eng._finish_numba, "_generic": ev._evaluate_generic,
                          "_isfinite": math.isfinite, "_copysign": math.copysign, "_BIG": _BIG,
                          "_names": ev.input_names, "_gin": ev._gin, "_gout": ev._gout[0]}  # fmt: skip
    lines = ["def evaluate(values):", f"    if len(values) != {n}:", "        return _generic(values)"]
    names = []
    for i in range(n):
        if ev._unity:
            lines.append(f"    s{i} = values[{i}]")
        else:
            lines += [
                f"    v{i} = values[{i}]",
                f"    if not _isfinite(v{i}):",
                f"        raise ValueError(f'input {{_names[{i}]}} = {{v{i}}} is not finite')",
                f"    s{i} = _gin[{i}] * v{i}",
                f"    if not _isfinite(s{i}):",
                f"        s{i} = _copysign(_BIG, s{i})",
            ]
        names.append(f"s{i}")
    args = ", ".join(names)
    out = "y" if ev._unity else "_gout * y"
    lines += [
        f"    y = _k(_B, {args})",
        "    if y == y:",
        f"        return [{out}], [False]",
        f"    r = _slow([{args}])",
        "    return r.outputs, r.no_fire" if ev._unity else "    return [_gout * r.outputs[0]], r.no_fire",
    ]
    exec(compile("\n".join(lines), "<mts_core.fuzzy scaled evaluator>", "exec"), ns)  # noqa: S102 - generated from the model's arity
    return ns["evaluate"]
