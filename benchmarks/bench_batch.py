"""Batch experiments: one core run before/after, sweep engines, Monte Carlo, cluster scaling.

  ./mts test --fast ... is not this; run it in the venv with the workspace sourced:
  python benchmarks/bench_batch.py speed [--baseline REF]   # one 5 s core run: REF's core vs this tree
  python benchmarks/bench_batch.py sweep                    # 16-condition open-loop sweep, core vs graph
  python benchmarks/bench_batch.py mc [--runs 1000]         # closed-loop Monte Carlo wall (local pool)
  python benchmarks/bench_batch.py scaling [--runs 40]      # local Dask cluster: 2 workers vs 1
  python benchmarks/bench_batch.py all                      # all four, one table

speed: the same experiments (pi and fuzzy4, ideal and testbed profiles, 5 s, rigid sheet) in
a fresh process for each tree (REF's src/mts_core exported by git archive, default main),
the median of 3 CPU and wall times per run, and the largest difference of any metric.
sweep: `mts sweep` with --engine core and --engine graph as subprocesses (wall, including
start-up), per condition the difference of the plant's true slip, and the core sweep again
with --resume (every result reused) as a fraction of its first run. mc: fuzzy4 over the
Monte Carlo set (mts_core.montecarlo) with --runs samples, test-bed profile, a whole sheet
each, rigid sheet, on the local pool (one worker per core), and the wall 10,000 runs take
at that rate (issue 29: at most 5 min). scaling: the same N runs on a Dask LocalCluster of 1 and
of 2 worker processes (cluster start-up excluded), throughput ratio (ideal 2).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mts_core.data import data_dir

WS = Path(__file__).resolve().parents[1]

SPEED_CHILD = r"""
import json, sys, time
sys.path.insert(0, sys.argv[1])
from mts_core.experiment import Experiment, run_experiment
cfg = sys.argv[2]
out = {}
for c in ("pi", "fuzzy4"):
    for prof in ("ideal", "testbed"):
        e = Experiment(controller=c, seconds=5.0, profile=prof)
        run_experiment(e, cfg)  # warm: imports, numba cache
        cpu, wall = [], []
        for _ in range(3):
            t, w = time.process_time(), time.perf_counter()
            m = run_experiment(e, cfg)
            cpu.append(time.process_time() - t); wall.append(time.perf_counter() - w)
        out[f"{c}/{prof}"] = {"cpu": sorted(cpu)[1], "wall": sorted(wall)[1], "metrics": m}
