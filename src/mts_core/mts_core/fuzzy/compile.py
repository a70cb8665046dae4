"""From a ``skfuzzy.control.ControlSystem`` to a :class:`.engine.FuzzyEngine`: the checks,
the generated straight-line Python of the fuzzification and the rule base, the tables of the
outputs, and the backend choice (the numba kernel of :mod:`._kernels` when it can run the
rule base, else the python backend). :mod:`.engine` describes what is reproduced and how."""

from __future__ import annotations

import bisect
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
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


@dataclass
class SystemVariable:
    """An input or output as the compiler reads it: its universe and sampled terms (label,
    membership on the universe, in the variable's term order). Outputs also carry their
    defuzzification and accumulation (kind: ``max`` | ``probor`` | None for a custom
    ``function``)."""

    label: str
    universe: FloatArray
    terms: list[tuple[str, FloatArray]]
    defuzzify: str = "centroid"
    accumulation: str | None = "max"
    accumulation_function: Callable[..., Any] | None = None


@dataclass
class SystemRule:
    """One rule: the antecedent as ``("term", input, term)`` | ``("not", node)`` |
    ``("and" | "or", a, b)`` by indices into :class:`System`'s inputs, its and/or functions
    (kind ``min`` | ``prod`` / ``max`` | ``probor``, or None and the custom function), and its
    consequents ``(output, term, weight)``."""

    label: str
    antecedent: Any
    and_kind: str | None
    or_kind: str | None
    consequents: list[tuple[int, int, float]]
    and_function: Callable[..., Any] | None = None
    or_function: Callable[..., Any] | None = None


@dataclass
class System:
    """A Mamdani system as the compiler reads it, whichever it came from: a
    ``skfuzzy.control.ControlSystem`` (:func:`system_of_control_system`) or a
    :class:`~mts_core.fuzzy.model.FuzzyModel` (:func:`system_of_model`, which needs no
    scikit-fuzzy control module: a node compiles its rule base without importing it and
    matplotlib, 0.6 s of its start). Inputs in :meth:`FuzzyEngine.evaluate`'s order."""

    inputs: list[SystemVariable]
    outputs: list[SystemVariable]
    rules: list[SystemRule]


def system_of_control_system(ctrl: Any, input_order: Sequence[str] | None = None) -> System:
    """The :class:`System` of a ``skfuzzy.control.ControlSystem``; ``input_order`` as in
    :func:`compile_control_system`."""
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
    where: dict[int, tuple[int, int]] = {}  # id(term) -> (variable, term)
    inputs = []
    for i, name in enumerate(names):
        var = antecedents[name]
        terms = list(var.terms.values())
        for k, term in enumerate(terms):
            where[id(term)] = (i, k)
        inputs.append(SystemVariable(name, np.asarray(var.universe, dtype=np.float64).ravel(),
                                     [(t.label, np.asarray(t.mf, dtype=np.float64).ravel()) for t in terms]))  # fmt: skip
    outputs = []
    for o, cons in enumerate(consequents):
        terms = list(cons.terms.values())
        for k, term in enumerate(terms):
            where[id(term)] = (o, k)
        accu = cons.accumulation_method
        outputs.append(SystemVariable(cons.label, np.asarray(cons.universe, dtype=np.float64).ravel(),
                                      [(t.label, np.asarray(t.mf, dtype=np.float64).ravel()) for t in terms],
                                      str(cons.defuzzify_method), _func_kind(accu, _OR), accu))  # fmt: skip
    out_index = {id(c): o for o, c in enumerate(consequents)}

    def tree(node: Any, rlabel: str) -> Any:
        if isinstance(node, Term):
            if not isinstance(node.parent, Antecedent):
                raise EngineError(
                    f"rule {rlabel}: {node.full_label} is not an antecedent term "
                    "(intermediate variables are not supported)"
                )
            return ("term", *where[id(node)])
        if isinstance(node, TermAggregate):
            if node.kind == "not":
                return ("not", tree(node.term1, rlabel))
            return (node.kind, tree(node.term1, rlabel), tree(node.term2, rlabel))
        raise EngineError(f"rule {rlabel}: unsupported antecedent {node!r}")

    out_rules = []
    for rule in rules:
        label = str(rule.label)
        ante = tree(rule.antecedent, label)
        cq = []
        for wt in rule.consequent:
            term = wt.term
            if not isinstance(term.parent, Consequent):
                raise EngineError(f"rule {label}: consequent {term.full_label} is not a Consequent term")
            cq.append((out_index[id(term.parent)], where[id(term)][1], float(wt.weight)))
        out_rules.append(SystemRule(label, ante, _func_kind(rule.and_func, _AND), _func_kind(rule.or_func, _OR),
                                    cq, rule.and_func, rule.or_func))  # fmt: skip
    return System(inputs, outputs, out_rules)


