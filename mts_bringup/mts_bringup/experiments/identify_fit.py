"""``mts identify fit DIR_OR_BAG... --out DIR``: the twin of a rig from its identification bags.

Reads only what a rig's bag holds (docs/identification.md). Writes DIR/plant.yaml (complete,
test-bed profile, every verb's --plant reads it), DIR/fit.csv, DIR/validation.csv and
DIR/report.html. Nothing is written unless the fit succeeds: a bag without the protocol's
topics or segments, or a base config that does not load, exits 2; a fit that fails (does not
converge, a value outside its physical range) exits 1.
"""

from __future__ import annotations

import base64
import csv
import io
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

from mts_bringup.errors import RunFailed, UsageError
from mts_bringup.experiments.options import Options
from mts_bringup.outputs import fresh_output

FIT_ENTRIES = ("plant.yaml", "fit.csv", "report.html", "validation.csv")


def bag_of(path: Path) -> Path:
    if not path.exists():
        raise UsageError(f"{path}: no such file or directory")
    if path.is_dir() and (path / "bag").is_dir():
        return path / "bag"
    return path


def run(ns: Options) -> int:
    from mts_core.identification.fit import FitError, fit
    from mts_core.identification.recording import RecordingError, from_bag, holdout_indices, merge
    from mts_core.identification.twin_config import (
        fitted_overrides,
        load_base,
        plant_yaml,
        replay,
        validate,
        write_fit_csv,
    )
    from mts_core.plant import load_plant_config

    t_wall = time.monotonic()
    bags = [bag_of(p) for p in ns.inputs]
    try:
        base, base_src = load_base(ns.plant)
    except ValueError as e:
        raise UsageError(f"--plant: {e}") from None
    # refused now if it holds a fit and --overwrite is not given; replaced only once this fit
    # has succeeded (a failed fit loses nothing of the earlier one)
    if not ns.overwrite:
        fresh_output(ns.out, False, entries=FIT_ENTRIES, what="a fit")
    recs = []
    for b in bags:
        try:
            recs.append(from_bag(b))
        except RecordingError as e:
            raise UsageError(str(e)) from None
    # hold out per recording, then merge (indices renumbered the same way)
    held: set[int] = set()
    n0 = 0
    for r in recs:
        held |= {n0 + i for i in holdout_indices(r, ns.holdout)}
        n0 += max((m.index for m in r.markers), default=-1) + 1
    rec = merge(recs)
    try:
        result = fit(rec, base, exclude=held)
        over = fitted_overrides(result, base)
        fitted = base.with_overrides(over)
    except FitError as e:
        raise RunFailed(f"the fit failed: {e}") from None
    except ValueError as e:
        raise RunFailed(f"the fitted plant is not valid: {e}") from None
    t_fit = time.monotonic() - t_wall
    text = plant_yaml(result, base, base_src, [str(b) for b in bags])
    with tempfile.TemporaryDirectory() as tmp:
        probe = Path(tmp) / "plant.yaml"
        probe.write_text(text, encoding="utf-8")
        try:
            load_plant_config(probe)
        except ValueError as e:
            raise RunFailed(f"the fitted plant.yaml does not load: {e}") from None
    # the twin replays each bag's own commands; scored on the held-out segments
    validation: list[dict[str, Any]] = []
    twins = []
    for b, r in zip(bags, recs, strict=True):
        tw = replay(r, fitted, seed=ns.seed)
        twins.append(tw)
        local = holdout_indices(r, ns.holdout)
        spans = [(t0 + 0.3, t1) for m, t0, t1 in r.segment_spans() if m.index in local]
        if spans:
            v = validate(r, tw, spans, base.rollers.radius_driving)
            validation.append({"bag": str(b), "segments": len(spans), **v})
    out: Path = ns.out
    tmp_out = Path(tempfile.mkdtemp(prefix=".fit-", dir=out.parent if out.parent.exists() else None))
    try:
        (tmp_out / "plant.yaml").write_text(text, encoding="utf-8")
        write_fit_csv(tmp_out / "fit.csv", result)
        with open(tmp_out / "validation.csv", "w", newline="", encoding="utf-8") as f:
            cols = ["bag", "segments", "driving_speed", "driven_speed", "load_cell_force", "measured_slip"]
            w = csv.writer(f)
            w.writerow(["bag", "held_out_segments"] + [f"nrmse_{c}" for c in cols[2:]])
            for row in validation:
                w.writerow([row["bag"], row["segments"]] + [f"{row[c]:.4f}" for c in cols[2:]])
        from mts_bringup.experiments.identify_report import write_report

        write_report(tmp_out / "report.html", result, rec, recs, twins, validation, base, fitted, bags, held)
        fresh_output(out, ns.overwrite, entries=FIT_ENTRIES, what="a fit")
        out.mkdir(parents=True, exist_ok=True)
        for name in FIT_ENTRIES:
            shutil.move(str(tmp_out / name), str(out / name))
    finally:
        shutil.rmtree(tmp_out, ignore_errors=True)
    wall = time.monotonic() - t_wall
    _print(result, validation, out, t_fit, wall)
    return 0


def _print(result: Any, validation: list[dict[str, Any]], out: Path, t_fit: float, wall: float) -> None:
    from mts_core.identification.twin_config import PLANT_KEYS

    print(f"{'parameter':<34} {'value':>12} {'95 % interval':>27}  unit")
    for e in result.estimates.values():
        if e.name in PLANT_KEYS or e.name.startswith("coast."):
            print(f"{e.name:<34} {e.value:>12.5g} [{e.low:>11.5g}, {e.high:>11.5g}]  {e.unit}")
    for row in validation:
        print(f"validation ({row['segments']} held-out segments of {Path(row['bag']).parent.name or row['bag']}): "
              f"NRMSE driving {row['driving_speed']:.4f}, driven {row['driven_speed']:.4f}, "
              f"force {row['load_cell_force']:.4f}, measured slip {row['measured_slip']:.4f}")  # fmt: skip
    print(f"fit {t_fit:.1f} s, with replay and report {wall:.1f} s; files: {out}/plant.yaml, fit.csv, "
          f"validation.csv, report.html")  # fmt: skip


def png(fig: Any) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()
