"""``mts robust``: each controller over a Monte Carlo set of papers and rigs (core engine).

Every controller runs the same N samples (mts_core.montecarlo: grammage 60-200 g/m^2 with its
thickness and plate stiffness, roller friction 0.3-0.6, guide friction, normal force +-20 %,
run-out 0-76 um TIR, target speed, plant seed; docs/batch.md), each one sheet for --seconds
through the core-only, graph-equivalent loop, as a batch (every core, or --cluster). Writes
DIR/results.csv and .parquet (one row per run: the draw and its metrics), DIR/summary.csv
(per controller: median, 95th percentile and worst of each figure), DIR/cdf.png and
DIR/box.png (the distributions of steady RMS and peak-to-peak speed error, position error
and slip, one colour per controller), DIR/worst.csv (each controller's worst samples by
steady RMS error). Results are stored per run under DIR/results/: --resume continues a
batch that was stopped. --plant FILE runs the set on that plant (recorded as DIR/plant.yaml);
the parameters its uncertainty: section names get a draw of their own in every sample,
normal around the file's values with the section's 95 % intervals (a column each in
results.csv).
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

from mts_bringup.errors import UsageError
from mts_bringup.experiments.batch import run_batch
from mts_bringup.experiments.batch.graph_check import verify_on_graph
from mts_bringup.experiments.batch.store import batch_dir
from mts_bringup.experiments.batch.tables import write_table
from mts_bringup.experiments.options import (
    Options,
    record_settings,
)

# (column, label, scale to the plotted unit, unit)
FIGURES = (
    ("true_steady_rms_pct", "steady RMS speed error", 1.0, "% of target"),
    ("true_steady_pp_pct", "steady peak-to-peak speed error", 1.0, "% of target"),
    ("true_steady_position_error_m", "steady position error (peak)", 1e3, "mm"),
    ("true_slip_mps", "steady slip (roller - sheet)", 1e3, "mm/s"),
)
LABELS = (
    "sample",
    "controller",
    "grammage_kg_m2",
    "thickness_m",
    "mu_roller",
    "mu_guide",
    "normal_force_n",
    "runout_driving_m",
    "runout_driven_m",
    "target_speed_set_mps",
    "seed",
)
METRICS = tuple(f[0] for f in FIGURES) + ("true_sheet_rms_pct", "slip_mps", "completed")
COLUMNS = LABELS + METRICS + ("run_hash",)


def uncertain_of(ns: Options) -> dict[str, Any]:
    """The --plant file's uncertain parameters (its uncertainty section) around the values
    the runs use: the plant's, and --force for the normal force."""
    from mts_core.montecarlo import uncertain_parameters

    config = ns.plant.config.with_overrides({"contact.normal_force": ns.force})
    return uncertain_parameters(config, ns.plant.uncertainty)


def mc_set(ns: Options, controller: str, params: tuple[tuple[str, Any], ...] = ()) -> list[Any]:
    """The Monte Carlo set of ``ns`` for one controller (the same samples for every one),
    with the --plant file's uncertain parameters drawn too (uncertain_of). The estimator
    reads the sheet's own printed line positions (each sheet calibrated: the plant seed also
    draws the pattern's irregularity, which one shipped table cannot match)."""
    from mts_core.experiment import Experiment
    from mts_core.montecarlo import monte_carlo_set

    base = Experiment(
        controller=controller,
        normal_force=ns.force,
        profile=ns.profile,
        estimator=ns.estimator,
        seconds=ns.seconds,
        controller_params=tuple(sorted({**ns.controller_params, **dict(params)}.items())),
        estimator_params=tuple(sorted(ns.estimator_params.items())),
    )
    return monte_carlo_set(ns.samples, ns.seed, base, uncertain=uncertain_of(ns))


def columns_of(ns: Options) -> tuple[str, ...]:
    """results.csv's columns: COLUMNS, then each uncertain parameter's draw (by its dotted
    name; the normal force's is normal_force_n)."""
    return COLUMNS + tuple(k for k in sorted(ns.plant.uncertainty) if k != "contact.normal_force")


