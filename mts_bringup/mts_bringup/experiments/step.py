"""``mts step``: closed-loop runs, their plot and a metrics table (the paper's Figs. 9-13).

One controller (``--controller``) or several side by side (``--compare a,b,c``) at the same
normal force and target speed, each a recorded graph run of one sheet. Writes per run
DIR/<controller>/ (bag, summary.json, report.png), and DIR/compare.png (sheet speed of every
run against time), DIR/metrics.csv and DIR/metrics.png (steady-state error, rise time,
overshoot, settling time, IAE).
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mts_core.scenarios import SCENARIOS

from mts_bringup.experiments.analyze import analyze
from mts_bringup.experiments.common import Progress, run_recorded, verb_domain
from mts_bringup.experiments.options import (
    Options,
    law_overrides,
    print_plant_notes,
    record_settings,
    run_arguments,
)
from mts_bringup.outputs import run_dir

if TYPE_CHECKING:
    from mts_core.analysis.series import Run

METRICS = [
    ("steady_state_error_pct", "steady-state error (%)", "{:+.3f}"),
    ("rise_time_s", "rise time (s)", "{:.3f}"),
    ("overshoot_pct", "overshoot (%)", "{:.2f}"),
    ("settling_time_s", "settling time 2 % (s)", "{:.3f}"),
    ("iae_m", "IAE (mm)", "{:.4f}"),
    ("slip_pct", "slip (% of roller)", "{:.2f}"),
    ("true_steady_rms_pct", "true RMS err (%)", "{:.3f}"),
    ("true_steady_pp_pct", "true p-p (%)", "{:.3f}"),
    ("true_steady_position_error_m", "registration (um)", "{:.0f}"),
    ("true_sheet_rms_pct", "sheet+tail RMS (%)", "{:.3f}"),
]
# the columns of the table on stdout, with the headers that keep it within TABLE_WIDTH
# (every column is in metrics.csv and metrics.png)
SHORT = {
    "steady_state_error_pct": "err %",
    "rise_time_s": "rise s",
    "overshoot_pct": "over %",
    "settling_time_s": "settle s",
    "iae_m": "IAE mm",
    "slip_pct": "slip %",
    "true_steady_rms_pct": "RMS %",
    "true_steady_pp_pct": "p-p %",
    "true_sheet_rms_pct": "sheet RMS %",
}
TABLE_WIDTH = 100
# also in metrics.csv: every ripple figure of the summary (docs/plant.md, "Metrics")
RIPPLE_COLUMNS = [
    f"{w}_{m}"
    for w in ("true_steady", "true_sheet", "true_whole", "measured_steady")
    for m in ("mean_pct", "rms_pct", "pp_pct", "position_error_m")
]


def fmt(v: Any, pattern: str, scale: float = 1.0) -> str:
    return "n/a" if v is None else pattern.format(v * scale)


def table_lines(results: dict[str, dict[str, Any]]) -> list[str]:
    """The metrics table as printed: a row per run, the SHORT columns, at most TABLE_WIDTH
    wide (a column that would not fit is left to metrics.csv)."""
    first = max([len("controller"), *map(len, results)])
    cols: list[tuple[str, str, int]] = []
    width = first
    for key, _, pattern in METRICS:
        if key not in SHORT:
            continue
        cells = [fmt(s.get(key), pattern, scale_of(key)) for s in results.values()]
        w = max([len(SHORT[key]), *map(len, cells)]) + 2
        if width + w > TABLE_WIDTH:
            break
        cols.append((key, pattern, w))
        width += w
    lines = [f"{'controller':<{first}}" + "".join(f"{SHORT[k]:>{w}}" for k, _, w in cols)]
    for name, s in results.items():
        lines.append(
            f"{name:<{first}}" + "".join(f"{fmt(s.get(k), p, scale_of(k)):>{w}}" for k, p, w in cols)
        )
    return lines


def plot_compare(runs: dict[str, Run], out: Path, target: float, title: str) -> None:
    """The sheet speed of every run (by name, as load_run read its bag) against time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mts_core.analysis.report import measured_window

    fig, ax = plt.subplots(figsize=(9, 4.8), constrained_layout=True)
    for name, run in runs.items():
        s = run["sheet"]
        m = measured_window(run)
        if m.any():
            ax.plot(s.t[m] - s.t[m][0], 1e3 * s["velocity"][m], lw=1.0, label=name)
    ax.axhline(1e3 * target, color="k", ls="--", lw=0.8, label="target")
    ax.set_xlabel("time since the first line was read (s)")
    ax.set_ylabel("sheet speed (mm/s)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    ax.set_title(title)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def scale_of(key: str) -> float:
    return 1e3 if key == "iae_m" else 1e6 if key.endswith("position_error_m") else 1.0


def plot_table(results: dict[str, dict[str, Any]], out: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import textwrap

    import matplotlib.pyplot as plt

    names = list(results)
    cells = [[fmt(results[n].get(k), p, scale_of(k)) for k, _, p in METRICS] for n in names]
    # headers wrapped to the column's width: one line each ran into its neighbours
    labels = ["\n".join(textwrap.wrap(label, 11, break_long_words=False)) for _, label, _ in METRICS]
    fig, ax = plt.subplots(figsize=(1.1 * (len(METRICS) + 1), 1.0 + 0.32 * (len(names) + 3)))
    ax.axis("off")
    table = ax.table(cellText=cells, rowLabels=names, colLabels=labels, loc="center", cellLoc="center")
    table.auto_set_font_size(False)
    table.set_fontsize(9)
    table.scale(1.0, 1.5)
    rows = max(label.count("\n") for label in labels) + 1
    for (row, _), cell in table.get_celld().items():
        if row == 0:  # the header row, as tall as its longest label
            cell.set_height(cell.get_height() * (0.6 + 0.55 * rows))
    ax.set_title(title, fontsize=10)
    fig.savefig(out, dpi=120, bbox_inches="tight")
    plt.close(fig)


def run(ns: Options, names: list[str]) -> int:
    from mts_core.analysis.series import load_run

    out = run_dir("step", ns.out, ns.overwrite)
    plant_file = None if ns.rig else ns.plant.record(out)  # every run's plant
    record_settings(ns, out)
    print_plant_notes("step", ns)
    bar = Progress(f"step ({len(names)} runs)")
    results: dict[str, dict[str, Any]] = {}
    runs: dict[str, Run] = {}  # each bag read once: for its analysis and for compare.png
    with verb_domain("step", ns.rig, out) as domain:
        for i, name in enumerate(names):
            bar.update(i / len(names), name)
            run_out = out / name
            run_out.mkdir(parents=True, exist_ok=True)
            args = run_arguments(ns, name, plant_file, scenario=ns.scenario)
            timed = not ns.rig and ns.scenario != "constant"  # a timeline runs its whole length
            sc = SCENARIOS[ns.scenario]
            res = run_recorded(
                run_out,
                args,
                rig=ns.rig,
                domain=domain,
                sim_seconds=sc.seconds_at(ns.speed) if timed else None,
                overrides=law_overrides(ns),
            )
            title = f"{name}, {ns.force} N, {ns.speed * 1e3:.0f} mm/s, {ns.profile} profile"
            runs[name] = load_run(res.bag)
            results[name] = analyze(res.bag, run_out, title=title, run=runs[name])
            results[name]["completed"] = res.completed
    bar.done()
    title = f"{ns.force} N, target {ns.speed * 1e3:.0f} mm/s ({'rig' if ns.rig else ns.profile + ' profile'})"
    with open(out / "metrics.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        cols = [k for k, _, _ in METRICS] + [c for c in RIPPLE_COLUMNS if c not in {k for k, _, _ in METRICS}]
        w.writerow(["controller", "profile", "scenario", *cols, "sheet_speed_mean_mps"])
        for n, s in results.items():
            w.writerow([n, ns.profile, ns.scenario, *[s.get(k) for k in cols], s.get("sheet_speed_mean_mps")])
    plot_compare(runs, out / "compare.png", ns.speed, title)
    plot_table(results, out / "metrics.png", title)
    for line in table_lines(results):
        print(line)
    print(f"(every column: {out}/metrics.csv)")
    print(f"files: {out}/metrics.csv, {out}/metrics.png, {out}/compare.png, {out}/<controller>/")
    return 0 if all(s["completed"] for s in results.values()) else 1
