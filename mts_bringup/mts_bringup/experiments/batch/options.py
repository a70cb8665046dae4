"""A batch verb's command line: --cluster, --workers, --engine, --resume, and its batch
directory (new, or the one to resume)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from mts_bringup.experiments.batch import ENGINES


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