def mc_dir(kind: str, ns: Options, argv: list[str]) -> tuple[Path, Path]:
    """The batch directory of a Monte Carlo verb (batch_dir, under --out), once the set's
    options are known to agree (a Dask cluster runs core runs only, the graph engine's
    recorded runs go one after another here), and the plant every run reads, recorded in it
    (PlantInput.record)."""
    if ns.engine == "graph" and ns.cluster:
        raise UsageError("--cluster runs the core engine; the graph engine runs here, one run after another")
    out = batch_dir(kind, ns.out, ns.overwrite, ns.resume, argv)
    record_settings(ns, out)
    return out, ns.plant.record(out)


def run_mc(
    ns: Options, experiments: list[Any], out: Path, plant_file: Path, label: str
) -> list[dict[str, Any]]:
    """Metrics of ``experiments`` (of mc_set) on the plant of ``plant_file``, run as the
    set's options ask (--workers, --cluster, --engine); every result is stored under
    out/results, where a batch run again (--resume, or mts tune's later trials) finds it,
    and every graph-engine run's bag under out/runs."""
    return run_batch(
        experiments,
        str(plant_file),
        workers=ns.workers,
        store=out / "results",
        cluster=ns.cluster,
        label=label,
        engine=ns.engine,
        runs_dir=out / "runs",
    )


def percentile(vals: list[float], q: float) -> float:
    import numpy as np

    v = [x for x in vals if math.isfinite(x)]
    return float(np.percentile(v, q)) if v else math.nan


def summary_rows(
    rows: list[dict[str, Any]], groups: list[str], key: str = "controller"
) -> list[dict[str, Any]]:
    """Per group: median, 95th percentile and worst (max of |value|) of each figure."""
    out = []
    for g in groups:
        sel = [r for r in rows if r[key] == g]
        s: dict[str, Any] = {
            key: g,
            "runs": len(sel),
            "completed": sum(bool(r.get("completed")) for r in sel),
        }
        for col, *_ in FIGURES:
            vals = [abs(float(r.get(col, math.nan))) for r in sel]
            s[f"{col}_median"] = percentile(vals, 50)
            s[f"{col}_p95"] = percentile(vals, 95)
            s[f"{col}_max"] = max((v for v in vals if math.isfinite(v)), default=math.nan)
        out.append(s)
    return out


def plot_distributions(
    rows: list[dict[str, Any]], groups: list[str], out: Path, title: str, key: str = "controller"
) -> list[Path]:
    """cdf.png (empirical CDF per group, the 95th percentile marked) and box.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    paths = []
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), constrained_layout=True)
    for ax, (col, label, scale, unit) in zip(axes.flat, FIGURES, strict=True):
        for j, g in enumerate(groups):
            v = np.sort(
                [abs(float(r[col])) * scale for r in rows if r[key] == g and math.isfinite(float(r[col]))]
            )
            if v.size == 0:
                continue
            y = np.arange(1, v.size + 1) / v.size
            c = colours[j % len(colours)]
            p95 = float(np.percentile(v, 95))
            ax.step(v, y, where="post", color=c, lw=1.8, label=f"{g}: p95 {p95:.3g} {unit}")
            ax.axvline(p95, color=c, ls=":", lw=1)
        ax.axhline(0.95, color="0.5", ls="--", lw=0.8)
        ax.set_xlabel(f"|{label}| ({unit})")
        ax.set_ylabel("fraction of samples at or below")
        ax.set_ylim(0, 1.02)
        ax.set_title(label)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
    fig.suptitle(f"{title}: cumulative distributions (dotted: 95th percentile)")
    paths.append(out / "cdf.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, 4, figsize=(14, 4.2), constrained_layout=True)
    for ax, (col, label, scale, unit) in zip(axes, FIGURES, strict=True):
        data = [
            [abs(float(r[col])) * scale for r in rows if r[key] == g and math.isfinite(float(r[col]))]
            or [math.nan]
            for g in groups
        ]
        # the keyword is tick_labels from matplotlib 3.9 (labels, deprecated then, is gone in
        # 3.11); the docker image's Ubuntu noble has 3.6.3
        names = {"tick_labels" if _mpl_version() >= (3, 9) else "labels": groups}
        ax.boxplot(data, whis=(5, 95), showfliers=True, flierprops={"markersize": 3}, **names)
        ax.set_title(label, fontsize=10)
        ax.set_ylabel(unit)
        ax.grid(True, axis="y", alpha=0.3)
        ax.tick_params(axis="x", labelrotation=30)
    fig.suptitle(f"{title}: box = quartiles, whiskers = 5th-95th percentile, dots beyond")
    paths.append(out / "box.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def worst_rows(
    rows: list[dict[str, Any]], groups: list[str], n: int, key: str = "controller"
) -> list[dict[str, Any]]:
    """Each group's ``n`` worst samples by steady RMS error (a run that did not complete first)."""
    out = []
    for g in groups:
        sel = [r for r in rows if r[key] == g]

        def badness(r: dict[str, Any]) -> float:
            v = float(r.get("true_steady_rms_pct", math.nan))
            return math.inf if not r.get("completed") or not math.isfinite(v) else v

        out += sorted(sel, key=badness, reverse=True)[:n]
    return out


