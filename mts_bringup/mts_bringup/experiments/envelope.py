"""``mts envelope``: controllers and estimators over the operating envelope (core engine).

Every combination of --controllers and --estimators runs one sheet at each point of
--forces x --speeds (normal force N x target sheet speed m/s), at each of --seeds (the plant's
seed: the sheet's printed pattern and the rig's noise), through the core-only,
graph-equivalent loop as a batch (every core, or --cluster; --resume continues one). The
figures are the TRUE sheet speed's: steady RMS (the last 40 % of the measured window),
whole-sheet RMS (from 0.5 s after the first line is read until the tail leaves the nip) and
the registration error (the sheet's position against one moving at the target, peak, over
the whole sheet). A point meets when every seed's steady RMS <= --steady-bar and whole-sheet
RMS <= --whole-bar. --phases N runs each seed at N relative run-out phases (the driven rollers'
run-out phase turned against the driving ones': the plant's and N - 1 more evenly over the
turn; the nip force's ripple through the adjuster, and the sheet's, depend on it, and a rig's
sheets arrive at every phase), and a point meets when every one of them does.

Writes DIR/envelope.csv and .parquet (one row per run), DIR/points.csv (per combination and
point: the worst over its runs, seeds and phases, and whether it meets), DIR/envelope_CONTROLLER_ESTIMATOR.png
(heat maps of the three figures over force x speed, the worst run's, each cell's value
written, a cell that meets framed) and DIR/worst.csv (each combination's worst points). A point
that misses says why (points.csv ``why``, and the printed list): stick-slip (the sheet
stalls), the sheet's start, a ripple once per roller turn (run-out), a bias, or the loop,
from what the worst seed's true error is made of (mts_core.analysis.metrics.error_mechanisms).
--verify N runs N of the results again as recorded lockstep graph runs (best and worst in
turn) and reports the difference (verify.csv). --sheet-source truth runs the law on the plant's
true sheet speed and acceleration in place of the estimate (the estimator still gating it and
setting the windows): an ablation of the simulator, core engine only, that says whether a
miss is the estimate's or the control's (docs/batch.md). --set applies estimator and controller
settings (by their node parameters' names) to every run; --plant the plant file.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

from mts_bringup.errors import UsageError
from mts_bringup.experiments.batch.graph_check import verify_on_graph
from mts_bringup.experiments.batch.tables import write_table
from mts_bringup.experiments.options import (
    Options,
)
from mts_bringup.experiments.robust import mc_dir, run_mc

FORCES = "0.1,0.3,0.5,0.7,1.0"  # N
SPEEDS = "0.03,0.06,0.09,0.12,0.15"  # m/s
# (column, label, scale to the plotted unit, unit): the heat maps' figures
FIGURES = (
    ("true_steady_rms_pct", "steady RMS", 1.0, "%"),
    ("true_whole_rms_pct", "whole-sheet RMS", 1.0, "%"),
    ("true_whole_position_error_m", "registration error (whole sheet)", 1e3, "mm"),
)
LABELS = ("controller", "estimator", "normal_force_n", "target_speed_mps", "seed")
METRICS = (
    "true_steady_rms_pct",
    "true_steady_mean_pct",
    "true_whole_rms_pct",
    "true_whole_mean_pct",
    "true_whole_position_error_m",
    "true_slip_pct",
    "true_stall_fraction",
    "true_start_share",
    "true_turn_share",
    "true_mean_share",
    "true_nip_force_min_n",
    "true_nip_force_max_n",
    "completed",
)
COLUMNS = LABELS + ("runout_phase_driven", "sheet_source") + METRICS + ("run_hash",)
# a share above this names its mechanism in a point's "why": of the whole-sheet error (the
# start), of the steady error's mean square (a ripple once per turn, a bias)
SHARE = 0.5
MECHANISM = 0.3
STALLED = 0.01  # 1: a sheet stalled this share of its time is stick-slip


def runout_phases(base: float, n: int) -> list[float]:
    """rad, the driven rollers' run-out phase of each of ``n`` runs of a point: ``base`` (the
    plant's) and n - 1 more spread evenly over the turn, wrapped into [-pi, pi)."""
    return [base] + [
        (base + 2.0 * math.pi * k / n + math.pi) % (2.0 * math.pi) - math.pi for k in range(1, n)
    ]


