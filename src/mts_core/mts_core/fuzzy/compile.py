"""From a ``skfuzzy.control.ControlSystem`` to a :class:`.engine.FuzzyEngine`: the checks,
the generated straight-line Python of the fuzzification and the rule base, the tables of the
outputs, and the backend choice (the numba kernel of :mod:`._kernels` when it can run the
rule base, else the python backend). :mod:`.engine` describes what is reproduced and how."""

from __future__ import annotations

import bisect
import os
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .defuzz import DEFUZZ_METHODS, FloatArray, grid_weights, h_table, is_increasing, unimodal_peak
from .engine import EngineError, Evaluation, FuzzyEngine, _Output, probor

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
        mod.startswith(("numpy", "skfuzzy", "builtins", __name__.rpartition(".")[0]))
        or isinstance(f, np.ufunc)
    ):
        return table[name]
    return None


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
        if not is_increasing(x):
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
        if not is_increasing(x):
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
            p = unimodal_peak(row)
            o.peak.append(p)
            o.rise.append(row[: p + 1].tolist() if p >= 0 else [])
            o.fall_neg.append((-row[p:]).tolist() if p >= 0 else [])
        o.W = grid_weights(x)
        if len(used) and int((M > 0).sum(axis=0).max()) <= 2:
            o.single = [h_table(row, o.W) for row in M]
            for t in range(len(used)):
                for u_ in range(t + 1, len(used)):
                    P = np.minimum(M[t], M[u_])
                    if np.any(P > 0):
                        o.pairs.append((t, u_, h_table(P, o.W)))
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
