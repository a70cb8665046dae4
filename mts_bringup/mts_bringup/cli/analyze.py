"""``mts analyze``'s command line: its options, checked as they are read; the runs are
:mod:`mts_bringup.experiments.analyze`'s."""

from __future__ import annotations

import argparse
from pathlib import Path

from mts_core.bag.reader import BagError

from mts_bringup.cli.options import verb_parser
from mts_bringup.errors import guarded
from mts_bringup.experiments import analyze


def build_parser() -> argparse.ArgumentParser:
    p = verb_parser("mts analyze", analyze.__doc__)
    p.add_argument("bag", type=Path, help="a rosbag2 MCAP bag directory or .mcap file")
    p.add_argument("--out", type=Path, default=None, help="output directory (default: the bag's parent)")
    p.add_argument(
        "--target", type=float, default=None, help="target sheet speed, m/s (default: from controller/state)"
    )
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    return p


def main(argv: list[str]) -> int:
    ns = build_parser().parse_args(argv)
    return guarded("analyze", lambda: analyze.run(ns), usage=(ValueError, FileNotFoundError, BagError))
