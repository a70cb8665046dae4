"""One registry each (issue 28), and one error mechanism: the control laws (mts_core.control.laws.LAWS), the node
executables (src/mts_nodes/setup.py NODES), the estimate's measurement threshold
(mts_core.estimation.estimator.MEASUREMENT_QUALITY) and the finite-value check
(mts_core.values.finite). A list of law names, a quality threshold or a second finite()
written anywhere else fails here, naming the file and line: a newcomer who adds a law or a
node changes one place."""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import yaml

WS = Path(__file__).resolve().parents[2]
SOURCES = [WS / "src/mts_core/mts_core", WS / "src/mts_nodes/mts_nodes", WS / "mts_bringup/mts_bringup"]
LAWS_FILE = WS / "src/mts_core/mts_core/control/laws.py"


def _modules() -> Iterator[tuple[Path, ast.Module]]:
    for root in SOURCES:
        for f in sorted(root.rglob("*.py")):
            yield f, ast.parse(f.read_text(), filename=str(f))


def _law_names() -> set[str]:
    from mts_core.control.laws import LAWS

    return set(LAWS)


def _strings(node: ast.AST) -> list[str]:
    elts = node.keys if isinstance(node, ast.Dict) else getattr(node, "elts", [])
    return [e.value for e in elts if isinstance(e, ast.Constant) and isinstance(e.value, str)]


def law_name_collections(tree: ast.Module, laws: set[str]) -> list[int]:
    """Lines of list, tuple or set literals (and dict keys) naming two or more laws: a copy of
    the registry (choices, a subset tested with ``in``, a table keyed by law)."""
    return [
        n.lineno
        for n in ast.walk(tree)
        if isinstance(n, (ast.List, ast.Tuple, ast.Set, ast.Dict))
        and len([s for s in _strings(n) if s in laws]) >= 2
    ]


def _threshold(node: ast.AST | None) -> bool:
    """A number strictly inside the quality scale (0 and 1 are its ends, not thresholds)."""
    return isinstance(node, ast.Constant) and isinstance(node.value, float) and 0.0 < node.value < 1.0


def quality_thresholds(tree: ast.Module) -> list[int]:
    """Lines comparing something named *quality* with a number inside (0, 1), or giving a
    quality field or parameter such a literal default: the measurement threshold written
    again."""
    out = []
    for n in ast.walk(tree):
        if isinstance(n, ast.Compare):
            sides = [n.left, *n.comparators]
            if any("quality" in ast.unparse(s).lower() for s in sides) and any(map(_threshold, sides)):
                out.append(n.lineno)
        if isinstance(n, ast.Call) and len(n.args) >= 2:
            first = n.args[0]
            if isinstance(first, ast.Constant) and "quality" in str(first.value) and _threshold(n.args[1]):
                out.append(n.lineno)
        if isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name) and "quality" in n.target.id:
            if _threshold(n.value):
                out.append(n.lineno)
    return out


def test_no_list_of_law_names_outside_the_registry() -> None:
    laws = _law_names()
    found = [
        f"{f.relative_to(WS)}:{line}"
        for f, tree in _modules()
        if f != LAWS_FILE
        for line in law_name_collections(tree, laws)
    ]
    assert not found, (
        "law names listed outside mts_core.control.laws.LAWS (use CONTROLLERS or a law attribute):\n"
        + ("\n".join(found))
    )


def test_the_measurement_threshold_has_one_owner() -> None:
    found = [f"{f.relative_to(WS)}:{line}" for f, tree in _modules() for line in quality_thresholds(tree)]
    assert not found, "a quality threshold written as a number (use MEASUREMENT_QUALITY):\n" + "\n".join(
        found
    )


def test_finite_is_defined_once() -> None:
    defs = [
        f"{f.relative_to(WS)}:{n.lineno}"
        for f, tree in _modules()
        for n in ast.walk(tree)
        if isinstance(n, ast.FunctionDef) and n.name == "finite"
    ]
    # once, in values.py (where in it is no matter: an import added above moved it)
    assert [d.rsplit(":", 1)[0] for d in defs] == ["src/mts_core/mts_core/values.py"], defs