def system_of_model(model: Any, points: int | None = None) -> System:
    """The :class:`System` of a :class:`~mts_core.fuzzy.model.FuzzyModel`: what
    ``compile_control_system(model.control_system(points), model.input_names)`` reads, the
    same universes, sampled memberships (scikit-fuzzy's generators), rule labels, weights
    and functions (a test compares the two engines' source and tables), without building
    the scikit-fuzzy ControlSystem."""
    from .membership import sample_skfuzzy

    model.check_skfuzzy()

    def var(v: Any, output: bool) -> SystemVariable:
        x = v.universe(points)
        terms = [(t.name, sample_skfuzzy(t.kind, t.params, x)) for t in v.terms]
        return SystemVariable(v.name, x, terms, v.defuzzify) if output else SystemVariable(v.name, x, terms)

    and_kind = "min" if model.and_method == "min" else "prod"
    or_kind = "max" if model.or_method == "max" else "probor"
    rules = [
        SystemRule(
            r.label or f"rule{i + 1}",
            r.antecedent,
            and_kind,
            or_kind,
            [(q.output, q.term, float(r.weight)) for q in r.consequents],
        )  # fmt: skip
        for i, r in enumerate(model.rules)
    ]
    if not rules:
        raise EngineError("the control system has no rules")
    return System([var(v, False) for v in model.inputs], [var(v, True) for v in model.outputs], rules)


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
    return compile_system(system_of_control_system(ctrl, input_order), defaults, backend)


