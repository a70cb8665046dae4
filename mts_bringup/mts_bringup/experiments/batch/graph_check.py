"""The graph engine of a batch: an experiment as a recorded lockstep graph run reduced to the
core's metric names (:func:`graph_metrics`), and the check that the core's most interesting
results hold on the graph (:func:`verify_on_graph`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mts_core.experiment import Experiment

from mts_bringup.experiments.batch.tables import write_table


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
    the metrics the core engine reports for it (mts_core.experiment.metrics_of's names). The
    graph runs what a rig runs: an experiment whose law reads the plant's truth
    (``sheet_source`` truth, the core loop's ablation) is refused (ValueError)."""
    if exp.sheet_source != "estimate":
        raise ValueError(
            f"sheet_source {exp.sheet_source!r} is the core loop's ablation: the graph's law reads the estimate"
        )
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
    est.update(dict(exp.estimator_params))  # the node's parameters of the same names
    if exp.table:
        est["lut_file"] = str(exp.table)
    else:  # as the core: the estimator reads this sheet's own line positions (seeded pattern)
        from mts_core.estimation.lut import LineTable, save_lut
        from mts_core.plant import Plant, load_plant_config

        plant = Plant(load_plant_config(overrides["sim_plant"]["config_file"]), seed=exp.seed)
        save_lut(
            LineTable.from_pattern(plant.lines),
            out / "lut.csv",
            f"the pattern of plant seed {exp.seed}",
            exact=True,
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
