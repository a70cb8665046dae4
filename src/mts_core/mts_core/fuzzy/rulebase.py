"""Project rule bases: YAML in scikit-fuzzy's vocabulary, with explicit scaling gains.

Schema (see mts_core/data/fuzzy2.yaml for a commented example)::

    name: fuzzy2
    and: min            # min | prod    (Rule and_func)
    or: max             # max | probor  (Rule or_func)
    inputs:             # in evaluation order
      - name: e
        unit: m/s
        gain: 200.0     # normalised = gain * physical
        universe: [-1.0, 1.0, 201]          # lo, hi, points (normalised units)
        terms:
          NB: [trapmf, [-1.0, -1.0, -0.6, -0.3]]   # skfuzzy generator, skfuzzy order
    outputs:
      - name: trim_rate
        unit: m/s^2
        gain: 0.02      # physical = gain * normalised
        universe: [-1.0, 1.0, 201]
        defuzzify: centroid                 # centroid | bisector | mom | som | lom
        no_fire: 0.0                        # value when no rule fires (normalised)
        terms: {...}
    rules:
      - if: e[Z] & ~a[P]                    # & | ~ and parentheses, as skfuzzy's operators
        then: trim_rate[PS]                 # or a list; "term % weight" as in skfuzzy
        weight: 1.0                         # optional

A mistake stops the load with ``file:line: reason``.
"""

from __future__ import annotations

import copy
import functools
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

from .membership import MembershipError, check_params
from .model import MAX_POINTS, Consequence, FuzzyModel, ModelError, Node, Rule, Term, Variable, check_weight


class RuleBaseError(ModelError):
    """A rule-base file that cannot be used; the message is ``file:line: reason``."""


class _LDict(dict[str, Any]):
    line = 0
    lines: dict[str, int]


class _LList(list[Any]):
    line = 0
    lines: list[int]


# libyaml's parser when PyYAML has it (5 ms -> under 1 ms for fuzzy4.yaml: a batch loads the
# rule base for every run); the same safe constructors and line marks either way
_SafeBase: type = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _Loader(_SafeBase):
    pass


def _map(loader: _Loader, node: yaml.MappingNode) -> _LDict:
    d = _LDict()
    d.line = node.start_mark.line + 1
    d.lines = {}
    for k, v in node.value:
        key = loader.construct_object(k, deep=True)
        if key in d:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r} (first on line {d.lines[key]})", k.start_mark
            )
        d[key] = loader.construct_object(v, deep=True)
        d.lines[key] = k.start_mark.line + 1
    return d


def _seq(loader: _Loader, node: yaml.SequenceNode) -> _LList:
    lst = _LList(loader.construct_object(v, deep=True) for v in node.value)
    lst.line = node.start_mark.line + 1
    lst.lines = [v.start_mark.line + 1 for v in node.value]
    return lst


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _map)
_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG, _seq)

_TOKEN = re.compile(r"\s*(?:(?P<op>[&|~()])|(?P<ref>[A-Za-z_][\w]*\s*\[\s*[^\]]+?\s*\]))")


def _parse_expr(text: str, model: FuzzyModel, where: str) -> Node:
    """Parse ``e[NB] & (a[Z] | ~a[P])`` (precedence ~ > & > |) into an antecedent tree."""
    toks: list[str] = []
    pos = 0
    text = text.strip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if not m or m.end() == pos:
            raise RuleBaseError(f"{where}: cannot parse rule antecedent at {text[pos:]!r}")
        toks.append(m.group("op") or m.group("ref"))
        pos = m.end()
        while pos < len(text) and text[pos].isspace():
            pos += 1
    i = 0

    def peek() -> str | None:
        return toks[i] if i < len(toks) else None

    def take() -> str:
        nonlocal i
        if i >= len(toks):
            raise RuleBaseError(f"{where}: rule antecedent {text!r} ends early")
        i += 1
        return toks[i - 1]

    def atom() -> Node:
        t = take()
        if t == "~":
            return ("not", atom())
        if t == "(":
            n = disj()
            if take() != ")":
                raise RuleBaseError(f"{where}: missing ')' in {text!r}")
            return n
        if t in "&|)":
            raise RuleBaseError(f"{where}: unexpected {t!r} in {text!r}")
        var, term = t.split("[", 1)
        var, term = var.strip(), term.rstrip("]").strip()
        names = model.input_names
        if var not in names:
            raise RuleBaseError(f"{where}: {var!r} is not an input (inputs: {', '.join(names)})")
        vi = names.index(var)
        try:
            return ("term", vi, model.inputs[vi].term_index(term))
        except ModelError as e:
            raise RuleBaseError(f"{where}: {e}") from None

    def chain(op: str, kind: str, operand: Callable[[], Node]) -> Node:
        """``operand (op operand)*``, grouped to the left: ``a & b & c`` is ((a & b) & c)."""
        n = operand()
        while peek() == op:
            take()
            n = (kind, n, operand())
        return n

    def conj() -> Node:
        return chain("&", "and", atom)

    def disj() -> Node:
        return chain("|", "or", conj)

    node = disj()
    if i != len(toks):
        raise RuleBaseError(f"{where}: unexpected {toks[i]!r} in {text!r}")
    return node


