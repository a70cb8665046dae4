"""Batches of core experiments (mts_core.experiment): on every core, or on a Dask cluster.

``run_batch(experiments)`` runs each :class:`~mts_core.experiment.Experiment` through the
core-only loop (the same stage objects as the graph) and returns their metrics in the order given, each row keyed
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
.cache/numba), so a worker loads the fuzzy kernels and the plant step compiled by the first instead of
compiling them again.

The package, by job: :mod:`.store` (the result files), :mod:`.executors` (process pool,
Dask, the numba cache), :mod:`.graph_check` (the graph engine and the core-vs-graph check),
:mod:`.options` (a batch verb's options and directory), :mod:`.tables` (CSV and Parquet);
this module composes them into :func:`run_batch`.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from mts_core.experiment import Experiment, labelled

from mts_bringup.errors import BatchInterrupted  # defined with the verbs' other errors
from mts_bringup.experiments.batch.executors import numba_cache_dir, on_dask, on_pool
from mts_bringup.experiments.batch.graph_check import graph_metrics
from mts_bringup.experiments.batch.store import load_result, save_result

ENGINES = ("core", "graph")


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
                rows[i] = {**labelled(exp.extra, m), "run_hash": key}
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
                    arrived(i, {**labelled(experiments[i].extra, row), "run_hash": keys[i]})
            elif cluster:
                on_dask(cluster, experiments, todo, config_file, arrived)
            else:
                on_pool(workers, experiments, todo, config_file, arrived)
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
