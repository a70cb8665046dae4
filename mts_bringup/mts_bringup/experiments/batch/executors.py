"""Where a batch's core runs execute: a local process pool (kept for the next batch of this
process) or a Dask cluster (``local:N`` started here, or a scheduler's address), every
process on one numba cache."""

from __future__ import annotations

import atexit
import os
import signal
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from mts_core.experiment import Experiment, run_experiment


def numba_cache_dir() -> str:
    """The numba cache every worker of a batch shares (set in os.environ for the workers)."""
    d = os.environ.get("NUMBA_CACHE_DIR")
    if not d:
        from mts_bringup.graph.files import workspace_root

        ws = workspace_root()
        if ws is not None and os.access(ws, os.W_OK):
            d = str(ws / ".cache" / "numba")
        else:
            d = str(Path.home() / ".cache" / "mts" / "numba")
        os.environ["NUMBA_CACHE_DIR"] = d
    Path(d).mkdir(parents=True, exist_ok=True)
    return d


def _one(exp: Experiment, config_file: str | None) -> dict[str, Any]:
    row = run_experiment(exp, config_file)
    row["run_hash"] = exp.key(config_file)
    return row


def _ignore_sigint() -> None:
    # the batch's own process handles Ctrl-C (the terminal sends it to the whole group)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def on_pool(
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


def on_dask(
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
            from mts_bringup.errors import RunFailed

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