def test_the_checks_find_what_they_look_for() -> None:
    """The scans above fail on the patterns they were written against (the old code's)."""
    laws = {"pi", "fuzzy2", "fuzzy4"}
    assert law_name_collections(ast.parse('C = ["pi", "fuzzy2", "fuzzy4"]'), laws) == [1]
    assert law_name_collections(ast.parse('if c in ("fuzzy2", "fuzzy4"): pass'), laws) == [1]
    assert law_name_collections(ast.parse('d = {"fuzzy2": 1, "fuzzy4": 2}'), laws) == [1]
    assert law_name_collections(ast.parse('x = ("fuzzy2", "ideal")'), laws) == []  # one law: a choice
    assert quality_thresholds(ast.parse("ok = st.quality >= 0.6")) == [1]
    assert quality_thresholds(ast.parse('Param("min_quality", 0.6, "doc")')) == [1]
    assert quality_thresholds(ast.parse("class C:\n    min_quality: float = 0.6")) == [2]
    assert quality_thresholds(ast.parse("ok = st.quality >= MEASUREMENT_QUALITY")) == []
    assert quality_thresholds(ast.parse("ok = 0.0 <= q.min_quality <= 1.0")) == []  # the scale's ends


def _setup_nodes() -> dict[str, str]:
    tree = ast.parse((WS / "src/mts_nodes/setup.py").read_text())
    for n in ast.walk(tree):
        if isinstance(n, ast.Assign) and any(getattr(t, "id", "") == "NODES" for t in n.targets):
            return dict(ast.literal_eval(n.value))
    raise AssertionError("NODES not found in src/mts_nodes/setup.py")


def test_the_container_and_graph_yaml_name_only_registered_nodes() -> None:
    from mts_nodes.container import COMPOSABLE

    nodes = _setup_nodes()
    for exe, target in COMPOSABLE.items():
        assert exe in nodes, f"container.py COMPOSABLE names {exe}, not in setup.py NODES"
        assert target.split(":")[0] == nodes[exe].split(":")[0], (exe, target, nodes[exe])
    doc = yaml.safe_load((WS / "mts_bringup/config/graph.yaml").read_text())
    for name, spec in doc["nodes"].items():
        if spec.get("package", "mts_nodes") == "mts_nodes":
            assert spec["executable"] in nodes, (
                f"graph.yaml node {name} runs {spec['executable']}, not in NODES"
            )


# a `return 2` left where a verb decides its own usage status: the dispatcher (an unknown verb,
# Ctrl-C in a ros2cli stand-in) and launch's nodes that refused their start-up (one line per
# node, their own status passed on)
OWN_STATUS = {("mts_bringup/mts_bringup/cli/__init__.py", 1), ("mts_bringup/mts_bringup/runner/launch.py", 1)}


def verb_status_literals(tree: ast.Module) -> list[int]:
    """Lines of ``return 2``: a verb that prints its own error and picks its own status,
    beside mts_bringup.errors (raise UsageError, or pass the library's exception types to
    guarded)."""
    return [
        n.lineno
        for n in ast.walk(tree)
        if isinstance(n, ast.Return) and isinstance(n.value, ast.Constant) and n.value.value == 2
    ]


def test_every_verb_reports_its_errors_through_the_one_mechanism() -> None:
    found: dict[str, list[int]] = {}
    for f, tree in _modules():
        rel = str(f.relative_to(WS))
        if rel.startswith("mts_bringup/") and rel != "mts_bringup/mts_bringup/errors.py":
            lines = verb_status_literals(tree)
            if lines:
                found[rel] = lines
    extra = {f: ln for f, ln in found.items() if (f, len(ln)) not in OWN_STATUS}
    assert not extra, f"verbs choosing their own usage status (raise UsageError instead): {extra}"


