"""``mts identify record|fit``'s command line: its options, checked as they are read; the
protocol's runs are :mod:`mts_bringup.experiments.identify`'s and the fit
:mod:`mts_bringup.experiments.identify_fit`'s."""

from __future__ import annotations

import argparse
from pathlib import Path

from mts_bringup.cli.options import (
    add_overwrite_option,
    add_plant_options,
    number,
    number_list,
    parse_args,
    verb_parser,
)
from mts_bringup.errors import guarded, refused
from mts_bringup.experiments import identify, identify_fit
from mts_bringup.experiments.options import SEED_RANGE


def record_parser() -> argparse.ArgumentParser:
    from mts_core.identification.protocol import DEFAULT_FORCES, DEFAULT_SPEEDS

    p = verb_parser("mts identify record", identify.__doc__)
    p.add_argument(
        "--out", type=Path, default=None, help="output directory (default runs/<timestamp>-identify)"
    )
    p.add_argument(
        "--forces",
        type=number_list("forces (N)", *identify.FORCE_LIMITS),
        default=list(DEFAULT_FORCES),
        help="normal force levels, N (default " + ",".join(map(str, DEFAULT_FORCES)) + ")",
    )
    p.add_argument(
        "--speeds",
        type=number_list("speeds (m/s)", *identify.SPEED_LIMITS),
        default=list(DEFAULT_SPEEDS),
        help="roller speeds, m/s (default " + ",".join(map(str, DEFAULT_SPEEDS)) + ")",
    )
    p.add_argument(
        "--rig", action="store_true", help="on the hardware: set each force by hand, feed each sheet"
    )
    p.add_argument(
        "--force-tolerance",
        type=number("force-tolerance (N)", 1e-4, 10.0),
        default=0.02,
        help="rig: how close the load cells must read each force, N (default 0.02)",
    )
    p.add_argument("--seed", type=number("seed", *SEED_RANGE, integer=True), default=0,
                   help="plant random seed (sim only)")  # fmt: skip
    add_plant_options(p, "plant profile (sim only)", default="testbed")
    add_overwrite_option(p)
    p.add_argument("--verbose", action="store_true", help="the nodes' output on the terminal")
    return p


def record(argv: list[str]) -> int:
    p = record_parser()
    ns = parse_args(p, argv, laws=False)
    return guarded("identify record", lambda: identify.run(ns))


def fit_parser() -> argparse.ArgumentParser:
    p = verb_parser("mts identify fit", identify_fit.__doc__)
    p.add_argument(
        "inputs",
        nargs="+",
        type=Path,
        metavar="DIR_OR_BAG",
        help="an `mts identify record` directory, or its bag (directory or .mcap)",
    )
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--plant", type=Path, default=None, metavar="FILE",
                   help="the config the unfitted parameters come from (geometry, inertias, friction "
                        "coefficients, the sheet; default: the shipped plant.yaml)")  # fmt: skip
    p.add_argument("--holdout", type=number("holdout", 0, 100, integer=True), default=4,
                   help="every Nth sheet segment (with the rollers segment before it) is kept out of the fit "
                        "and scored: the validation (default 4; 0: fit on everything, no validation)")  # fmt: skip
    p.add_argument(
        "--seed",
        type=number("seed", *SEED_RANGE, integer=True),
        default=0,
        help="the twin's device-noise seed for the replay (default 0)",
    )
    add_overwrite_option(p)
    return p


def fit_main(argv: list[str]) -> int:
    ns = fit_parser().parse_args(argv)
    return guarded("identify fit", lambda: identify_fit.run(ns))


def build_parser() -> argparse.ArgumentParser:
    """Both subcommands' options under one parser (what tab completion reads; each
    subcommand parses its own command line)."""
    p = argparse.ArgumentParser(prog="mts identify")
    sub = p.add_subparsers(dest="verb")
    sub.add_parser("record", parents=[record_parser()], add_help=False)
    sub.add_parser("fit", parents=[fit_parser()], add_help=False)
    return p


# -- dispatch ------------------------------------------------------------------------------
def main(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: mts identify record|fit [options]   (mts identify VERB --help)\n\n"
              "  record  run the identification protocol, recorded (simulated rig, or --rig)\n"
              "  fit     fit the test-bed plant to identification bags: plant.yaml, fit.csv, report.html")  # fmt: skip
        return 0 if argv else 2
    verb, rest = argv[0], argv[1:]
    if verb == "record":
        return record(rest)
    if verb == "fit":
        return fit_main(rest)
    return refused("identify", f"unknown verb {verb!r} (record, fit)")
