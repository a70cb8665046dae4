"""Fuzzy engine speed and the closed-loop controller comparison (one process, core only).

  python benchmarks/bench_fuzzy.py engine        # engine vs skfuzzy compute(): us/call, ratio, max |diff|
  python benchmarks/bench_fuzzy.py jit           # numba kernel start-up: cold compile vs cache load
  python benchmarks/bench_fuzzy.py closed-loop   # plant + encoders + estimator + each law, 0.7 N, 60 mm/s

engine: for each system -- the project rule bases fuzzy2 (2 inputs, 7 rules) and fuzzy4
(4 inputs, 12 rules), and ref21, a 2-input 21-rule reference system (7 x 3 terms, the size
behind the 7.7 ms compute() figure in shared/ENVIRONMENT.md) -- skfuzzy's compute() and the
engine are timed one input vector per call on the same random inputs (10 % beyond each
range), in the same run; the ratio is compute() / engine; the max |difference| is over the
timed inputs plus 10,000 more (compute() in array mode). The python column is the fallback
backend (used when numba is missing) on the same inputs.

jit: fresh processes with an empty numba cache (NUMBA_CACHE_DIR = a new temporary
directory): the first one compiles the kernels and writes the cache, the second loads it.
Reported: `import numba`, compile_control_system() (the kernel made ready inside it) and the
first evaluate() after it.

The closed loop: the rollers are spun up open loop to the target, then a sheet is fed; every
2 ms the plant is stepped with the commanded microstep rate, the encoder counts become
surface speeds (EncoderChannel), the line edges go through the estimator, and the controller
steps on the estimate (the same Controller the node runs). Metrics (mts_core.analysis.metrics)
use the true sheet speed from the feed until the last printed line passes the line sensors
(after that the estimator reports the sheet absent and every law holds the feedforward);
steady state is the last 40 % of that span; rise time is to 90 % of the target.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

WS = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(WS / "src" / "mts_core"))


def reference_21_rule_system(points: int = 201):  # type: ignore[no-untyped-def]
    """ref21: e (7 triangles NB..PB) x de (N Z P) -> u (7 triangles), 21 rules, a PD table.

    All universes numpy.linspace(-1, 1, points); AND min, centroid. Rule (i, j) -> output
    term clip(i + j - 1, 0, 6) (i: e term 0..6, j: de term 0..2).
    """
    import numpy as np
    import skfuzzy as fuzz
    import skfuzzy.control as ctrl

    u = np.linspace(-1.0, 1.0, points)
    e = ctrl.Antecedent(u, "e")
    de = ctrl.Antecedent(u, "de")
    out = ctrl.Consequent(u, "u")
    labels = ["NB", "NM", "NS", "Z", "PS", "PM", "PB"]
    h = 1.0 / 3.0
    for k, c in enumerate(np.linspace(-1.0, 1.0, 7)):
        e[labels[k]] = fuzz.trimf(u, [c - h, c, c + h])
        out[labels[k]] = fuzz.trimf(u, [c - h, c, c + h])
    de["N"] = fuzz.trapmf(u, [-1.0, -1.0, -0.5, 0.0])
    de["Z"] = fuzz.trimf(u, [-0.5, 0.0, 0.5])
    de["P"] = fuzz.trapmf(u, [0.0, 0.5, 1.0, 1.0])
    rules = [
        ctrl.Rule(e[labels[i]] & de[dj], out[labels[min(6, max(0, i + j - 1))]])
        for i in range(7)
        for j, dj in enumerate(("N", "Z", "P"))
    ]
    return ctrl.ControlSystem(rules)


def engine(calls: int, reference_calls: int, check: int) -> None:
    from mts_bringup.cli.fuzzy import _load, _resolve, backend_label, bench_system, print_bench

    systems = []
    for name in ("fuzzy2", "fuzzy4"):
        model = _load(_resolve(name))
        systems.append(
            (
                f"{name} ({len(model.inputs)} inputs, {len(model.rules)} rules)",
                model.control_system(),
                model.input_names,
                [v.lo for v in model.inputs],
                [v.hi for v in model.inputs],
            )
        )
    systems.append(
        ("ref21 (2 inputs, 21 rules, 7 x 3 terms)", reference_21_rule_system(), ["e", "de"], [-1, -1], [1, 1])
    )
    results = []
    for title, cs, names, lo, hi in systems:
        r = bench_system(
            cs, names, lo, hi, calls=calls, reference_calls=reference_calls, check=check, time_python=True
        )
        print_bench(title, r)
        print()
        results.append((title, r))
    print(f"engine backend: {backend_label(results[0][1])}; ratio = skfuzzy compute() / engine, same run")
    print(
        "| system | skfuzzy compute() (us/call) | engine (us/call) | ratio | python fallback (us/call) | ratio | max abs diff |"
    )
    print("|---|---|---|---|---|---|---|")
    for title, r in results:
        py = f"{r.python_s * 1e6:.2f} | {r.skfuzzy_s / r.python_s:.0f}x" if r.python_s else "- | -"
        print(
            f"| {title} | {r.skfuzzy_s * 1e6:.0f} | {r.engine_s * 1e6:.2f} | {r.ratio:.0f}x | {py} | {r.max_diff:.1e} |"
        )


_JIT_PROBE = """
import json, sys, time
t0 = time.perf_counter()
import numba
t_numba = time.perf_counter() - t0
from mts_bringup.cli.fuzzy import _load, _resolve
from mts_core.fuzzy import compile_control_system
res = {"import_numba_s": t_numba}
for name in sys.argv[1:]:
    m = _load(_resolve(name))
    cs = m.control_system()
    t0 = time.perf_counter()
    eng = compile_control_system(cs, m.input_names)
    t_comp = time.perf_counter() - t0
    x = [0.3 * v.hi for v in m.inputs]
    t0 = time.perf_counter()
    eng.evaluate(x)
    t_first = time.perf_counter() - t0
    res[name] = {"backend": eng.backend, "compile_s": t_comp, "kernel_s": eng.kernel_seconds, "first_s": t_first}
