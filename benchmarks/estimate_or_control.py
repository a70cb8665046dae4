"""Whose miss is it, the estimate's or the control's? Each point of the envelope run twice on
the core loop, the same plant, sheet and seed: once as the graph runs it (the law reads the
estimator's sheet speed and acceleration), once with the law reading the plant's true ones
(``Experiment(sheet_source="truth")``, ``mts envelope --sheet-source truth``: the estimator still runs, and its presence and
quality still gate the law and set the windows, so only what the law reads differs). A rig
has no truth: this is an ablation of the simulator, with no graph twin.

For each point, the worst of --seeds (by how far past the bars, as ``mts envelope`` picks
it): true steady-window RMS / whole-sheet RMS in %, with the estimate and with the truth,
each with its distance to the bars (``x``: the larger of steady / its bar and whole / its
bar; above 1 it misses), and the verdict:

* ``meets``: the bars hold with the estimate and with the truth;
* ``the estimate``: they miss with it and hold with the truth;
* ``the control``: they miss with the truth too: no better estimate mends the point alone
  (the law, its feed-forwards and what they can learn in time decide it; how much nearer
  the truth brings it, the two ``x`` say: fuzzy2 on the counted lines at 0.7 N / 60 mm/s
  goes from x 36.2 to x 1.2, the estimate's mostly and not only);
* ``the estimate helps``: they hold with the estimate and miss with the truth (the law's
  defaults are tuned on the estimate's lag and noise).

Run:

    mts bench estimate_or_control [--controller fuzzy4] [--estimator fused]
        [--forces 0.2,0.3] [--speeds 0.09,0.12,0.15] [--seeds 0,1,2] [--steady-bar 0.3]
        [--whole-bar 0.5] [--jobs N]

Exit status 0 (a table of findings, not a pass mark); 2 for a bad option, naming it.
"""

from __future__ import annotations

import argparse
import math
import os
from concurrent.futures import ProcessPoolExecutor
from typing import Any

SOURCES = ("estimate", "truth")


def one(job: tuple[str, str, float, float, int, str]) -> dict[str, Any]:
    """One run's envelope row (its labels and metrics, mts_core.experiment.labelled), with
    ``sheet_source`` among its labels."""
    from mts_core.experiment import Experiment, run_experiment

    controller, estimator, force, speed, seed, source = job
    labels = {"controller": controller, "estimator": estimator, "normal_force_n": force,
              "target_speed_mps": speed, "seed": seed, "sheet_source": source}  # fmt: skip
    return run_experiment(Experiment(controller=controller, profile="testbed", estimator=estimator,
                                     normal_force=force, target=speed, seed=seed, sheet_source=source,
                                     extra=labels))  # fmt: skip


def verdict(est: bool, tru: bool) -> str:
    """The point's verdict from whether it meets the bars with the estimate and the truth."""
    if est:
        return "meets" if tru else "the estimate helps"
    return "the estimate" if tru else "the control"


def main(argv: list[str] | None = None) -> int:
    from mts_bringup.cli.options import number, number_list, seed_list
    from mts_bringup.experiments.envelope import over_bars, point_rows
    from mts_bringup.experiments.options import FORCE_RANGE, TARGET_SPEED_RANGE
    from mts_core.control.laws import CONTROLLERS
    from mts_core.estimation.counting import METHODS

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--controller", default="fuzzy4", choices=CONTROLLERS)
    ap.add_argument("--estimator", default="fused", choices=METHODS)
    ap.add_argument("--forces", type=number_list("forces (N)", *FORCE_RANGE), default="0.2,0.3",
                    help="N (default 0.2,0.3)")  # fmt: skip
    ap.add_argument("--speeds", type=number_list("speeds (m/s)", *TARGET_SPEED_RANGE), default="0.09,0.12,0.15",
                    help="m/s (default 0.09,0.12,0.15)")  # fmt: skip
    ap.add_argument("--seeds", type=seed_list, default="0,1,2")
    ap.add_argument(
        "--steady-bar", type=number("steady bar (%)", 0.0, 100.0), default=0.3, help="%% (default 0.3)"
    )
    ap.add_argument(
        "--whole-bar", type=number("whole bar (%)", 0.0, 100.0), default=0.5, help="%% (default 0.5)"
    )
    ap.add_argument("--jobs", type=number("jobs", 1, 1024, integer=True), default=os.cpu_count() or 1)
    ns = ap.parse_args(argv)
    jobs = [
        (ns.controller, ns.estimator, f, v, s, src)
        for f in ns.forces
        for v in ns.speeds
        for s in ns.seeds
        for src in SOURCES
    ]
    with ProcessPoolExecutor(ns.jobs) as pool:
        rows = list(pool.map(one, jobs))
    seeds = ",".join(str(s) for s in ns.seeds)
    print(f"{ns.controller} on the {ns.estimator} estimate, test-bed profile, seeds {seeds}: true steady / "
          f"whole-sheet RMS % of the worst seed (bars {ns.steady_bar} / {ns.whole_bar} %), the law reading the "
          "estimate and the truth")  # fmt: skip
    print(f"{'N':>5}{'mm/s':>6}  {'estimate':>24}  {'truth':>24}  verdict")
    # per source and point, as mts envelope takes them: whether every seed meets the bars,
    # and the seed furthest over them (its figures printed, and how far over: x)
    run = {(r["sheet_source"], r["normal_force_n"], r["target_speed_mps"], r["seed"]): r for r in rows}
    point = {
        (src, p["normal_force_n"], p["target_speed_mps"]): p
        for src in SOURCES
        for p in point_rows([r for r in rows if r["sheet_source"] == src], ns.steady_bar, ns.whole_bar)
    }
    counts: dict[str, int] = {}
    for f in ns.forces:
        for v in ns.speeds:
            cells = []
            for src in SOURCES:
                p = point[(src, f, v)]
                r = run[(src, f, v, p["worst_seed"])]
                o = over_bars(r, ns.steady_bar, ns.whole_bar)
                cells.append(f"{r.get('true_steady_rms_pct', math.nan):>6.2f} / "
                             f"{r.get('true_whole_rms_pct', math.nan):<5.2f} x{o:<5.2f} (s{p['worst_seed']})")  # fmt: skip
            why = verdict(point[("estimate", f, v)]["meets"], point[("truth", f, v)]["meets"])
            counts[why] = counts.get(why, 0) + 1
            print(f"{f:>5g}{v * 1e3:>6.0f}  {cells[0]}  {cells[1]}  {why}")
    print("points: " + ", ".join(f"{k} {n}" for k, n in sorted(counts.items())))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
