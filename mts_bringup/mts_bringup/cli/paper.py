"""``mts paper``'s command line: its options, checked as they are read; the runs are
:mod:`mts_bringup.experiments.paper`'s."""

from __future__ import annotations

import argparse
from pathlib import Path

from mts_bringup.cli.options import add_overwrite_option, add_plant_options, parse_args, verb_parser
from mts_bringup.errors import guarded
from mts_bringup.experiments import paper


def build_parser() -> argparse.ArgumentParser:
    p = verb_parser("mts paper", paper.__doc__)
    p.add_argument("--out", type=Path, default=None, help="output directory (default runs/<timestamp>-paper)")
    p.add_argument("--workers", type=int, default=None, help="processes (default: one per core)")
    add_overwrite_option(p)
    add_plant_options(
        p,
        None,
        conditions={
            "contact.normal_force": "the paper's forces",
            "sheet.model": "the paper's figures, rigid and flexible",
            "profile": "each figure's own: ideal and testbed",
        },
    )
    return p


def main(argv: list[str]) -> int:
    p = build_parser()
    ns = parse_args(p, argv, laws=False)
    return guarded("paper", lambda: paper.run(ns))
