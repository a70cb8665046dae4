"""The operating envelope on the core engine: steady and whole-sheet RMS of the TRUE sheet
speed over normal force x target speed, per controller and estimator (test-bed profile).

  python benchmarks/bench_envelope.py [--controllers fuzzy2,fuzzy4] [--estimators fused,counting]
                                      [--forces 0.1,0.3,0.5,0.7,1.0] [--speeds 0.03,...] [--seed 0]

Prints a markdown table per (controller, estimator): "steady % / whole %" per point, bold
where it meets steady <= 0.3 % and whole <= 0.5 % (issue 25's bar), and how many do. The
figures in docs/estimator.md come from this script.
"""

from __future__ import annotations

import argparse
import time

from mts_core.experiment import Experiment, run_experiment

STEADY_BAR, WHOLE_BAR = 0.3, 0.5  # %


def floats(text: str) -> list[float]:
    return [float(x) for x in text.split(",") if x.strip()]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--controllers", default="fuzzy2,fuzzy4")
    p.add_argument("--estimators", default="fused,counting")
    p.add_argument("--forces", type=floats, default=[0.1, 0.3, 0.5, 0.7, 1.0])
    p.add_argument("--speeds", type=floats, default=[0.03, 0.06, 0.09, 0.12, 0.15])
    p.add_argument("--profile", default="testbed")
    p.add_argument("--seed", type=int, default=0)
    ns = p.parse_args()
    for controller in ns.controllers.split(","):
        for estimator in ns.estimators.split(","):
            t0 = time.monotonic()
            rows, met = [], 0
            for force in ns.forces:
                cells = []
                for speed in ns.speeds:
                    m = run_experiment(
                        Experiment(
                            controller=controller,
                            profile=ns.profile,
                            estimator=estimator,
                            normal_force=force,
                            target=speed,
                            seed=ns.seed,
                        )  # fmt: skip
                    )
                    s, w = (
                        m.get("true_steady_rms_pct", float("nan")),
                        m.get("true_whole_rms_pct", float("nan")),
                    )
                    good = s <= STEADY_BAR and w <= WHOLE_BAR
                    met += good
                    cell = f"{s:.2f} / {w:.2f}"
                    cells.append(f"**{cell}**" if good else cell)
                rows.append(f"| {force} | " + " | ".join(cells) + " |")
            n = len(ns.forces) * len(ns.speeds)
            print(f"\n{controller}, --estimator {estimator}, {ns.profile} profile, seed {ns.seed}: "
                  f"{met} of {n} meet ({time.monotonic() - t0:.1f} s)\n")  # fmt: skip
            print("| N \\ mm/s | " + " | ".join(f"{v * 1e3:.0f}" for v in ns.speeds) + " |")
            print("|---|" + "---|" * len(ns.speeds))
            print("\n".join(rows))


if __name__ == "__main__":
    main()