def run(ns: Options, argv: list[str]) -> int:
    out, plant_file = mc_dir("robust", ns, argv)
    if ns.plant.uncertainty:
        print(
            f"mts robust: each sample also draws {', '.join(sorted(ns.plant.uncertainty))} from "
            f"{ns.plant.source}'s uncertainty intervals"
        )
    exps = [e for c in ns.controller for e in mc_set(ns, c)]
    t0 = time.monotonic()
    rows = run_mc(ns, exps, out, plant_file, f"robust ({len(exps)} runs, {ns.engine} engine)")
    wall = time.monotonic() - t0
    if not rows:
        raise UsageError("no runs")
    columns = columns_of(ns)
    write_table(rows, columns, out / "results")
    summary = summary_rows(rows, ns.controller)
    write_table(summary, list(summary[0]), out / "summary")
    worst = worst_rows(rows, ns.controller, ns.worst)
    write_table(worst, columns, out / "worst")
    title = f"{ns.samples} papers x {len(ns.controller)} controllers ({ns.profile} profile)"
    plot_distributions(rows, ns.controller, out, title)
    print(f"{len(rows)} runs in {wall:.1f} s ({len(rows) / max(wall, 1e-9):.1f} runs/s)")
    print(
        f"{'controller':<10} {'RMS % med/p95/max':>24} {'p-p % p95':>10} {'pos mm p95':>11} {'slip mm/s p95':>14}"
    )
    for s in summary:
        print(
            f"{s['controller']:<10} {s['true_steady_rms_pct_median']:7.3f} {s['true_steady_rms_pct_p95']:7.3f} "
            f"{s['true_steady_rms_pct_max']:7.3f} {s['true_steady_pp_pct_p95']:10.3f} "
            f"{1e3 * s['true_steady_position_error_m_p95']:11.3f} {1e3 * s['true_slip_mps_p95']:14.3f}"
        )
    if worst:
        print("worst samples (steady RMS error):")
        for r in worst:
            print(
                f"  {r['controller']:<9} sample {r['sample']:>5}: RMS {float(r['true_steady_rms_pct']):.3f} %, "
                f"{1e3 * r['grammage_kg_m2']:.0f} g/m^2, mu {r['mu_roller']:.2f}, "
                f"{r['normal_force_n']:.2f} N, {1e3 * r['target_speed_set_mps']:.0f} mm/s"
            )
    print(f"results: {out / 'results.csv'} (and .parquet), {out / 'summary.csv'}, {out / 'worst.csv'}")
    print(f"figures: {out / 'cdf.png'}, {out / 'box.png'}")
    if ns.verify and ns.engine == "core":
        report = verify_on_graph(exps, rows, ns.verify, out, str(plant_file))
        largest = max((abs(float(point["true_slip_mps_diff"])) for point in report), default=0.0)
        print(
            f"verify: {len(report)} graph runs, max |true slip core - graph| {largest:.1e} m/s ({out / 'verify.csv'})"
        )
    incomplete = sum(not r.get("completed") for r in rows)
    if incomplete:
        print(f"mts robust: {incomplete} runs did not complete (the estimate never reached quality 0.6)")
    return 0


def _mpl_version() -> tuple[int, int]:
    import matplotlib

    major, minor = matplotlib.__version__.split(".")[:2]
    return int(major), int("".join(c for c in minor if c.isdigit()) or 0)