def test_the_status_check_finds_a_verb_that_returns_2_itself() -> None:
    tree = ast.parse(
        "def main(argv):\n    if not argv:\n        print('bad')\n        return 2\n    return 0\n"
    )
    assert verb_status_literals(tree) == [4]


TRANSITIONS = ("on_configure", "on_activate", "on_deactivate", "on_cleanup", "on_shutdown", "on_error")
LIFECYCLE_BASE = WS / "src/mts_nodes/mts_nodes/framework/lifecycle.py"


def transition_overrides(tree: ast.Module) -> list[str]:
    """``Class.on_*`` methods defined in ``tree``: a node that drives its own transitions
    beside DeviceNode's template methods (its hooks are _open, _start, _stop, _close_devices)."""
    return [
        f"{c.name}.{f.name}"
        for c in ast.walk(tree)
        if isinstance(c, ast.ClassDef)
        for f in c.body
        if isinstance(f, ast.FunctionDef) and f.name in TRANSITIONS
    ]


def test_no_node_overrides_a_lifecycle_transition() -> None:
    found = {
        str(f.relative_to(WS)): names
        for f, tree in _modules()
        if f != LIFECYCLE_BASE and (names := transition_overrides(tree))
    }
    assert not found, f"nodes overriding on_* (fill DeviceNode's hooks instead): {found}"
    assert len(transition_overrides(ast.parse(LIFECYCLE_BASE.read_text()))) == len(TRANSITIONS)


BRINGUP = WS / "mts_bringup/mts_bringup"


def subpackage_imports(root: Path) -> set[tuple[str, str]]:
    """(importer, imported) between the top-level modules and subpackages of mts_bringup."""
    edges = set()
    for f in root.rglob("*.py"):
        here = f.relative_to(root).parts[0].removesuffix(".py")
        for n in ast.walk(ast.parse(f.read_text(), filename=str(f))):
            if isinstance(n, ast.ImportFrom) and n.module and n.module.startswith("mts_bringup."):
                there = n.module.split(".")[1]
                if there != here:
                    edges.add((here, there))
    return edges


def test_the_library_never_imports_the_command_line() -> None:
    """cli/ owns every verb's command line and calls the library (experiments/, runner/);
    the library never imports cli/ back: what both need (errors, outputs, the graph) is in
    leaf modules."""
    edges = subpackage_imports(BRINGUP)
    into_cli = sorted(a for a, b in edges if b == "cli" and a != "__main__")
    assert not into_cli, f"library modules importing the command line: {into_cli}"
    assert ("cli", "experiments") in edges and ("cli", "runner") in edges  # the check sees real imports


def argparse_users(root: Path) -> list[str]:
    """The modules under ``root`` that import argparse."""
    return sorted(
        str(f.relative_to(root))
        for f in root.rglob("*.py")
        for n in ast.walk(ast.parse(f.read_text(), filename=str(f)))
        if (isinstance(n, ast.Import) and any(a.name == "argparse" for a in n.names))
        or (isinstance(n, ast.ImportFrom) and n.module == "argparse")
    )


def test_every_verb_is_parsed_in_cli_and_the_experiments_are_library_code() -> None:
    from mts_bringup.cli import VERBS

    outside = {v: m for v, (m, _) in VERBS.items() if not m.startswith("mts_bringup.cli.")}
    assert not outside, f"verbs whose entry point is not in cli/: {outside}"
    for sub in ("experiments", "runner"):
        assert not argparse_users(BRINGUP / sub), (
            f"{sub}/ parses a command line: {argparse_users(BRINGUP / sub)}"
        )
    assert "cli/options.py" in argparse_users(BRINGUP)  # the check sees real imports


def self_transitions(tree: ast.Module) -> list[int]:
    """Lines where a node drives its own lifecycle: ``self.autostart()`` or
    ``self.trigger_<transition>(...)``."""
    return [
        n.lineno
        for n in ast.walk(tree)
        if isinstance(n, ast.Call)
        and isinstance(n.func, ast.Attribute)
        and isinstance(n.func.value, ast.Name)
        and n.func.value.id == "self"
        and (n.func.attr == "autostart" or n.func.attr.startswith("trigger_"))
    ]


