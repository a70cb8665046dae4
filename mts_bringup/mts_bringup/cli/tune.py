"""``mts tune``'s command line: its options, checked as they are read; the runs are
:mod:`mts_bringup.experiments.tune`'s."""

from __future__ import annotations

import argparse

from mts_bringup.cli.options import add_set_options, add_verify_option, number, parse_args, verb_parser
from mts_bringup.errors import guarded
from mts_bringup.experiments import tune
from mts_bringup.experiments.tune import OBJECTIVES, TUNABLE


def build_parser() -> argparse.ArgumentParser:
    p = verb_parser("mts tune", tune.__doc__)
    p.add_argument("--controller", required=True, choices=TUNABLE, help="the law to tune")
    p.add_argument(
        "--objective", default="p95_rms", choices=list(OBJECTIVES), help="what is minimised (default p95_rms)"
    )
    p.add_argument(
        "--trials",
        type=number("trials", 1, 10000, integer=True),
        default=20,
        help="optuna trials (the hand design is the first; default 20)",
    )
    add_verify_option(p, "re-run this many points of the tuned law as recorded graph runs (default 0)")
    add_set_options(p, samples=20)
    return p


def main(argv: list[str]) -> int:
    p = build_parser()
    ns = parse_args(p, argv)
    tuned = {"kp", "ki"} if ns.controller == "pi" else {"rule_base_dir", f"{ns.controller}_file"}
    clash = sorted(tuned & set(ns.controller_params))
    if clash:
        p.exit(2, f"mts tune: --set controller.{clash[0]}: mts tune tunes it\n")
    return guarded("tune", lambda: tune.run(ns, argv))
