"""The line table's check (mts_core.estimation.tablecheck) over the operating envelope: every
point of 0.1/0.3/0.5/0.7/1.0 N x 30/60/90/120/150 mm/s at --seeds, on the test-bed profile
(its 1 kHz DAQ) through the core loop, each sheet read once through its own table (the
simulated sheet's line positions, given to the estimator as a table file, so it is checked)
and once through seed 0's (the shipped config/line_lut.csv). Prints, per force, how many runs
the check called match, mismatch and pending for each table; the own table must never be a
mismatch, and the other table never a match. Exit status 1 when either happens. Run:

    mts bench check_line_table [--seeds 1,2] [--estimator fused] [--controller fuzzy2]
"""

from __future__ import annotations

import argparse
import collections
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

FORCES = (0.1, 0.3, 0.5, 0.7, 1.0)
SPEEDS = (0.03, 0.06, 0.09, 0.12, 0.15)


def own_table(seed: int, out: Path) -> str:
    """The simulated sheet of plant seed ``seed``'s true line positions, as a table file."""
    from mts_core.estimation.lut import LineTable, save_lut
    from mts_core.plant import Plant, load_plant_config

    path = out / f"own_{seed}.csv"
    save_lut(LineTable.from_pattern(Plant(load_plant_config(None), seed=seed).lines), path)
    return str(path)


def one(job: tuple[str, str, float, float, int, str, str]) -> tuple[str, float, str]:
    from mts_core.experiment import Experiment, run_experiment

    which, controller, force, speed, seed, estimator, table = job
    m = run_experiment(Experiment(controller=controller, profile="testbed", estimator=estimator,
                                  normal_force=force, target=speed, seed=seed, table=table))  # fmt: skip
    return which, force, str(m.get("line_table"))


def main(argv: list[str] | None = None) -> int:
    from mts_bringup.graph.files import config_dir

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--seeds",
        default="1,2",
        help="plant seeds, comma-separated (default 1,2; seed 0 is the shipped table's)",
    )
    ap.add_argument("--estimator", default="fused", help="estimator method (default fused)")
    ap.add_argument("--controller", default="fuzzy2", help="controller (default fuzzy2)")
    a = ap.parse_args(argv)
    seeds = [int(s) for s in a.seeds.split(",") if s.strip()]
    shipped = str(config_dir() / "line_lut.csv")
    with tempfile.TemporaryDirectory() as d:
        own = {s: own_table(s, Path(d)) for s in seeds}
        jobs = [(which, a.controller, f, v, s, a.estimator, own[s] if which == "own" else shipped)
                for which in ("own", "seed 0's") for f in FORCES for v in SPEEDS for s in seeds]  # fmt: skip
        with ProcessPoolExecutor() as ex:
            results = list(ex.map(one, jobs))
    counts: dict[tuple[str, float], collections.Counter[str]] = collections.defaultdict(collections.Counter)
    for which, force, verdict in results:
        counts[(which, force)][verdict] += 1
    print(f"line table check, {a.controller} on {a.estimator}, test-bed, seeds {a.seeds}, "
          f"{len(SPEEDS)} speeds per force: match / mismatch / pending")  # fmt: skip
    bad = 0
    for which in ("own", "seed 0's"):
        for f in FORCES:
            c = counts[(which, f)]
            print(f"  {which:>8} table, {f:.1f} N: {c['match']:3d} / {c['mismatch']:3d} / {c['pending']:3d}")
        wrong = "mismatch" if which == "own" else "match"
        bad += sum(counts[(which, f)][wrong] for f in FORCES)
    print(
        "ok: no own table called a mismatch, no other table a match"
        if not bad
        else f"FAILED: {bad} wrong verdicts"
    )
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
