"""Whose miss is it, the estimate's or the control's? Each point of the envelope run twice on
the core loop, the same plant, sheet and seed: once as the graph runs it (the law reads the
estimator's sheet speed and acceleration), once with the law reading the plant's true ones
(``run_closed_loop(sheet_source="truth")``: the estimator still runs, and its presence and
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
import os
from concurrent.futures import ProcessPoolExecutor
from typing import Any

SOURCES = ("estimate", "truth")


def one(job: tuple[str, str, float, float, int, str]) -> tuple[float, float, int, str, float, float]:
    """(force, speed, seed, source, true steady RMS %, true whole-sheet RMS %) of one run."""
    from mts_core.experiment import Experiment, closed_loop_run, metrics_of

    controller, estimator, force, speed, seed, source = job
    exp = Experiment(controller=controller, profile="testbed", estimator=estimator,
                     normal_force=force, target=speed, seed=seed)  # fmt: skip
    m = metrics_of(closed_loop_run(exp, sheet_source=source), exp.steady_fraction)
    nan = float("nan")
    return (
        force,
        speed,
        seed,
        source,
        float(m.get("true_steady_rms_pct", nan)),
        float(m.get("true_whole_rms_pct", nan)),
    )


def over(steady: float, whole: float, steady_bar: float, whole_bar: float) -> float:
    """How far past the bars a run is (> 1: it misses); NaN counts as missing by far."""
    r = max(steady / steady_bar, whole / whole_bar)
    return r if r == r else float("inf")


def verdict(est: float, tru: float) -> str:
    """The point's verdict from the worst runs' ``over`` with the estimate and the truth."""
    if est <= 1.0:
        return "meets" if tru <= 1.0 else "the estimate helps"
    return "the estimate" if tru <= 1.0 else "the control"


def floats(text: str, name: str) -> list[float]:
    """``text``'s comma-separated numbers, at least one, each > 0 (ValueError naming --NAME)."""
    try:
        out = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ValueError(f"--{name} {text!r} must be numbers separated by commas") from None
    if not out or any(not (x > 0.0) for x in out):
        raise ValueError(f"--{name} {text!r}: at least one, each > 0")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--controller", default="fuzzy4")
    ap.add_argument("--estimator", default="fused")
    ap.add_argument("--forces", default="0.2,0.3", help="N (default 0.2,0.3)")
    ap.add_argument("--speeds", default="0.09,0.12,0.15", help="m/s (default 0.09,0.12,0.15)")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--steady-bar", type=float, default=0.3, help="%% (default 0.3)")
    ap.add_argument("--whole-bar", type=float, default=0.5, help="%% (default 0.5)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ns = ap.parse_args(argv)
    try:
        forces, speeds = floats(ns.forces, "forces"), floats(ns.speeds, "speeds")
    except ValueError as e:
        ap.error(str(e))  # exit status 2, as argparse's own
    try:
        seeds = [int(x) for x in ns.seeds.split(",") if x.strip()]
    except ValueError:
        ap.error(f"--seeds {ns.seeds!r} must be integers separated by commas")
    if not seeds:
        ap.error(f"--seeds {ns.seeds!r} names no seed")
    from mts_core.control.laws import CONTROLLERS
    from mts_core.estimation.counting import METHODS

    if ns.controller not in CONTROLLERS:
        ap.error(f"--controller {ns.controller!r} must be one of {', '.join(CONTROLLERS)}")
    if ns.estimator not in METHODS:
        ap.error(f"--estimator {ns.estimator!r} must be one of {', '.join(METHODS)}")
    jobs = [
        (ns.controller, ns.estimator, f, v, s, src)
        for f in forces
        for v in speeds
        for s in seeds
        for src in SOURCES
    ]
    with ProcessPoolExecutor(max(1, ns.jobs)) as pool:
        results = list(pool.map(one, jobs))
    print(f"{ns.controller} on the {ns.estimator} estimate, test-bed profile, seeds {ns.seeds}: true steady / "
          f"whole-sheet RMS % of the worst seed (bars {ns.steady_bar} / {ns.whole_bar} %), the law reading the "
          "estimate and the truth")  # fmt: skip
    print(f"{'N':>5}{'mm/s':>6}  {'estimate':>24}  {'truth':>24}  verdict")
    worst: dict[tuple[float, float, str], tuple[float, Any]] = {}
    for f, v, s, src, st, wh in results:
        key = (f, v, src)
        o = over(st, wh, ns.steady_bar, ns.whole_bar)
        if key not in worst or o > worst[key][0]:
            worst[key] = (o, (s, st, wh))
    counts: dict[str, int] = {}
    for f in forces:
        for v in speeds:
            (oe, (se, ste, whe)), (ot, (stseed, stt, wht)) = worst[(f, v, "estimate")], worst[(f, v, "truth")]
            why = verdict(oe, ot)
            counts[why] = counts.get(why, 0) + 1
            print(f"{f:>5g}{v * 1e3:>6.0f}  {ste:>6.2f} / {whe:<5.2f} x{oe:<5.2f} (s{se})"
                  f"  {stt:>6.2f} / {wht:<5.2f} x{ot:<5.2f} (s{stseed})  {why}")  # fmt: skip
    print("points: " + ", ".join(f"{k} {n}" for k, n in sorted(counts.items())))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