def _need(d: Any, key: str, where: str, kind: type | tuple[type, ...]) -> Any:
    if not isinstance(d, dict) or key not in d:
        raise RuleBaseError(f"{where}: missing '{key}'")
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, kind):
        raise RuleBaseError(f"{where}: '{key}' has the wrong type ({type(v).__name__})")
    return v


def _line(d: Any, key: str | None = None) -> int:
    if key is not None and isinstance(d, _LDict) and key in d.lines:
        return d.lines[key]
    return int(getattr(d, "line", 0))


def _variable(d: Any, src: str, is_out: bool) -> Variable:
    where = f"{src}:{_line(d)}"
    name = str(_need(d, "name", where, str))
    uni = _need(d, "universe", f"{src}:{_line(d, 'universe')}", list)
    wu = f"{src}:{_line(d, 'universe')}"
    if len(uni) != 3 or not all(isinstance(v, (int, float)) for v in uni):
        raise RuleBaseError(f"{wu}: {name}.universe must be [lo, hi, points]")
    lo, hi, n = float(uni[0]), float(uni[1]), int(uni[2])
    if not (math.isfinite(lo) and math.isfinite(hi)) or not lo < hi or n < 2 or n != uni[2]:
        raise RuleBaseError(
            f"{wu}: {name}.universe needs finite lo < hi and an integer points >= 2, got {list(uni)}"
        )
    if n > MAX_POINTS:
        raise RuleBaseError(f"{wu}: {name}.universe has {n} points, above the limit {MAX_POINTS}")
    gain = float(_need(d, "gain", f"{src}:{_line(d, 'gain')}", (int, float)))
    if not (math.isfinite(gain) and gain > 0):
        raise RuleBaseError(f"{src}:{_line(d, 'gain')}: {name}.gain must be > 0, got {gain}")
    terms_d = _need(d, "terms", where, dict)
    terms = []
    for tname, spec in terms_d.items():
        wt = f"{src}:{_line(terms_d, tname)}"
        if not (
            isinstance(spec, list)
            and len(spec) == 2
            and isinstance(spec[0], str)
            and isinstance(spec[1], list)
        ):
            raise RuleBaseError(f"{wt}: {name}[{tname}] must be [mf_type, [params]]")
        try:
            params = check_params(spec[0], spec[1])
        except (MembershipError, TypeError, ValueError) as e:
            raise RuleBaseError(f"{wt}: {name}[{tname}]: {e}") from None
        terms.append(Term(str(tname), spec[0], params))
    v = Variable(
        name,
        lo,
        hi,
        terms,
        points=n,
        gain=gain,
        unit=str(d.get("unit", "")),
        description=str(d.get("description", "")),
    )
    if is_out:
        v.defuzzify = str(d.get("defuzzify", "centroid"))
        if v.defuzzify not in ("centroid", "bisector", "mom", "som", "lom"):
            raise RuleBaseError(
                f"{src}:{_line(d, 'defuzzify')}: defuzzify {v.defuzzify!r} is not one of "
                "centroid, bisector, mom, som, lom"
            )
        if "no_fire" in d:
            try:
                v.no_fire = float(d["no_fire"])
            except (TypeError, ValueError):
                raise RuleBaseError(
                    f"{src}:{_line(d, 'no_fire')}: {name}.no_fire must be a number, got {d['no_fire']!r}"
                ) from None
    return v