print(json.dumps(out))
"""


def speed(baseline: str) -> list[tuple[str, str, str]]:
    cfg = str(data_dir() / "plant.yaml")
    with tempfile.TemporaryDirectory() as d:
        arc = subprocess.run(["git", "-C", str(WS), "archive", baseline, "src/mts_core", "mts_bringup/config"],
                             capture_output=True, check=True).stdout  # fmt: skip
        subprocess.run(["tar", "-x", "-C", d], input=arc, check=True)
        res = {}
        for name, src in ((baseline, Path(d) / "src" / "mts_core"), ("this tree", WS / "src" / "mts_core")):
            p = subprocess.run([sys.executable, "-c", SPEED_CHILD, str(src), cfg], capture_output=True,
                               text=True, check=True)  # fmt: skip
            res[name] = json.loads(p.stdout.strip().splitlines()[-1])
    rows = []
    for case in res["this tree"]:
        a, b = res[baseline][case], res["this tree"][case]
        diff = max(
            (abs(float(a["metrics"][k]) - float(b["metrics"][k])) for k in a["metrics"]
             if isinstance(a["metrics"][k], float) and a["metrics"][k] == a["metrics"][k]),
            default=0.0,
        )  # fmt: skip
        rows.append((
            f"one 5 s run, {case}",
            f"{baseline}: {a['cpu']:.3f} s CPU ({a['wall']:.3f} wall)",
            f"now: {b['cpu']:.3f} s CPU ({b['wall']:.3f} wall), x{a['cpu'] / b['cpu']:.2f}, max |metric diff| {diff:.1e}",
        ))  # fmt: skip
    return rows


def mts(*args: str) -> float:
    t = time.monotonic()
    p = subprocess.run(
        [sys.executable, "-m", "mts_bringup.cli", *args], capture_output=True, text=True, cwd=WS
    )
    if p.returncode != 0:
        raise SystemExit(f"mts {' '.join(args)} failed: {p.stderr[-2000:]}")
    return time.monotonic() - t


def sweep() -> list[tuple[str, str, str]]:
    with tempfile.TemporaryDirectory() as d:
        walls, rows = {}, {}
        for engine in ("core", "graph"):
            walls[engine] = mts("sweep", "--engine", engine, "--out", f"{d}/{engine}")
            rows[engine] = list(csv.DictReader(open(f"{d}/{engine}/results.csv")))
        walls["resume"] = mts("sweep", "--engine", "core", "--out", f"{d}/core", "--resume")
    diffs = [
        abs(float(a["true_slip_mps"]) - float(b["true_slip_mps"]))
        for a, b in zip(rows["core"], rows["graph"], strict=True)
    ]
    return [
        ("16-condition open-loop sweep", f"core: {walls['core']:.1f} s wall (target <= 10 s)",
         f"graph: {walls['graph']:.1f} s wall; true slip agrees per condition within {max(diffs):.1e} m/s "
         f"({sum(x <= 1e-6 for x in diffs)}/16 within 1e-6)"),
        ("the same sweep --resume (all 16 stored)", f"core, run: {walls['core']:.1f} s wall",
         f"resumed: {walls['resume']:.1f} s wall, x{walls['resume'] / walls['core']:.2f} of the run (start-up included)"),
    ]  # fmt: skip


def _mc_set(n: int, root: int = 0) -> list:
    from mts_core.experiment import Experiment
    from mts_core.montecarlo import monte_carlo_set

    # issue 29's set: fuzzy4 on the test-bed profile, a whole sheet each (seconds 0: until the
    # tail leaves the nip), rigid sheet
    return monte_carlo_set(n, root, Experiment(controller="fuzzy4", profile="testbed", sheet_model="rigid"))


def mc(runs: int) -> list[tuple[str, str, str]]:
    from mts_bringup.experiments.batch import run_batch

    cfg = str(data_dir() / "plant.yaml")
    exps = _mc_set(runs)
    t = time.monotonic()
    rows = run_batch(exps, cfg, label=f"mc {runs}")
    wall = time.monotonic() - t
    ok = sum(bool(r.get("completed")) for r in rows)
    return [(f"{runs}-run closed-loop Monte Carlo (fuzzy4, test-bed, a whole sheet each, rigid)",
             f"local pool, {os.cpu_count()} workers: {wall:.1f} s wall, {runs / wall:.2f} runs/s",
             f"10,000 runs at that rate: {10000 * wall / runs:.0f} s (issue 29's target <= 300 s); "
             f"{ok}/{runs} completed")]  # fmt: skip


def scaling(runs: int) -> list[tuple[str, str, str]]:
    from distributed import Client, LocalCluster
    from mts_bringup.experiments.batch.executors import _one, numba_cache_dir

    numba_cache_dir()
    cfg = str(data_dir() / "plant.yaml")
    exps = _mc_set(runs, root=1)
    rate = {}
    for n in (1, 2):
        with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                          silence_logs=40) as cl, Client(cl) as client:  # fmt: skip
            client.gather(client.map(_one, exps[:n], [cfg] * n, pure=False))  # warm the workers
            t = time.monotonic()
            client.gather(client.map(_one, exps, [cfg] * runs, pure=False))
            rate[n] = runs / (time.monotonic() - t)
    s = rate[2] / rate[1]
    return [(f"local Dask cluster, {runs} runs", f"1 worker: {rate[1]:.2f} runs/s",
             f"2 workers: {rate[2]:.2f} runs/s, scaling x{s:.2f} (target >= 1.6)")]  # fmt: skip


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("what", choices=["speed", "sweep", "mc", "scaling", "all"])
    p.add_argument("--baseline", default="main", help="git ref of the 'before' core (speed)")
    p.add_argument("--runs", type=int, default=0, help="runs (mc: 1000, scaling: 40)")
    ns = p.parse_args()
    rows: list[tuple[str, str, str]] = []
    if ns.what in ("speed", "all"):
        rows += speed(ns.baseline)
    if ns.what in ("sweep", "all"):
        rows += sweep()
    if ns.what in ("mc", "all"):
        rows += mc(ns.runs or 1000)
    if ns.what in ("scaling", "all"):
        rows += scaling(ns.runs or 40)
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    print(
        f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} (figures provisional when loaded)"
    )
    from mts_core import compiled

    print(f"core modules: {compiled.status()} (MTS_COMPILED=0: the interpreted source)")
    for a, b, c in rows:
        print(f"{a:<{w0}}  {b:<{w1}}  {c}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
