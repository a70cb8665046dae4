"""``mts envelope``'s command line: its options, checked as they are read; the runs are
:mod:`mts_bringup.experiments.envelope`'s."""

from __future__ import annotations

import argparse
from pathlib import Path

from mts_core.simulation.closed_loop import SHEET_SOURCES

from mts_bringup.cli.options import (
    add_batch_options,
    add_overwrite_option,
    add_plant_options,
    add_verify_option,
    controller_list,
    estimator_list,
    number,
    number_list,
    parse_args,
    seed_list,
    verb_parser,
)
from mts_bringup.errors import guarded
from mts_bringup.experiments import envelope
from mts_bringup.experiments.envelope import FORCES, SPEEDS
from mts_bringup.experiments.options import FORCE_RANGE, TARGET_SPEED_RANGE


def build_parser() -> argparse.ArgumentParser:
    p = verb_parser("mts envelope", envelope.__doc__)
    p.add_argument("--controllers", type=controller_list, default="fuzzy2,fuzzy4",
                   help="controllers, comma-separated (default fuzzy2,fuzzy4)")  # fmt: skip
    p.add_argument("--estimators", type=estimator_list, default="fused,counting",
                   help="estimator methods, comma-separated: kalman, counting, fused (default fused,counting)")  # fmt: skip
    p.add_argument("--forces", type=number_list("forces (N)", *FORCE_RANGE), default=FORCES,
                   help=f"normal forces, N (default {FORCES})")  # fmt: skip
    p.add_argument("--speeds", type=number_list("speeds (m/s)", *TARGET_SPEED_RANGE), default=SPEEDS,
                   help=f"target sheet speeds, m/s (default {SPEEDS})")  # fmt: skip
    p.add_argument("--seeds", type=seed_list, default="0", help="plant seeds, comma-separated (default 0)")
    p.add_argument("--steady-bar", type=number("steady bar (%)", 0.0, 100.0), default=0.3,
                   help="a point meets with steady RMS at or below this, %% (default 0.3)")  # fmt: skip
    p.add_argument("--whole-bar", type=number("whole bar (%)", 0.0, 100.0), default=0.5,
                   help="... and whole-sheet RMS at or below this, %% (default 0.5)")  # fmt: skip
    p.add_argument("--phases", type=number("phases", 1, 36, integer=True), default=1,
                   help="relative run-out phases each seed runs at (test-bed; the driven rollers' phase turned): "
                        "the plant's and N - 1 more evenly over the turn; a point meets when all do (default 1: the "
                        "plant's alone)")  # fmt: skip
    p.add_argument("--sheet-source", choices=SHEET_SOURCES, default="estimate",
                   help="what the law reads as the sheet's speed: estimate (as a rig runs it; default) or truth "
                        "(the plant's, an ablation: core engine only)")  # fmt: skip
    p.add_argument("--worst", type=number("worst", 0, 1000, integer=True), default=5,
                   help="worst points listed per combination (default 5)")  # fmt: skip
    add_plant_options(
        p,
        "plant profile: testbed (the paper's rig: its sensing chain, run-out, adjuster, drag; default) or ideal",
        default="testbed",
        conditions={"contact.normal_force": "--forces", "sheet.model": "rigid in an envelope"},
    )
    add_batch_options(p)
    add_verify_option(p, "re-run this many results (best and worst steady RMS in turn) as recorded "
                         "lockstep graph runs and report the difference (verify.csv; default 0)")  # fmt: skip
    p.add_argument(
        "--out", type=Path, default=None, help="batch directory (default runs/<timestamp>-envelope)"
    )
    add_overwrite_option(p)
    return p


def main(argv: list[str]) -> int:
    p = build_parser()
    ns = parse_args(p, argv)
    return guarded("envelope", lambda: envelope.run(ns, argv))