def experiments_of(ns: Options) -> list[Any]:
    """One experiment per controller, estimator, force, speed, seed and run-out phase (--phases:
    the driven rollers' high point against the driving ones', from the plant's), in that order."""
    from mts_core.experiment import Experiment

    base = float(ns.plant.config.testbed.runout_phase_driven)
    phases = runout_phases(base, ns.phases)
    has_runout = ns.profile == "testbed"  # a row's phase; NaN on a profile without run-out
    out = []
    for c in ns.controllers:
        for e in ns.estimators:
            for f in ns.forces:
                for v in ns.speeds:
                    for seed in ns.seeds:
                        for k, phase in enumerate(phases):
                            labels = {"controller": c, "estimator": e, "normal_force_n": f,
                                      "target_speed_mps": v, "seed": seed, "runout_phase_driven": phase if has_runout else math.nan,
                                      "sheet_source": ns.sheet_source}  # fmt: skip
                            out.append(
                                Experiment(
                                    controller=c,
                                    estimator=e,
                                    normal_force=f,
                                    target=v,
                                    seed=seed,
                                    profile=ns.profile,
                                    # the plant's own phase runs on the plant as given (its key unchanged)
                                    plant=(("testbed.runout_phase_driven", phase),) if k else (),
                                    controller_params=tuple(sorted(ns.controller_params.items())),
                                    estimator_params=tuple(sorted(ns.estimator_params.items())),
                                    sheet_source=ns.sheet_source,
                                    extra=labels,
                                )  # fmt: skip
                            )
    return out


def _num(r: dict[str, Any], key: str) -> float:
    v = r.get(key)
    return math.nan if v is None else float(v)


def why(run: dict[str, Any], steady_bar: float, whole_bar: float) -> str:
    """What makes ``run`` (an envelope row) miss its bars, from what its true error is made
    of (mts_core.analysis.metrics.error_mechanisms); '' when it meets them."""
    if not run.get("completed"):
        return "did not complete: no sheet measured"
    steady, whole = _num(run, "true_steady_rms_pct"), _num(run, "true_whole_rms_pct")
    if steady <= steady_bar and whole <= whole_bar:
        return ""
    if not (math.isfinite(steady) and math.isfinite(whole)):
        return "unknown: the run has no steady or whole-sheet figure (too short a window)"
    stall, start = _num(run, "true_stall_fraction"), _num(run, "true_start_share")
    turn, mean = _num(run, "true_turn_share"), _num(run, "true_mean_share")
    if not all(math.isfinite(x) for x in (stall, start, turn, mean)):
        return (
            "unknown: the run has no mechanism figures (a result stored before them, or too short a window)"
        )
    if stall >= STALLED:
        lo, hi = _num(run, "true_nip_force_min_n"), _num(run, "true_nip_force_max_n")
        swing = ""
        if math.isfinite(lo) and math.isfinite(hi):
            swing = (
                f"; the nip force swings {lo:.3f}-{hi:.3f} N (set {_num(run, 'normal_force_n'):g} N) and the grip "
                "mu N with it"
                if hi - lo > 0.01 * hi
                else f"; the nip force holds at {hi:.3f} N"
            )
        return (f"stick-slip: the sheet stalls (below half its target) {100 * stall:.0f} % of the sheet's "
                f"time{swing}: the nip's grip, not the law")  # fmt: skip
    out = []
    if whole > whole_bar and start >= SHARE:
        out.append(f"the sheet's start: its first 0.5 s carry {100 * start:.0f} % of the whole-sheet error")
    elif whole > whole_bar and steady <= steady_bar:
        out.append(
            "the sheet before its steady window (the learned feed-forwards converging; its first 0.5 s "
            f"carry {100 * start:.0f} % of the whole-sheet error)"
        )
    if steady > steady_bar:
        # both on the steady error's mean square: the ripple's share of the variance times the
        # variance's share of the mean square, beside the mean's
        ripple, bias = turn * (1.0 - mean), mean
        found = [
            (ripple, f"a ripple once per roller turn (run-out): {100 * ripple:.0f} % of the steady error"),
            (
                bias,
                f"a bias (steady mean {_num(run, 'true_steady_mean_pct'):+.2f} %): {100 * bias:.0f} % of it",
            ),
        ]
        found.sort(key=lambda p: -p[0])  # the larger share first
        named = [text for share, text in found if share >= MECHANISM]
        out += named or ["the loop: no one component (start, run-out, bias) carries the steady error"]
    return "; ".join(out) or "the loop"


