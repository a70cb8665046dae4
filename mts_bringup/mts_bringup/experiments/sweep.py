"""``mts sweep``: open-loop slip over a grid of normal forces and roller speeds (Fig. 5/7).

For each (normal force, roller speed) one recorded graph run feeds one sheet open loop (the
roller is commanded at the given speed); the slip is the steady mean over the last part of
the measured interval. Writes DIR/results.csv (normal_force_n, roller_speed_mps, slip_mps,
slip_pct, sheet_speed_mps, and the plant's true values in simulation), DIR/slip.png in the
style of the paper's Fig. 5 (and the same table as DIR/results.parquet). The core engine
(default) runs the conditions as a batch (every core, or --cluster; docs/batch.md), each
result stored under DIR/results/ by its run hash: --resume on the same DIR reuses them and
runs only what is missing. The graph engine records each run under DIR/runs/. With --rig the
operator sets each normal force with the position adjuster; the runner confirms it from the
load cells first.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

from mts_bringup.errors import UsageError
from mts_bringup.experiments.batch.store import batch_dir
from mts_bringup.experiments.batch.tables import write_table
from mts_bringup.experiments.common import Progress, run_recorded, verb_domain
from mts_bringup.experiments.options import (
    Options,
    law_overrides,
    print_plant_notes,
    record_settings,
)
from mts_bringup.isolation import Domain
from mts_bringup.outputs import run_dir

COLUMNS = [
    "normal_force_n",
    "roller_speed_mps",
    "slip_mps",
    "slip_pct",
    "sheet_speed_mps",
    "roller_speed_measured_mps",
    "true_slip_mps",
    "true_slip_pct",
    "measured_normal_force_n",
    "completed",
    "bag",
    "run_hash",
]


def core_rows(
    conditions: list[tuple[float, float]],
    ns: Any,
    plant_file: Path,
    progress: Any = None,
    store: Path | None = None,
) -> list[dict[str, Any]]:
    """The sweep through the core engine (mts_core.experiment) on the plant of ``plant_file``,
    the same columns as a graph sweep's (no bag; the load cells are not read:
    measured_normal_force_n empty). ``store``: the batch's result directory (a result there
    is reused); ``ns.cluster`` / ``ns.workers`` the executor (mts_bringup.experiments.batch)."""
    from mts_core.experiment import Experiment

    from mts_bringup.experiments.batch import run_batch
    from mts_bringup.graph.files import config_dir

    exps = [
        Experiment(
            controller="open_loop",
            normal_force=f,
            target=v,
            profile=ns.profile,
            sheet_model=ns.model,
            seed=ns.seed,
            seconds=ns.sim_seconds,
            period=ns.period,
            table=str(config_dir() / "line_lut.csv"),
            estimator=ns.estimator,
            estimator_params=tuple(sorted(ns.estimator_params.items())),
        )
        for f, v in conditions
    ]
    out = []
    for (f, v), m in zip(
        conditions,
        run_batch(
            exps,
            str(plant_file),
            workers=getattr(ns, "workers", None),
            progress=progress,
            store=store,
            cluster=getattr(ns, "cluster", None),
            label=None if progress is not None else f"sweep ({len(exps)} runs, core)",
        ),
        strict=True,
    ):
        out.append(
            {
                "normal_force_n": f,
                "roller_speed_mps": v,
                "slip_mps": m.get("slip_mps", math.nan),
                "slip_pct": m.get("slip_pct", math.nan),
                "sheet_speed_mps": m.get("sheet_speed_mean_mps", math.nan),
                "roller_speed_measured_mps": m.get("roller_speed_mean_mps", math.nan),
                "true_slip_mps": m.get("true_slip_mps", math.nan),
                "true_slip_pct": m.get("true_slip_pct", math.nan),
                "measured_normal_force_n": "",
                "completed": m.get("completed", False),
                "bag": "",
                "run_hash": m["run_hash"],
            }
        )
    return out


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), constrained_layout=True)
    speeds = sorted({r["roller_speed_mps"] for r in rows})
    for v in speeds:
        sel = sorted((r for r in rows if r["roller_speed_mps"] == v), key=lambda r: r["normal_force_n"])
        f = [r["normal_force_n"] for r in sel]
        (line,) = axes[0].plot(f, [1e3 * r["slip_mps"] for r in sel], "o-", label=f"{1e3 * v:.0f} mm/s")
        if any(math.isfinite(r["true_slip_mps"]) for r in sel):
            axes[0].plot(f, [1e3 * r["true_slip_mps"] for r in sel], "x:", color=line.get_color(), alpha=0.6)
        axes[1].plot(
            f, [r["slip_pct"] for r in sel], "o-", color=line.get_color(), label=f"{1e3 * v:.0f} mm/s"
        )
    axes[0].set_xlabel("normal force (N)")
    axes[0].set_ylabel("slip (mm/s)")
    axes[0].set_title("slip: line sensors (o), plant truth (x)")
    axes[1].set_xlabel("normal force (N)")
    axes[1].set_ylabel("slip (% of roller speed)")
    axes[1].set_title("slip ratio")
    for a in axes:
        a.grid(True, alpha=0.3)
        a.legend(title="roller speed", fontsize=8)
    fig.suptitle("Open-loop slip between the driving rollers and the sheet (cf. Fig. 5)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(ns: Options, forces: list[float], speeds: list[float], argv: list[str]) -> int:
    core = not ns.rig and ns.engine == "core"
    if not core and (ns.resume or ns.cluster):
        raise UsageError("--resume and --cluster need the core engine (--engine core, not --rig)")
    out = (
        batch_dir("sweep", ns.out, ns.overwrite, ns.resume, argv)
        if core
        else run_dir("sweep", ns.out, ns.overwrite)
    )
    plant_file = None if ns.rig else ns.plant.record(out)  # every run's plant
    record_settings(ns, out)
    print_plant_notes("sweep", ns)
    if core:
        return _sweep_runs(ns, forces, speeds, out, None, plant_file)
    with verb_domain("sweep", ns.rig, out) as domain:
        return _sweep_runs(ns, forces, speeds, out, domain, plant_file)


def _sweep_runs(
    ns: Options,
    forces: list[float],
    speeds: list[float],
    out: Path,
    domain: Domain | None,
    plant_file: Path | None,
) -> int:
    from mts_core.analysis.report import steady_truth, summarize
    from mts_core.analysis.series import load_run

    conditions = [(f, v) for f in forces for v in speeds]
    rows: list[dict[str, Any]] = []
    if domain is None:  # the core engine: a batch, its results stored under out/results
        assert plant_file is not None  # the core engine simulates
        rows = core_rows(conditions, ns, plant_file, store=out / "results")
        conditions = []
    bar = Progress(f"sweep ({len(conditions)} runs, {'rig' if ns.rig else ns.engine})")
    for i, (force, speed) in enumerate(conditions):
        before = None
        if ns.rig:
            from mts_bringup.experiments.rigio import confirm_force

            def before(runner: Any, f: float = force) -> None:
                confirm_force(runner, f, ns.force_tolerance)

        bar.update(i / len(conditions), f"{force} N, {speed * 1e3:.0f} mm/s")
        run_out = out / "runs" / f"f{force:g}_v{speed * 1e3:g}"
        run_out.mkdir(parents=True, exist_ok=True)
        args = {"controller": "open_loop", "target_speed": str(speed)}
        if ns.estimator:
            args["estimator"] = ns.estimator
        if not ns.rig:
            args.update(
                normal_force=str(force),
                sheet_model=ns.model,
                seed=str(ns.seed),
                sample_period=str(ns.period),
                profile=ns.profile,
                plant_file=str(plant_file),
            )
        res = run_recorded(
            run_out,
            args,
            rig=ns.rig,
            sim_seconds=None if ns.rig else ns.sim_seconds,
            before_run=before,
            settle_after=0.0,
            domain=domain,
            overrides=law_overrides(ns),
        )
        run = load_run(res.bag)
        s = summarize(run, res.bag, target=speed)
        ts, tp = steady_truth(run)
        rows.append(
            {
                "normal_force_n": force,
                "roller_speed_mps": speed,
                "slip_mps": s["slip_mps"] if s["slip_mps"] is not None else math.nan,
                "slip_pct": s["slip_pct"] if s["slip_pct"] is not None else math.nan,
                "sheet_speed_mps": s["sheet_speed_mean_mps"]
                if s["sheet_speed_mean_mps"] is not None
                else math.nan,
                "roller_speed_measured_mps": s["roller_speed_mean_mps"]
                if s["roller_speed_mean_mps"] is not None
                else math.nan,
                "true_slip_mps": ts,
                "true_slip_pct": tp,
                "measured_normal_force_n": s["normal_force_n"]
                if s["normal_force_n"] is not None
                else math.nan,
                "completed": res.completed,
                "bag": str(res.bag),
            }
        )
    if conditions:
        bar.done(f"{len(conditions)} runs")
    write_table(rows, COLUMNS, out / "results")
    plot(rows, out / "slip.png")
    print(
        f"{'force N':>8} "
        + " ".join(f"{1e3 * v:>9.0f}" for v in speeds)
        + "   (slip mm/s at roller speed mm/s)"
    )
    for force in forces:
        vals = [
            next(r for r in rows if r["normal_force_n"] == force and r["roller_speed_mps"] == v)
            for v in speeds
        ]
        print(f"{force:>8.2f} " + " ".join(f"{1e3 * r['slip_mps']:>9.3f}" for r in vals))
    print(f"results: {out / 'results.csv'} (and .parquet), figure: {out / 'slip.png'}")
    incomplete = [r for r in rows if not r["completed"]]
    if incomplete:
        print(f"mts sweep: {len(incomplete)} runs did not complete", file=sys.stderr)
        return 1
    return 0