def load_rule_base(path: str | Path) -> FuzzyModel:
    """Read a project rule base (YAML) or a MATLAB .fis (by extension)."""
    p = Path(path)
    if p.suffix.lower() == ".fis":
        from .fis import read_fis

        return read_fis(p)
    try:
        text = p.read_text()
    except OSError as e:
        raise RuleBaseError(f"{p}: cannot read: {e.strerror}") from None
    # a batch builds a controller per run from one file: parsed once per text (an edited file
    # is parsed again), each caller given its own copy
    return copy.deepcopy(_parse_rule_base(str(p), text))


@functools.lru_cache(maxsize=32)
def _parse_rule_base(src: str, text: str) -> FuzzyModel:
    try:
        doc = yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        line = mark.line + 1 if mark is not None else 0
        raise RuleBaseError(f"{src}:{line}: not valid YAML: {getattr(e, 'problem', e)}") from None
    if not isinstance(doc, dict):
        raise RuleBaseError(f"{src}:1: a rule base must be a mapping")
    ins = [_variable(d, src, False) for d in _need(doc, "inputs", f"{src}:1", list)]
    outs = [_variable(d, src, True) for d in _need(doc, "outputs", f"{src}:1", list)]
    model = FuzzyModel(
        name=str(doc.get("name", Path(src).stem)),
        inputs=ins,
        outputs=outs,
        rules=[],
        and_method=str(doc.get("and", "min")),
        or_method=str(doc.get("or", "max")),
        source=src,
        description=str(doc.get("description", "")),
    )
    for key, allowed in (("and", ("min", "prod")), ("or", ("max", "probor"))):
        if str(doc.get(key, allowed[0])) not in allowed:
            raise RuleBaseError(
                f"{src}:{_line(doc, key)}: '{key}' is {doc[key]!r}, must be {' or '.join(allowed)}"
            )
    names = [v.name for v in ins + outs]
    if len(set(names)) != len(names):
        raise RuleBaseError(f"{src}:{_line(doc, 'inputs')}: variable names must be unique, got {names}")
    rules = _need(doc, "rules", f"{src}:1", list)
    for k, r in enumerate(rules):
        where = f"{src}:{rules.lines[k] if isinstance(rules, _LList) else 0}"
        ante = _parse_expr(str(_need(r, "if", where, str)), model, where)
        then = r.get("then") if isinstance(r, dict) else None
        items = then if isinstance(then, list) else [then]
        try:
            weight = float(r.get("weight", 1.0))
        except (TypeError, ValueError):
            raise RuleBaseError(f"{where}: weight must be a number, got {r.get('weight')!r}") from None
        qs = []
        for it in items:
            if not isinstance(it, str):
                raise RuleBaseError(f"{where}: 'then' must be output[term] or a list of them")
            m = re.fullmatch(r"\s*([A-Za-z_]\w*)\s*\[\s*([^\]]+?)\s*\]\s*(?:%\s*([-+0-9.eE]+))?\s*", it)
            if not m:
                raise RuleBaseError(f"{where}: cannot parse consequent {it!r} (expected output[term])")
            if m.group(1) not in model.output_names:
                raise RuleBaseError(
                    f"{where}: {m.group(1)!r} is not an output ({', '.join(model.output_names)})"
                )
            oi = model.output_names.index(m.group(1))
            try:
                ti = outs[oi].term_index(m.group(2))
            except ModelError as e:
                raise RuleBaseError(f"{where}: {e}") from None
            if m.group(3) is not None:
                weight = float(m.group(3))
            qs.append(Consequence(oi, ti))
        reason = check_weight(weight)
        if reason is not None:
            raise RuleBaseError(f"{where}: {reason}")
        model.rules.append(Rule(ante, qs, weight, str(r.get("label", f"rule{k + 1}"))))
    try:
        model.validate()
    except ModelError as e:
        raise RuleBaseError(str(e)) from None
    return model