def over_bars(run: dict[str, Any], steady_bar: float, whole_bar: float) -> float:
    """How far ``run`` is over its bars (the larger ratio; above 1 it misses); inf for a run
    that did not complete or lacks either figure (it is the worst a point can have, whatever
    the order of its seeds). A bar of 0 is met only by a figure of 0 (ratio 1)."""
    if not run.get("completed"):
        return math.inf
    ratios = []
    for col, bar in (("true_steady_rms_pct", steady_bar), ("true_whole_rms_pct", whole_bar)):
        v = _num(run, col)
        if not math.isfinite(v):
            return math.inf
        ratios.append(v / bar if bar > 0.0 else (1.0 if v <= 0.0 else math.inf))
    return max(ratios)


def point_rows(rows: list[dict[str, Any]], steady_bar: float, whole_bar: float) -> list[dict[str, Any]]:
    """Per combination and point: the worst over its seeds of each figure, whether every
    seed meets both bars (a run that did not complete never does), and why it does not: the
    mechanism of the seed furthest over its bars (:func:`why`; '' when the point meets)."""
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in LABELS[:4]), []).append(r)
    out = []
    for key, runs in groups.items():
        row: dict[str, Any] = dict(zip(LABELS[:4], key, strict=True))
        row["seeds"] = len({r.get("seed") for r in runs})
        row["runs"] = len(runs)  # seeds x run-out phases
        for col, *_ in FIGURES:
            vals = [abs(_num(r, col)) for r in runs]
            row[col] = max(vals) if all(math.isfinite(v) for v in vals) else math.nan
        row["meets"] = all(
            bool(r.get("completed"))
            and _num(r, "true_steady_rms_pct") <= steady_bar
            and _num(r, "true_whole_rms_pct") <= whole_bar
            for r in runs
        )
        worst = max(runs, key=lambda r: over_bars(r, steady_bar, whole_bar))
        row["worst_seed"] = worst.get("seed")
        row["worst_runout_phase_driven"] = worst.get("runout_phase_driven", math.nan)
        row["why"] = "" if row["meets"] else why(worst, steady_bar, whole_bar)
        out.append(row)
    return out


