"""The result store of a batch: one ``<run_hash>.json`` per finished run, written atomically
the moment it arrives and read back instead of running it again (``--resume``); and the
batch directory that holds it (:func:`batch_dir`: new, or the one to resume)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from mts_core.experiment import Experiment

STORE_VERSION = 7  # 2: single-sheet runs last until the tail leaves the nip; true_whole_* metrics;
# 3: line_table*; 4: the error's mechanisms (true_stall_fraction, _start_share, _turn_share, _mean_share);
# 5: the fused estimate's driving-shaft harmonic and the run-out feed-forward's step (the same
# inputs give other figures: a result stored before is not reused); 6: the fused fit's
# driven-roller inertia and the controller's creep started from its running mean; 7: the nip
# force's extremes over the whole sheet (true_nip_force_min_n, _max_n)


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


def batch_dir(kind: str, out: Path | None, overwrite: bool, resume: bool, argv: list[str]) -> Path:
    """The batch directory: new (as run_dir: an existing one is refused unless --overwrite),
    or with ``resume`` the one an earlier batch of this verb left (its batch.json)."""
    import datetime as _dt

    from mts_bringup.errors import UsageError
    from mts_bringup.outputs import run_dir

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