print(json.dumps(res))
"""


def jit() -> None:
    import json
    import os
    import subprocess
    import tempfile

    names = ["fuzzy2", "fuzzy4"]
    with tempfile.TemporaryDirectory(prefix="mts-numba-cache-") as cache:
        runs = []
        for label, extra in (
            ("cold (empty cache: compile)", {"NUMBA_CACHE_DIR": cache}),
            ("warm (cache written by the run above)", {"NUMBA_CACHE_DIR": cache}),
            ("python backend (MTS_FUZZY_BACKEND=python)", {"MTS_FUZZY_BACKEND": "python"}),
        ):
            env = dict(os.environ, **extra)
            t0 = time.perf_counter()
            out = subprocess.run(
                [sys.executable, "-W", "ignore", "-c", _JIT_PROBE, *names],
                env=env,
                check=True,
                capture_output=True,
                text=True,
            ).stdout
            runs.append((label, json.loads(out.strip().splitlines()[-1]), time.perf_counter() - t0))
    print(
        "numba kernel start-up, fresh process each row (fuzzy2 is compiled first, then fuzzy4 in the same process)"
    )
    print(
        "| process | import numba (s) | fuzzy2 compile_control_system (s) | of which kernel (s) | fuzzy4 compile_control_system (s) | of which kernel (s) | first evaluate() (us) | process wall (s) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for label, r, wall in runs:
        f2, f4 = r["fuzzy2"], r["fuzzy4"]
        print(
            f"| {label} | {r['import_numba_s']:.2f} | {f2['compile_s']:.2f} | {f2['kernel_s']:.2f} | "
            f"{f4['compile_s']:.2f} | {f4['kernel_s']:.2f} | {f2['first_s'] * 1e6:.0f} | {wall:.1f} |"
        )


def closed_loop(force: float, target: float, seconds: float, seed: int) -> None:
    import numpy as np
    from mts_core.analysis.metrics import step_metrics
    from mts_core.simulation.closed_loop import run_closed_loop

    rows = []
    for kind in ("open_loop", "pi", "fuzzy2", "fuzzy4"):
        t0 = time.perf_counter()
        r = run_closed_loop(kind, force, target, seconds, seed)
        wall = time.perf_counter() - t0
        m = step_metrics(np.array(r.t), np.array(r.sheet_speed), target)
        rows.append((kind, m, float(np.mean(r.command[-len(r.command) // 3 :])), wall, r.tail_on_feedforward))
    print(
        f"closed loop: N = {force} N, target {target * 1e3:.0f} mm/s, seed {seed}; from rest, metrics on the "
        f"true sheet speed over {rows[0][1].duration_s:.2f} s from the feed until the last line passes the "
        f"sensors (then {rows[0][4]:.2f} s more in the nip on the feedforward)"
    )
    print(
        "| controller | steady-state error (%) | rise time (s) | overshoot (%) | IAE (mm) | mean command (mm/s) |"
    )
    print("|---|---|---|---|---|---|")
    for kind, m, c, _, _ in rows:
        print(
            f"| {kind} | {m.steady_state_error_pct:+.3f} | {m.rise_time_s:.3f} | {m.overshoot_pct:.2f} | "
            f"{m.iae_m * 1e3:.3f} | {c * 1e3:.2f} |"
        )
    print(f"(wall time per run: {', '.join(f'{r[0]} {r[3]:.1f} s' for r in rows)})")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("what", choices=("engine", "jit", "closed-loop", "all"), nargs="?", default="all")
    p.add_argument("--calls", type=int, default=20000, help="engine calls timed per pass (default 20000)")
    p.add_argument(
        "--reference-calls", type=int, default=500, help="skfuzzy compute() calls timed (default 500)"
    )
    p.add_argument(
        "--check", type=int, default=10000, help="extra inputs compared with compute() (default 10000)"
    )
    p.add_argument("--force", type=float, default=0.7, help="nip normal force, N (default 0.7)")
    p.add_argument("--target", type=float, default=0.060, help="target sheet speed, m/s (default 0.060)")
    p.add_argument(
        "--seconds", type=float, default=5.5, help="simulated seconds after the feed (default 5.5)"
    )
    p.add_argument("--seed", type=int, default=0, help="plant seed (default 0)")
    a = p.parse_args()
    if a.what in ("engine", "all"):
        engine(a.calls, a.reference_calls, a.check)
        print()
    if a.what in ("jit", "all"):
        jit()
        print()
    if a.what in ("closed-loop", "all"):
        closed_loop(a.force, a.target, a.seconds, a.seed)
    return 0


if __name__ == "__main__":
    sys.exit(main())