def test_no_node_drives_its_own_transitions() -> None:
    """Transitions come from outside a node: the runner's lifecycle requests, or run_nodes
    calling ``autostart()`` once the process's nodes are built (framework.process.AutoStart);
    the only self-call is DeviceNode.autostart's own configure and activate."""
    found = {
        str(f.relative_to(WS)): lines
        for f, tree in _modules()
        if f != LIFECYCLE_BASE and (lines := self_transitions(tree))
    }
    assert not found, f"nodes driving their own transitions: {found}"
    assert self_transitions(ast.parse("class N:\n    def __init__(self):\n        self.autostart()\n")) == [3]


def module_level_imports(root: Path, package: str) -> dict[str, set[str]]:
    """module -> the modules of ``package`` it imports when it is imported (the statements at
    module level, ``if TYPE_CHECKING`` blocks left out; a function's own imports run later)."""
    graph: dict[str, set[str]] = {}
    for f in root.rglob("*.py"):
        parts = f.relative_to(root.parent).with_suffix("").parts
        mod = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        pkg = mod if f.name == "__init__.py" else mod.rpartition(".")[0]
        deps: set[object] = set()
        tree = ast.parse(f.read_text(), filename=str(f))
        for n in tree.body:
            if isinstance(n, ast.If) and "TYPE_CHECKING" in ast.unparse(n.test):
                continue
            for m in ast.walk(n) if isinstance(n, (ast.If, ast.Try)) else [n]:
                if isinstance(m, ast.Import):
                    deps |= {a.name for a in m.names if a.name.startswith(package)}
                elif isinstance(m, ast.ImportFrom):
                    base = m.module or ""
                    if m.level:
                        base = ".".join(
                            pkg.split(".")[: len(pkg.split(".")) - m.level + 1] + ([base] if base else [])
                        )
                    if base.startswith(package):
                        # `from pkg import mod` needs pkg.mod (Python imports it even while
                        # pkg's __init__ is running); `from pkg import name` needs pkg
                        deps |= {(base, f"{base}.{a.name}") for a in m.names}  # type: ignore[arg-type]
        graph[mod] = deps
    modules = set(graph)

    def resolve(d: object) -> str:
        if isinstance(d, tuple):
            base, sub = d
            return sub if sub in modules else base
        return str(d)

    return {m: {r for d in deps if (r := resolve(d)) in modules and r != m} for m, deps in graph.items()}


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycle_inside_a_package() -> None:
    """Each package's modules import one another one way at import time."""
    for root in SOURCES:
        graph = module_level_imports(root, root.name)
        cycles = import_cycles(graph)
        assert not cycles, f"{root.name}: import cycles {cycles}"
    assert import_cycles({"a": {"b"}, "b": {"a"}, "c": set()}) == [["a", "b"]]
    core = module_level_imports(SOURCES[0], "mts_core")  # the graph sees real imports
    assert "mts_core.plant.kernel" in core["mts_core.plant.plant"]
    assert "mts_core.plant.plant" in core["mts_core.plant"]


def test_the_estimate_dependent_defaults_are_written_once() -> None:
    """mts_core.control.config.ESTIMATOR_DEFAULTS is the one place the controller's settings
    that depend on its estimate are decided: graph.yaml wires the controller to its estimator
    (estimator_defaults) and sets none of them itself, nor does any profile."""
    from mts_core.control.config import ESTIMATOR_DEFAULTS

    names = {n for d in ESTIMATOR_DEFAULTS.values() for n in d}
    doc = yaml.safe_load((WS / "mts_bringup/config/graph.yaml").read_text())
    assert doc["estimator_defaults"] == {"fuzzy_controller": "line_velocity_estimator"}
    for node, body in doc["nodes"].items():
        assert not names & set(body.get("parameters") or {}), node
    for profile, nodes in doc["plant_profiles"].items():
        for node, params in (nodes or {}).items():
            assert not names & set(params or {}), (profile, node)
