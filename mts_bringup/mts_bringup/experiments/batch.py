"""Batches of core experiments (mts_core.experiment): on every core, or on a Dask cluster.

``run_batch(experiments)`` runs each :class:`~mts_core.experiment.Experiment` through the
core-only, graph-equivalent loop and returns their metrics in the order given, each row keyed
by the hash of its inputs and of the files they read (``run_hash``). Executors (docs/batch.md):

* local (default): a process pool, one worker per core (``workers=1``: in this process);
* ``cluster="local:N"``: a Dask LocalCluster of N single-threaded worker processes, started
  and stopped here;
* ``cluster="tcp://host:8786"``: an existing Dask distributed scheduler. Its workers must
  import mts_core and see the same workspace paths (the plant config, the look-up table and
  the rule bases are read by path).

With ``store`` (a directory) every result is written there as ``<run_hash>.json`` the moment
it arrives (atomically: a temporary file renamed into place), and a result already there is
reused instead of run again: a batch killed or interrupted loses only the runs that had not
finished, and the same batch again (``--resume``) runs only those. Ctrl-C stops the batch,
keeps what finished and raises :class:`BatchInterrupted`.

``engine="graph"`` runs every experiment instead as a recorded lockstep graph run (the same
nodes as ``mts launch sim``, a bag under ``runs/<run_hash>/``), one after another, and reduces
its bag to the same metrics (:func:`graph_metrics`): the check that what the core says
holds on the graph. Its results are stored under their own keys (``<run_hash>-graph``).

Every process of a batch uses one numba cache (NUMBA_CACHE_DIR, default the workspace's
.cache/numba), so a worker loads the fuzzy kernels compiled by the first instead of
compiling them again.
"""

from __future__ import annotations

import atexit
import json
import math
import os
import signal
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from mts_core.experiment import Experiment, run_experiment

from mts_bringup.experiments.common import BatchInterrupted  # defined with the verbs' other errors

STORE_VERSION = 1


def numba_cache_dir() -> str:
    """The numba cache every worker of a batch shares (set in os.environ for the workers)."""
    d = os.environ.get("NUMBA_CACHE_DIR")
    if not d:
        from mts_bringup.graph import workspace_root

        ws = workspace_root()
        if ws is not None and os.access(ws, os.W_OK):
            d = str(ws / ".cache" / "numba")
        else:
            d = str(Path.home() / ".cache" / "mts" / "numba")
        os.environ["NUMBA_CACHE_DIR"] = d
    Path(d).mkdir(parents=True, exist_ok=True)
    return d


ENGINES = ("core", "graph")


def plant_file_for(exp: Experiment, config_file: str | None, out: Path) -> Path:
    """The plant config of ``exp`` as a file the graph's plant reads: ``config_file`` (the
    shipped plant.yaml by default) with the experiment's dotted overrides set in it."""
    from mts_core.data import data_file
    from mts_core.plant import load_plant_config
    from mts_core.plant.config import plant_yaml_with

    base = Path(config_file) if config_file else data_file("plant.yaml")
    overrides = {str(k): v for k, v in exp.plant}
    load_plant_config(str(base), overrides)  # refuses what the core's loader refuses
    out.mkdir(parents=True, exist_ok=True)
    written = out / "plant.yaml"
    written.write_text(plant_yaml_with(base.read_text(encoding="utf-8"), overrides), encoding="utf-8")
    return written


def graph_metrics(exp: Experiment, config_file: str | None, out: Path) -> dict[str, Any]:
    """``exp`` as a recorded lockstep graph run under ``out`` (its bag in out/bag), reduced to
    the metrics the core engine reports for it (mts_core.experiment.metrics_of's names)."""
    from mts_core.analysis.report import steady_truth, summarize
    from mts_core.analysis.series import load_run

    from mts_bringup.experiments.common import run_recorded

    args = {
        "controller": exp.controller,
        "target_speed": repr(float(exp.target)),
        "normal_force": repr(float(exp.normal_force)),
        "seed": str(int(exp.seed)),
        "profile": exp.profile,
        "scenario": exp.scenario,
        "sheet_model": exp.sheet_model,
        "sample_period": repr(float(exp.period)),
    }
    overrides: dict[str, dict[str, Any]] = {
        "sim_plant": {"config_file": str(plant_file_for(exp, config_file, out))}
    }
    if exp.controller_params:
        overrides["fuzzy_controller"] = {
            k: (v.item() if hasattr(v, "item") else v) for k, v in exp.controller_params
        }
    est: dict[str, Any] = {}
    if exp.estimator:
        est["method"] = exp.estimator
    if exp.table:
        est["lut_file"] = str(exp.table)
    else:  # as the core: the estimator reads this sheet's own line positions (seeded pattern)
        from mts_core.estimation.lut import LineTable, save_lut
        from mts_core.plant import Plant, load_plant_config

        plant = Plant(load_plant_config(overrides["sim_plant"]["config_file"]), seed=exp.seed)
        save_lut(
            LineTable.from_pattern(plant.lines), out / "lut.csv", f"the pattern of plant seed {exp.seed}"
        )
        est["lut_file"] = str(out / "lut.csv")
    if est:
        overrides["line_velocity_estimator"] = est
    res = run_recorded(out, args, overrides=overrides, sim_seconds=exp.seconds or None, settle_after=0.0)
    run = load_run(res.bag)
    if exp.seconds:  # as the core: its samples end at exactly this simulated time
        run = run.until(exp.seconds)
    summ = summarize(run, res.bag, target=exp.target, steady_fraction=exp.steady_fraction)
    true_slip, true_slip_pct = steady_truth(run)
    row = {k: (math.nan if v is None else v) for k, v in summ.items() if k not in ("bag", "controller")}
    row.update(
        true_slip_mps=true_slip, true_slip_pct=true_slip_pct, completed=bool(res.completed), bag=str(res.bag)
    )
    return row


