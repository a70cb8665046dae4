"""``mts step``'s command line: its options, checked as they are read; the runs are
:mod:`mts_bringup.experiments.step`'s."""

from __future__ import annotations

import argparse
from pathlib import Path

from mts_core.control import CONTROLLERS
from mts_core.scenarios import SCENARIOS

from mts_bringup.cli.options import (
    add_overwrite_option,
    add_plant_options,
    add_run_arguments,
    parse_args,
    verb_parser,
)
from mts_bringup.errors import guarded
from mts_bringup.experiments import step


def build_parser() -> argparse.ArgumentParser:
    p = verb_parser("mts step", step.__doc__)
    p.add_argument(
        "--controller", default="fuzzy4", choices=CONTROLLERS, help="one controller (default fuzzy4)"
    )
    p.add_argument(
        "--compare",
        default=None,
        help=f"comma-separated controllers to run side by side ({','.join(CONTROLLERS)})",
    )
    add_run_arguments(p)
    p.add_argument("--out", type=Path, default=None, help="output directory (default runs/<timestamp>-step)")
    add_plant_options(p, "plant profile (sim only): ideal, or testbed (the paper's rig; docs/plant.md)")
    p.add_argument(
        "--scenario",
        default="constant",
        choices=list(SCENARIOS),
        help="the run's timeline (sim only; docs/scenarios.md): "
        + "; ".join(f"{n}: {s.description}" for n, s in SCENARIOS.items()),
    )
    p.add_argument("--rig", action="store_true", help="on the hardware; feed each sheet by hand")
    add_overwrite_option(p)
    return p


def main(argv: list[str]) -> int:
    p = build_parser()
    ns = parse_args(p, argv)
    names = [c.strip() for c in ns.compare.split(",")] if ns.compare else [ns.controller]
    for n in names:
        if n not in CONTROLLERS:
            p.error(f"--compare: unknown controller {n!r} (one of {', '.join(CONTROLLERS)})")
    return guarded("step", lambda: step.run(ns, names))
