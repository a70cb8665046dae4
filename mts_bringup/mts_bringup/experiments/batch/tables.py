"""A batch's table: one row per run, as CSV (what a person reads) and Parquet (typed, full
precision)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any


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
