"""``mts robust``'s command line: its options, checked as they are read; the runs are
:mod:`mts_bringup.experiments.robust`'s."""

from __future__ import annotations

import argparse

from mts_core.control import CONTROLLERS

from mts_bringup.cli.options import (
    add_set_options,
    add_verify_option,
    controller_list,
    number,
    parse_args,
    verb_parser,
)
from mts_bringup.errors import guarded
from mts_bringup.experiments import robust


def build_parser() -> argparse.ArgumentParser:
    p = verb_parser("mts robust", robust.__doc__)
    p.add_argument(
        "--controller",
        type=controller_list,
        default="pi,fuzzy2,fuzzy4",
        help=f"controllers, comma-separated, of {', '.join(CONTROLLERS)} (default pi,fuzzy2,fuzzy4)",
    )
    p.add_argument(
        "--worst",
        type=number("worst", 0, 1000, integer=True),
        default=5,
        help="worst samples listed per controller (default 5)",
    )
    add_set_options(p, samples=100)
    add_verify_option(
        p,
        "re-run this many of the results (best and worst RMS in turn) as recorded graph runs "
        "and report the difference (verify.csv; default 0)",
    )
    return p


def main(argv: list[str]) -> int:
    p = build_parser()
    ns = parse_args(p, argv)
    return guarded("robust", lambda: robust.run(ns, argv))