def compile_system(
    system: System, defaults: dict[str, float] | None = None, backend: str | None = None
) -> FuzzyEngine:
    """Compile a :class:`System` into a :class:`FuzzyEngine` (``defaults``, ``backend``: as
    :func:`compile_control_system`)."""
    if backend is None:
        backend = os.environ.get("MTS_FUZZY_BACKEND", "") or "auto"
    if backend not in BACKENDS:
        raise EngineError(f"backend {backend!r} must be one of {', '.join(BACKENDS)}")
    names = [v.label for v in system.inputs]
    eng = FuzzyEngine()
    eng.input_names = names
    eng.output_names = [c.label for c in system.outputs]
    consts: dict[str, Any] = {"_bisect_right": bisect.bisect_right}
    src: list[str] = [f"def _cuts({', '.join(f'v{i}' for i in range(len(names)))}):"]
    mu_name: dict[tuple[int, int], str] = {}  # (input, term) -> local variable
    mu_index: dict[tuple[int, int], int] = {}  # (input, term) -> index in the kernel's membership values
    kin: list[tuple[FloatArray, list[FloatArray]]] = []  # kernel: universe, sampled MFs
    for i, var in enumerate(system.inputs):
        name = var.label
        x = var.universe
        if not is_increasing(x):
            raise EngineError(f"antecedent {name}: universe must be strictly increasing with >= 2 points")
        lo, hi = float(x.min()), float(x.max())
        eng.input_ranges.append((lo, hi))
        consts[f"X{i}"] = x.tolist()
        n = len(x)
        src.append(f"    if v{i} < {lo!r}: v{i} = {lo!r}")
        src.append(f"    elif v{i} > {hi!r}: v{i} = {hi!r}")
        src.append(f"    j = _bisect_right(X{i}, v{i}) - 1")
        last: list[str] = []
        mid: list[str] = []
        kin.append((x, []))
        for k, (term_label, m) in enumerate(var.terms):
            if m.size != n:
                raise EngineError(f"antecedent {name}[{term_label}]: MF has {m.size} samples, universe {n}")
            s = (np.diff(m) / np.diff(x)).tolist() + [0.0]
            consts[f"M{i}_{k}"] = m.tolist()
            consts[f"S{i}_{k}"] = s
            mv = f"m{i}_{k}"
            mu_name[(i, k)] = mv
            mu_index[(i, k)] = len(mu_index)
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

    def expr(node: Any, rule: SystemRule) -> str:
        if node[0] == "term":
            return mu_name[(node[1], node[2])]
        if node[0] == "not":
            return f"(1.0 - {expr(node[1], rule)})"
        a = expr(node[1], rule)
        b = expr(node[2], rule)
        if node[0] == "and":
            return fn(rule.and_kind, rule.and_function, a, b)  # type: ignore[arg-type]
        return fn(rule.or_kind, rule.or_function, a, b)  # type: ignore[arg-type]

    from . import _kernels as K

    op_of = {"min": K.AND_MIN, "prod": K.AND_PROD, "max": K.OR_MAX, "probor": K.OR_PROBOR}

    def post(node: Any, rule: SystemRule, rlabel: str) -> list[float]:
        """The antecedent as postfix kernel ops (flattened code, a, b, c)."""
        if node[0] == "term":
            return [K.PUSH, mu_index[(node[1], node[2])], 0.0, 0.0]
        if node[0] == "not":
            return [*post(node[1], rule, rlabel), K.NOT, 0.0, 0.0, 0.0]
        kind = rule.and_kind if node[0] == "and" else rule.or_kind
        if kind is None:
            f = rule.and_function if node[0] == "and" else rule.or_function
            raise _NoKernel(
                f"rule {rlabel} uses a custom {node[0]} function {getattr(f, '__qualname__', repr(f))}"
            )
        a = post(node[1], rule, rlabel)
        b = post(node[2], rule, rlabel)
        return [*a, *b, float(op_of[kind]), 0.0, 0.0, 0.0]

    prog: list[float] = []  # flat ops; CONS ops hold the term's index until the cut layout is known
    cons_at: list[tuple[int, tuple[int, int]]] = []  # (position in prog, (output, term))
    no_kernel = ""

    # cuts: one local per rule-named consequent term
    cut_var: dict[tuple[int, int], str] = {}

    for r_i, rule in enumerate(system.rules):
        label = str(rule.label)
        src.append(f"    r{r_i} = {expr(rule.antecedent, rule)}")
        if not no_kernel:
            try:
                prog += post(rule.antecedent, rule, f"{r_i + 1} ({label})")
                prog += [K.RULE, 0.0, 0.0, 0.0]
            except _NoKernel as why:
                no_kernel = str(why)
        for out_i, term_i, weight in rule.consequents:
            term = (out_i, term_i)
            act = f"r{r_i} * {float(weight)!r}"
            acc = K.ACC_SET
            if term not in cut_var:
                cv = f"c{len(cut_var)}"
                cut_var[term] = cv
                src.append(f"    {cv} = {act}")
            else:
                cv = cut_var[term]
                out_var = system.outputs[out_i]
                kind = out_var.accumulation
                src.append(f"    a_ = {act}")
                src.append(f"    {cv} = {fn(kind, out_var.accumulation_function, 'a_', cv)}")  # type: ignore[arg-type]
                if kind == "max":
                    acc = K.ACC_MAX
                elif kind == "probor":
                    acc = K.ACC_PROBOR
                elif not no_kernel:
                    accu = out_var.accumulation_function
                    no_kernel = (
                        f"consequent {out_var.label} uses a custom accumulation "
                        f"{getattr(accu, '__qualname__', repr(accu))}"
                    )
            cons_at.append((len(prog), term))
            prog += [K.CONS, 0.0, float(weight), float(acc)]
    ret: list[str] = []
    start = 0
    kout: list[tuple[int, FloatArray, FloatArray, FloatArray, float]] = []
    cut_index: dict[tuple[int, int], int] = {}
    for o_i, cons in enumerate(system.outputs):
        x = cons.universe
        if not is_increasing(x):
            raise EngineError(
                f"consequent {cons.label}: universe must be strictly increasing with >= 2 points"
            )
        method = str(cons.defuzzify).lower()
        if method not in DEFUZZ_METHODS:
            raise EngineError(
                f"consequent {cons.label}: defuzzify method {method!r} not one of {DEFUZZ_METHODS}"
            )
        used = [k for k in range(len(cons.terms)) if (o_i, k) in cut_var]
        M = np.array([cons.terms[k][1] for k in used]).reshape(len(used), x.size)
        default = (defaults or {}).get(cons.label, 0.5 * (float(x.min()) + float(x.max())))
        o = _Output(cons.label, method, x, x.tolist(), float(default), [cons.terms[k][0] for k in used], M)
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
            cut_index[(o_i, t)] = start + k_
        ret += [cut_var[(o_i, t)] for t in used]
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
        ns["_k"] = eng._kernel = K.kernel(n)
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