VERIFY_FIGURES = ("true_steady_rms_pct", "true_steady_pp_pct", "true_slip_mps", "slip_mps")


def verify_on_graph(
    experiments: Sequence[Experiment],
    rows: Sequence[dict[str, Any]],
    n: int,
    out: Path,
    config_file: str | None = None,
    key: str = "true_steady_rms_pct",
) -> list[dict[str, Any]]:
    """The ``n`` most interesting core results again as recorded graph runs: best and worst
    by ``key`` in turn (best, worst, second best, ...); per point the core and graph figures
    and their difference. ``rows[i]`` is the core result of ``experiments[i]``; the runs go
    under ``out/runs``, the table to ``out/verify.csv``."""
    order = sorted(range(len(rows)), key=lambda i: float(rows[i].get(key, math.inf)))
    picks: list[int] = []
    lo, hi = 0, len(order) - 1
    while len(picks) < min(n, len(order)):
        if len(picks) % 2 == 0:
            picks.append(order[lo])
            lo += 1
        else:
            picks.append(order[hi])
            hi -= 1
    report = []
    for i in picks:
        exp, core = experiments[i], rows[i]
        run_key = exp.key(config_file) + "-graph"
        graph = graph_metrics(exp, config_file, out / "runs" / run_key)
        row: dict[str, Any] = {**exp.extra, "run_hash": run_key, "bag": graph["bag"]}
        for f in VERIFY_FIGURES:
            c, g = float(core.get(f, math.nan)), float(graph.get(f, math.nan))
            row.update({f"{f}_core": c, f"{f}_graph": g, f"{f}_diff": g - c})
        report.append(row)
        print(
            f"verify {run_key[:12]}: steady RMS core {row['true_steady_rms_pct_core']:.4f} %, graph "
            f"{row['true_steady_rms_pct_graph']:.4f} %; true slip core - graph "
            f"{-row['true_slip_mps_diff']:.1e} m/s",
            flush=True,
        )
    if report:
        write_table(report, list(report[0]), out / "verify")
    return report


def _one(exp: Experiment, config_file: str | None) -> dict[str, Any]:
    row = run_experiment(exp, config_file)
    row["run_hash"] = exp.key(config_file)
    return row


def _ignore_sigint() -> None:
    # the batch's own process handles Ctrl-C (the terminal sends it to the whole group)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


# ----------------------------------------------------------------------- the result store
def _result_path(store: Path, key: str) -> Path:
    return store / f"{key}.json"


def load_result(store: Path, key: str) -> dict[str, Any] | None:
    """The stored metrics of run ``key``, None when absent or unreadable (then it runs again)."""
    p = _result_path(store, key)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("version") != STORE_VERSION or data.get("key") != key:
        return None
    metrics = data.get("metrics")
    return metrics if isinstance(metrics, dict) else None


