"""``mts demo``'s command line: its options, checked as they are read; the runs are
:mod:`mts_bringup.experiments.demo`'s."""

from __future__ import annotations

import argparse
from pathlib import Path

from mts_core.control import CONTROLLERS

from mts_bringup.cli.options import (
    add_overwrite_option,
    add_plant_options,
    add_run_arguments,
    parse_args,
    verb_parser,
)
from mts_bringup.errors import guarded
from mts_bringup.experiments import demo


def build_parser() -> argparse.ArgumentParser:
    p = verb_parser("mts demo", demo.__doc__)
    p.add_argument("--out", type=Path, default=None, help="output directory (default runs/<timestamp>-demo)")
    p.add_argument(
        "--controller",
        default="fuzzy4",
        choices=CONTROLLERS,
        help="controller (default fuzzy4)",
    )
    add_run_arguments(p)
    add_plant_options(
        p,
        "plant profile (sim only): testbed (the paper's rig, its sensing and disturbances; "
        "docs/plant.md) or ideal (clean physics)",
        default="testbed",
    )
    p.add_argument(
        "--rig", action="store_true", help="run on the hardware (backends hw); feed the sheet by hand"
    )
    p.add_argument("--verbose", action="store_true", help="show every node's log lines")
    add_overwrite_option(p)
    return p


def main(argv: list[str]) -> int:
    p = build_parser()
    ns = parse_args(p, argv)
    return guarded("demo", lambda: demo.run(ns))
