"""``mts fuzzy``: evaluate, benchmark and plot fuzzy rule bases (project YAML or MATLAB .fis).

  mts fuzzy eval RULEBASE --csv IN.csv [--semantics skfuzzy|matlab] [--points N]
  mts fuzzy bench RULEBASE [--calls N] [--reference-calls N] [--check N] [--backend B] [--points N]
  mts fuzzy surface RULEBASE --out surface.png [--x NAME --y NAME] [--grid N]

RULEBASE is a path, or a bare name looked up among the rule bases mts_core ships (``fuzzy4``
-> mts_core/data/fuzzy4.yaml). A project YAML is evaluated in physical units (its scaling gains
applied); a .fis in its own units. For a .fis under skfuzzy semantics every universe is
numpy.linspace(lo, hi, N) over the variable's Range, N = --points (default 1001); under
matlab semantics --points is evalfis' NumSamplePoints (default 101). Project YAML files keep
their own universes under skfuzzy semantics unless --points is given.
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mts_bringup.errors import UsageError, guarded

FIS_SKFUZZY_POINTS = 1001


def _resolve(name: str) -> Path:
    p = Path(name)
    if p.exists():
        return p
    from mts_core.data import data_dir

    here = data_dir()
    for cand in (here / name, here / f"{name}.yaml", here / f"{name}.fis"):
        if cand.exists():
            return cand
    raise FileNotFoundError(f"rule base {name!r} not found (a path, or a name in {here})")


def _load(path: Path):  # type: ignore[no-untyped-def]
    from mts_core.fuzzy import load_rule_base

    return load_rule_base(path)


def _points(path: Path, semantics: str, points: int | None) -> int | None:
    if points is not None:
        return points
    if semantics == "skfuzzy" and path.suffix.lower() == ".fis":
        return FIS_SKFUZZY_POINTS
    return None


def cmd_eval(a: argparse.Namespace) -> int:
    path = _resolve(a.rulebase)
    model = _load(path)
    from mts_core.fuzzy import evaluator

    ev = evaluator(model, a.semantics, _points(path, a.semantics, a.points))
    src = sys.stdin if a.csv == "-" else open(a.csv, newline="")
    with src:
        reader = csv.reader(src)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise UsageError(f"{a.csv}: empty file (need a header row of input names)") from None
        missing = [n for n in model.input_names if n not in header]
        if missing:
            raise UsageError(
                f"{a.csv}:1: header lacks input(s) {', '.join(missing)} (inputs: {', '.join(model.input_names)})"
            )
        cols = [header.index(n) for n in model.input_names]
        out = io.StringIO()
        w = csv.writer(out, lineterminator="\n")
        w.writerow(model.output_names + (["no_rule_fired"] if a.flags else []))
        for lineno, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            try:
                x = [float(row[c]) for c in cols]
            except (ValueError, IndexError):
                raise UsageError(f"{a.csv}:{lineno}: not a number in {row}") from None
            if not all(math.isfinite(v) for v in x):
                raise UsageError(f"{a.csv}:{lineno}: non-finite input {x}")
            y, nf = ev.evaluate(x)
            w.writerow([repr(float(v)) for v in y] + ([int(any(nf))] if a.flags else []))
        sys.stdout.write(out.getvalue())
    return 0


@dataclass
class BenchResult:
    """Figures of one :func:`bench_system` run (seconds per call)."""

    skfuzzy_s: float
    engine_s: float
    max_diff: float
    checked: int
    no_fire: int
    reference_calls: int
    calls: int
    backend: str
    backend_reason: str
    compile_s: float
    kernel_s: float
    python_s: float | None = None  # the python backend on the same inputs (time_python=True)

    @property
    def ratio(self) -> float:
        return self.skfuzzy_s / self.engine_s


def _best_per_call(engine: Any, rows: list[list[float]], passes: int) -> float:
    """Seconds per ``engine.evaluate`` call, the best of ``passes`` passes over ``rows``, after
    an untimed warm-up over the first 200 rows so that first-call costs do not count. One
    measure for every backend, so their figures compare."""
    for x in rows[:200]:
        engine.evaluate(x)
    best = math.inf
    for _ in range(passes):
        t0 = time.perf_counter()
        for x in rows:
            engine.evaluate(x)
        best = min(best, (time.perf_counter() - t0) / len(rows))
    return best


def bench_system(
    cs: Any,
    names: list[str],
    lo: list[float],
    hi: list[float],
    *,
    calls: int = 20000,
    reference_calls: int = 500,
    check: int = 10000,
    seed: int = 0,
    backend: str = "auto",
    time_python: bool = False,
) -> BenchResult:
    """Time the compiled engine and skfuzzy ``compute()`` on the same random inputs.

    Inputs are uniform over each range widened by 10 % on both sides (out-of-range included).
    ``compute()`` is timed one input vector per call (``reference_calls`` calls, after one
    untimed call); the engine is timed best of 5 passes over ``calls`` vectors; the max
    |difference| is taken over the timed ``compute()`` calls plus ``check`` more inputs
    evaluated by ``compute()`` in array mode (the same arithmetic per element).
    ``time_python`` also times the python backend (when the engine is not already python).
    """
    import numpy as np
    import skfuzzy.control as ctrl
    from mts_core.fuzzy import compile_control_system

    t0 = time.perf_counter()
    eng = compile_control_system(cs, names, backend=backend)
    t_compile = time.perf_counter() - t0
    sim = ctrl.ControlSystemSimulation(cs)
    rng = np.random.default_rng(seed)
    lo_a, hi_a = np.array(lo, dtype=float), np.array(hi, dtype=float)
    span = hi_a - lo_a
    n_ref = max(1, min(calls, reference_calls))
    X = rng.uniform(lo_a - 0.1 * span, hi_a + 0.1 * span, size=(max(calls, n_ref), len(lo)))
    rows = X.tolist()
    out_names = [c.label for c in cs.consequents]

    def ref_one(x: list[float]) -> list[float]:
        for n, v in zip(names, x, strict=True):
            sim.input[n] = v
        try:
            sim.compute()
            return [float(sim.output.get(o, math.nan)) for o in out_names]
        except Exception:  # no rule fired: compute() raises for centroid/bisector
            return [math.nan] * len(out_names)

    ref_one(rows[0])
    t0 = time.perf_counter()
    ref = [ref_one(x) for x in rows[:n_ref]]
    t_sk = (time.perf_counter() - t0) / n_ref
    best = _best_per_call(eng, rows, passes=5)
    t_py = None
    if time_python and eng.backend != "python":
        t_py = _best_per_call(compile_control_system(cs, names, backend="python"), rows, passes=3)
    pairs = list(zip(rows[:n_ref], ref, strict=True))
    if check > 0 and len(out_names) == 1:
        Xc = rng.uniform(lo_a - 0.1 * span, hi_a + 0.1 * span, size=(check, len(lo)))
        sa = ctrl.ControlSystemSimulation(cs)
        for i, n in enumerate(names):
            sa.input[n] = Xc[:, i].copy()
        try:
            sa.compute()
            yc = np.asarray(sa.output[out_names[0]], dtype=float).ravel()
            pairs += [(x, [y]) for x, y in zip(Xc.tolist(), yc.tolist(), strict=True)]
        except Exception:  # some row fired no rule: array mode cannot say which; check those one by one
            pairs += [(x, ref_one(x)) for x in Xc.tolist()]
    diff = 0.0
    nofire = 0
    for x, r in pairs:
        e = eng.evaluate(x)
        for v, rv, nf in zip(e.outputs, r, e.no_fire, strict=True):
            if nf and math.isnan(rv):
                nofire += 1
                continue
            diff = max(diff, abs(v - rv))
    return BenchResult(
        skfuzzy_s=t_sk,
        engine_s=best,
        max_diff=diff,
        checked=len(pairs),
        no_fire=nofire,
        reference_calls=n_ref,
        calls=len(rows),
        backend=eng.backend,
        backend_reason=eng.backend_reason,
        compile_s=t_compile,
        kernel_s=eng.kernel_seconds,
        python_s=t_py,
    )


def backend_label(r: BenchResult) -> str:
    from mts_core.fuzzy import _kernels

    if r.backend == "numba":
        return f"numba {_kernels.NUMBA_VERSION}"
    return f"python ({r.backend_reason})"


def print_bench(title: str, r: BenchResult) -> None:
    print(f"system           : {title}")
    print(f"backend          : {backend_label(r)}")
    print(f"skfuzzy compute(): {r.skfuzzy_s * 1e6:10.1f} us/call  ({r.reference_calls} calls)")
    print(f"mts engine       : {r.engine_s * 1e6:10.2f} us/call  (best of 5 x {r.calls} calls)")
    print(f"ratio            : {r.ratio:10.0f} x")
    print(
        f"max |difference| : {r.max_diff:10.3g}  over {r.checked} inputs, up to 10 % beyond each range "
        f"({r.no_fire} no-fire cases flagged, where compute() gives no output)"
    )


def cmd_bench(a: argparse.Namespace) -> int:
    for opt, v, least in (
        ("--calls", a.calls, 1),
        ("--reference-calls", a.reference_calls, 1),
        ("--check", a.check, 0),
    ):
        if v < least:
            raise UsageError(f"{opt} must be >= {least}, got {v}")
    path = _resolve(a.rulebase)
    model = _load(path)
    cs = model.control_system(_points(path, "skfuzzy", a.points))
    r = bench_system(
        cs,
        model.input_names,
        [v.lo for v in model.inputs],
        [v.hi for v in model.inputs],
        calls=a.calls,
        reference_calls=a.reference_calls,
        check=a.check,
        seed=a.seed,
        backend=a.backend,
    )
    print_bench(f"{path} ({len(model.inputs)} inputs, {len(model.rules)} rules)", r)
    return 0


def cmd_surface(a: argparse.Namespace) -> int:
    from mts_core.fuzzy import evaluator
    from mts_core.fuzzy.surface import plot_surface, surface

    path = _resolve(a.rulebase)
    model = _load(path)
    ev = evaluator(model, a.semantics, _points(path, a.semantics, a.points))
    try:
        s = surface(model, ev.evaluate, a.x, a.y, a.grid)
    except ValueError as e:
        raise UsageError(f"{path}: {e}") from None
    plot_surface(model, s, a.out)
    print(f"wrote {a.out}")
    return 0


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(
        prog="mts fuzzy", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = p.add_subparsers(dest="verb", required=True)

    def common(sp: argparse.ArgumentParser, semantics: bool = True) -> None:
        sp.add_argument(
            "rulebase",
            help="project YAML or MATLAB .fis: a path, or the bare name of a rule base mts_core ships "
            "(fuzzy4 -> mts_core/data/fuzzy4.yaml)",
        )
        if semantics:
            sp.add_argument(
                "--semantics",
                choices=("skfuzzy", "matlab"),
                default="skfuzzy",
                help="skfuzzy: ControlSystemSimulation.compute(); matlab: evalfis (default skfuzzy)",
            )
        sp.add_argument(
            "--points",
            type=int,
            default=None,
            help=f"universe samples: .fis under skfuzzy, every universe (default {FIS_SKFUZZY_POINTS}); "
            "matlab, NumSamplePoints (default 101); YAML, overrides its universes",
        )

    e = sub.add_parser("eval", help="evaluate rows of a CSV, print one column per output")
    common(e)
    e.add_argument(
        "--csv",
        required=True,
        help="input CSV with a header row of input names ('-' = stdin); "
        "values in the rule base's physical units (YAML: SI, e.g. m/s, m/s^2)",
    )
    e.add_argument("--flags", action="store_true", help="add a no_rule_fired column (1 = no rule fired)")
    b = sub.add_parser(
        "bench", help="per-call time of the engine and of skfuzzy compute(), ratio, max difference"
    )
    common(b, semantics=False)
    b.add_argument("--calls", type=int, default=20000, help="engine calls timed (default 20000)")
    b.add_argument("--reference-calls", type=int, default=500, help="skfuzzy compute() calls (default 500)")
    b.add_argument(
        "--check",
        type=int,
        default=10000,
        help="extra random inputs compared with compute() (array mode) for the max difference (default 10000)",
    )
    b.add_argument(
        "--backend",
        choices=("auto", "numba", "python"),
        default="auto",
        help="engine backend: auto = numba if it imports, else python (default auto)",
    )
    b.add_argument("--seed", type=int, default=0, help="random input seed (default 0)")
    s = sub.add_parser("surface", help="plot the control surface (the paper's Fig. 12)")
    common(s)
    s.add_argument("--out", required=True, help="output image (png, svg, pdf)")
    s.add_argument("--x", help="input on the x axis (default: the first)")
    s.add_argument("--y", help="input on the y axis (default: the second); other inputs are held at 0")
    s.add_argument("--grid", type=int, default=41, help="grid points per axis (default 41)")
    a = p.parse_args(argv)
    if a.points is not None and a.points < 2:
        p.error(f"--points must be >= 2, got {a.points}")
    from mts_core.fuzzy import EngineError, ModelError

    run = {"eval": cmd_eval, "bench": cmd_bench, "surface": cmd_surface}[a.verb]
    return guarded(
        f"fuzzy {a.verb}", lambda: run(a), usage=(ModelError, EngineError, FileNotFoundError, OSError)
    )