def save_result(store: Path, exp: Experiment, key: str, metrics: dict[str, Any]) -> None:
    """Write one result atomically: a reader sees the whole file or none."""
    labels = set(exp.extra)
    data = {
        "version": STORE_VERSION,
        "key": key,
        "inputs": exp.inputs(),
        "metrics": {k: v for k, v in metrics.items() if k not in labels and k != "run_hash"},
    }
    final = _result_path(store, key)
    tmp = final.with_name(f".{final.name}.{os.getpid()}.tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(data, f, allow_nan=True)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, final)


# ------------------------------------------------------------------------------ the batch
def run_batch(
    experiments: Sequence[Experiment],
    config_file: str | None = None,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    store: Path | None = None,
    cluster: str | None = None,
    label: str | None = None,
    engine: str = "core",
    runs_dir: Path | None = None,
) -> list[dict[str, Any]]:
    """Metrics of every experiment, in order (each with ``run_hash``).

    ``progress(done, total)`` after each result; ``label``: show a progress bar (tqdm: rate
    and ETA, one step per run) on stderr under that name. ``store``: the result directory
    (created; what it holds for these experiments is reused). ``cluster``: None (local
    pool), ``local:N`` or a Dask scheduler address. ``workers``: local pool size (default
    one per core). ``engine="graph"``: each a recorded graph run under ``runs_dir``, in turn
    (``cluster`` and ``workers`` do not apply)."""
    if engine not in ENGINES:
        raise ValueError(f"engine {engine!r} is not one of {ENGINES}")
    if engine == "graph" and runs_dir is None:
        raise ValueError("the graph engine needs runs_dir (where each run's bag goes)")
    n = len(experiments)
    keys = [exp.key(config_file) + ("-graph" if engine == "graph" else "") for exp in experiments]
    rows: list[dict[str, Any] | None] = [None] * n
    if store is not None:
        store.mkdir(parents=True, exist_ok=True)
        for i, (exp, key) in enumerate(zip(experiments, keys, strict=True)):
            m = load_result(store, key)
            if m is not None:
                rows[i] = {**exp.extra, **m, "run_hash": key}
    todo = [i for i in range(n) if rows[i] is None]
    bar = _bar(label, n, n - len(todo)) if label else None
    done = n - len(todo)

    def arrived(i: int, row: dict[str, Any]) -> None:
        nonlocal done
        if store is not None:
            save_result(store, experiments[i], keys[i], row)
        rows[i] = row
        done += 1
        if bar is not None:
            bar.update(1)
        if progress is not None:
            progress(done, n)

    try:
        if todo:
            numba_cache_dir()
            if engine == "graph":
                assert runs_dir is not None
                for i in todo:
                    row = graph_metrics(experiments[i], config_file, runs_dir / keys[i])
                    arrived(i, {**experiments[i].extra, **row, "run_hash": keys[i]})
            elif cluster:
                _on_dask(cluster, experiments, todo, config_file, arrived)
            else:
                _on_pool(workers, experiments, todo, config_file, arrived)
    except KeyboardInterrupt:
        if bar is not None:
            bar.close()
        raise BatchInterrupted(done, n, store) from None
    if bar is not None:
        bar.close()
    return [r for r in rows if r is not None]


def _bar(label: str, total: int, initial: int) -> Any:
    from tqdm import tqdm

    return tqdm(
        total=total,
        initial=initial,
        desc=label,
        unit="run",
        file=sys.stderr,
        dynamic_ncols=True,
        smoothing=0.1,
        mininterval=0.2,
    )


def _on_pool(
    workers: int | None,
    experiments: Sequence[Experiment],
    todo: list[int],
    config_file: str | None,
    arrived: Callable[[int, dict[str, Any]], None],
) -> None:
    workers = max(1, min(workers or (os.cpu_count() or 1), len(todo)))
    if workers == 1:
        for i in todo:
            arrived(i, _one(experiments[i], config_file))
        return
    pool = _POOLS.get(workers)
    if pool is None:
        pool = _POOLS[workers] = ProcessPoolExecutor(max_workers=workers, initializer=_ignore_sigint)
    ok = False
    try:
        futures = {pool.submit(_one, experiments[i], config_file): i for i in todo}
        for fut in as_completed(futures):
            arrived(futures[fut], fut.result())
        ok = True
    finally:
        if not ok:
            # Ctrl-C or a failed run: drop what has not started (the runs under way end in
            # well under a second) and the pool with it
            del _POOLS[workers]
            pool.shutdown(wait=True, cancel_futures=True)


# one pool per size, kept for the next batch of this process (mts tune runs one per trial:
# the workers' start-up and imports are paid once)
_POOLS: dict[int, ProcessPoolExecutor] = {}


@atexit.register
def _close_pools() -> None:
    for pool in _POOLS.values():
        pool.shutdown(wait=True, cancel_futures=True)
    _POOLS.clear()


def parse_cluster(text: str) -> str:
    """An argparse ``type`` for --cluster: ``local:N`` (N >= 1) or a scheduler address."""
    import argparse

    if text.startswith("local:"):
        try:
            k = int(text[6:])
        except ValueError:
            k = 0
        if not 1 <= k <= 256:
            raise argparse.ArgumentTypeError(f"--cluster {text}: local:N needs N workers in [1, 256]")
        return text
    if not text or any(c.isspace() for c in text):
        raise argparse.ArgumentTypeError(
            f"--cluster {text!r}: give local:N or a Dask scheduler address (tcp://host:8786)"
        )
    return text


def _on_dask(
    cluster: str,
    experiments: Sequence[Experiment],
    todo: list[int],
    config_file: str | None,
    arrived: Callable[[int, dict[str, Any]], None],
) -> None:
    from distributed import Client, LocalCluster
    from distributed import as_completed as dask_completed

    local = None
    if cluster.startswith("local:"):
        # workers inherit this environment (NUMBA_CACHE_DIR among it)
        local = LocalCluster(
            n_workers=int(cluster[6:]),
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=40,
        )
        client = Client(local)
    else:
        try:
            client = Client(cluster, timeout=10)
        except (OSError, TimeoutError, ValueError) as e:
            from mts_bringup.experiments.common import RunFailed

            raise RunFailed(f"cannot reach the Dask scheduler at {cluster}: {e}") from None
    try:
        futures = client.map(
            _one,
            [experiments[i] for i in todo],
            [config_file] * len(todo),
            key=[f"mts-run-{experiments[i].key(config_file)}-{i}" for i in todo],
            pure=False,
        )
        index = {f.key: i for f, i in zip(futures, todo, strict=True)}
        try:
            for fut in dask_completed(futures):
                arrived(index[fut.key], fut.result())
        finally:
            client.cancel(futures)
    finally:
        client.close()
        if local is not None:
            local.close()


def add_batch_options(parser: Any, resume: bool = True) -> None:
    """--cluster, --workers (and --resume) of a batch verb."""
    from mts_bringup.experiments.options import number

    parser.add_argument(
        "--cluster",
        type=parse_cluster,
        default=None,
        metavar="ADDRESS",
        help="run the batch on a Dask cluster: local:N starts N worker processes here; "
        "tcp://host:8786 an existing scheduler (default: a process pool on every core)",
    )
    parser.add_argument(
        "--workers",
        type=number("workers", 1, 256, integer=True),
        default=None,
        help="local pool: processes (default: one per core)",
    )
    parser.add_argument(
        "--engine",
        default="core",
        choices=ENGINES,
        help="core (default): every run through the core-only loop, on every core or a cluster; "
        "graph: every run a recorded lockstep graph run (runs/<run_hash>/bag), one after another",
    )
    if resume:
        parser.add_argument(
            "--resume",
            action="store_true",
            help="continue the batch in --out: reuse every result stored there, run the rest",
        )


def batch_dir(kind: str, out: Path | None, overwrite: bool, resume: bool, argv: list[str]) -> Path:
    """The batch directory: new (as run_dir: an existing one is refused unless --overwrite),
    or with ``resume`` the one an earlier batch of this verb left (its batch.json)."""
    import datetime as _dt

    from mts_bringup.experiments.common import UsageError, run_dir

    if resume:
        if out is None:
            raise UsageError("--resume needs --out DIR: the batch directory to continue")
        if overwrite:
            raise UsageError("--resume and --overwrite exclude each other")
        try:
            meta = json.loads((out / "batch.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            raise UsageError(f"--out {out}: holds no batch to resume (no readable batch.json)") from None
        if meta.get("verb") != kind:
            raise UsageError(f"--out {out}: holds an mts {meta.get('verb')} batch, not mts {kind}")
        return out
    path = run_dir(kind, out, overwrite)
    meta = {"verb": kind, "argv": argv, "started": _dt.datetime.now().isoformat(timespec="seconds")}
    (path / "batch.json").write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    return path


def write_table(rows: Sequence[dict[str, Any]], columns: Sequence[str], stem: Path) -> list[Path]:
    """One row per run as ``stem.csv`` (floats to 6 significant digits, as every results.csv)
    and ``stem.parquet`` (full precision, typed columns)."""
    import csv

    import pyarrow as pa
    import pyarrow.parquet as pq

    csv_path, pq_path = stem.with_suffix(".csv"), stem.with_suffix(".parquet")
    with open(csv_path, "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=list(columns), extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    data: dict[str, list[Any]] = {}
    for c in columns:
        vals = [r.get(c) for r in rows]
        if any(isinstance(v, float) for v in vals) and all(
            v is None or isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals
        ):
            vals = [math.nan if v is None else float(v) for v in vals]
        elif any(isinstance(v, str) for v in vals):
            vals = [None if v is None else str(v) for v in vals]
        data[c] = vals
    pq.write_table(pa.table(data), pq_path)
    return [csv_path, pq_path]