def plot_envelope(
    points: list[dict[str, Any]], controller: str, estimator: str, out: Path, title: str
) -> Path:
    """Heat maps of the three figures over force x speed for one combination."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.colors import LogNorm
    from matplotlib.patches import Rectangle

    sel = [p for p in points if p["controller"] == controller and p["estimator"] == estimator]
    forces = sorted({p["normal_force_n"] for p in sel})
    speeds = sorted({p["target_speed_mps"] for p in sel})
    at = {(p["normal_force_n"], p["target_speed_mps"]): p for p in sel}
    met = sum(p["meets"] for p in sel)
    fig, axes = plt.subplots(1, len(FIGURES), figsize=(5.2 * len(FIGURES), 4.4), constrained_layout=True)
    for ax, (col, label, scale, unit) in zip(axes, FIGURES, strict=True):
        grid = np.array(
            [[scale * at[(f, v)][col] if (f, v) in at else np.nan for v in speeds] for f in forces]
        )
        finite = grid[np.isfinite(grid) & (grid > 0)]
        lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (1e-3, 1.0)
        im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis_r",
                       norm=LogNorm(vmin=max(lo, 1e-4), vmax=max(hi, lo * 1.01, 1e-4)))  # fmt: skip
        for i, f in enumerate(forces):
            for j, v in enumerate(speeds):
                val = grid[i, j]
                ax.text(j, i, "n/a" if not np.isfinite(val) else f"{val:.2g}", ha="center", va="center",
                        fontsize=8, color="white" if np.isfinite(val) and val > np.sqrt(lo * hi) else "black")  # fmt: skip
                if (f, v) in at and at[(f, v)]["meets"]:
                    ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, ec="black", lw=2.5))
        ax.set_xticks(range(len(speeds)), [f"{1e3 * v:.0f}" for v in speeds])
        ax.set_yticks(range(len(forces)), [f"{f:g}" for f in forces])
        ax.set_xlabel("target sheet speed (mm/s)")
        ax.set_ylabel("normal force (N)")
        ax.set_title(f"{label} ({unit}), worst run")
        fig.colorbar(im, ax=ax, shrink=0.85)
    fig.suptitle(
        f"{controller}, estimator {estimator}: {title}; {met} of {len(sel)} points meet (framed in black)"
    )
    path = out / f"envelope_{controller}_{estimator}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run(ns: Options, argv: list[str]) -> int:
    if ns.verify and ns.engine == "graph":
        raise UsageError(
            "--verify re-runs core results on the graph; with --engine graph every run is one already"
        )
    if ns.phases > 1 and ns.profile != "testbed":
        raise UsageError(
            f"--phases {ns.phases} turns the test-bed's run-out: the {ns.profile} profile has none"
        )
    if ns.phases > 1 and ns.plant.config.testbed.runout_driven == 0.0:
        raise UsageError(
            f"--phases {ns.phases} turns the driven rollers' run-out: the plant has none (testbed.runout_driven 0)"
        )
    if ns.sheet_source != "estimate" and (ns.engine == "graph" or ns.verify):
        raise UsageError(
            f"--sheet-source {ns.sheet_source} is the core loop's ablation (a rig has no truth): "
            "the graph engine and --verify run the law on its estimate"
        )
    out, plant_file = mc_dir("envelope", ns, argv)
    exps = experiments_of(ns)
    t0 = time.monotonic()
    rows = run_mc(ns, exps, out, plant_file, f"envelope ({len(exps)} runs, {ns.engine} engine)")
    wall = time.monotonic() - t0
    if not rows:
        raise UsageError("no runs")
    write_table(rows, COLUMNS, out / "envelope")
    points = point_rows(rows, ns.steady_bar, ns.whole_bar)
    write_table(points, list(points[0]), out / "points")
    bars = f"steady <= {ns.steady_bar:g} %, whole sheet <= {ns.whole_bar:g} %"
    title = f"{ns.profile} profile, seeds {','.join(map(str, ns.seeds))}, {bars}"
    if ns.phases > 1:
        title += f", {ns.phases} run-out phases"
    if ns.sheet_source != "estimate":
        title += "; the law reading the plant's true sheet state (an ablation)"
    every = "every seed" if ns.phases == 1 else f"every seed at each of {ns.phases} run-out phases"
    print(f"{len(rows)} runs in {wall:.1f} s; a point meets when {every} has {bars}")
    if ns.phases == 1 and ns.profile == "testbed":
        tb = ns.plant.config.testbed
        print(f"  (one relative run-out phase, the plant's: driving {tb.runout_phase_driving:g} rad, driven "
              f"{tb.runout_phase_driven:g} rad; --phases N turns the driven one)")  # fmt: skip
    worst: list[dict[str, Any]] = []
    figures = []
    for c in ns.controllers:
        for e in ns.estimators:
            sel = [p for p in points if p["controller"] == c and p["estimator"] == e]
            met = sum(p["meets"] for p in sel)
            bad = sorted(
                sel,
                key=lambda p: (
                    -(p["true_whole_rms_pct"] if math.isfinite(p["true_whole_rms_pct"]) else math.inf)
                ),
            )
            worst += bad[: ns.worst]
            failing = [p for p in bad if not p["meets"]]
            print(
                f"{c:<9} {e:<9} {met:3d} of {len(sel)} points meet"
                + ("; those that do not, and why:" if failing else "")
            )
            for p in failing:
                at = f"seed {p['worst_seed']}" + (
                    f", run-out phase {p['worst_runout_phase_driven']:.2f} rad" if ns.phases > 1 else ""
                )
                print(f"  {p['normal_force_n']:g} N {1e3 * p['target_speed_mps']:.0f} mm/s "
                      f"{p['true_steady_rms_pct']:.2f} / {p['true_whole_rms_pct']:.2f} % ({at}): {p['why']}")  # fmt: skip
            figures.append(plot_envelope(points, c, e, out, title))
    if worst:
        write_table(worst, list(worst[0]), out / "worst")
    print(f"results: {out / 'envelope.csv'} (and .parquet), {out / 'points.csv'}, {out / 'worst.csv'}")
    print("figures: " + ", ".join(str(f) for f in figures))
    if ns.verify and ns.engine == "core":
        report = verify_on_graph(exps, rows, ns.verify, out, str(plant_file))
        largest = max((abs(float(point["true_steady_rms_pct_diff"])) for point in report), default=0.0)
        print(
            f"verify: {len(report)} graph runs, max |steady RMS core - graph| {largest:.1e} % ({out / 'verify.csv'})"
        )
    return 0
