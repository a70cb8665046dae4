"""``mts sweep``'s command line: its options, checked as they are read; the runs are
:mod:`mts_bringup.experiments.sweep`'s."""

from __future__ import annotations

import argparse
from pathlib import Path

from mts_bringup.cli.options import (
    add_batch_options,
    add_estimator_option,
    add_overwrite_option,
    add_plant_options,
    number,
    number_list,
    parse_args,
    verb_parser,
)
from mts_bringup.errors import guarded
from mts_bringup.experiments import sweep
from mts_bringup.experiments.options import SEED_RANGE


def build_parser() -> argparse.ArgumentParser:
    p = verb_parser("mts sweep", sweep.__doc__)
    p.add_argument(
        "--forces",
        type=number_list("forces (N)", 0.0, 20.0),
        default="0.1,0.3,0.7,1.0",
        help="total normal forces, N, comma-separated",
    )
    p.add_argument(
        "--speeds",
        type=number_list("speeds (m/s)", 0.001, 0.3),
        default="0.03,0.06,0.12,0.15",
        help="roller surface speeds, m/s, comma-separated (at most the stepper's max_speed 0.3)",
    )
    p.add_argument("--model", default="rigid", choices=["rigid", "flexible"], help="sheet model (sim only)")
    p.add_argument(
        "--seed",
        type=number("seed", *SEED_RANGE, integer=True),
        default=0,
        help="plant random seed (sim only)",
    )
    p.add_argument("--out", type=Path, default=None, help="output directory (default runs/<timestamp>-sweep)")
    p.add_argument(
        "--sim-seconds",
        type=number("sim-seconds (s)", 0.01, 600.0),
        default=1.0,
        help="simulated time per run, s (sim only; the slip is steady well before; default 1.0)",
    )
    p.add_argument(
        "--period",
        type=number("period (s)", 1e-4, 0.1),
        default=0.005,
        help="sim only: plant sample period, s (open loop needs no 500 Hz; default 0.005)",
    )
    add_plant_options(
        p,
        "plant profile (sim only): ideal, or testbed (the paper's rig; docs/plant.md)",
        conditions={"contact.normal_force": "--forces", "sheet.model": "--model"},
    )
    p.add_argument("--rig", action="store_true", help="on the hardware: the operator sets each force")
    p.add_argument(
        "--force-tolerance",
        type=number("force-tolerance (N)", 1e-4, 10.0),
        default=0.05,
        help="rig: accepted force error, N",
    )
    add_estimator_option(p)
    add_overwrite_option(p)
    add_batch_options(p)
    return p


def main(argv: list[str]) -> int:
    p = build_parser()
    ns = parse_args(p, argv, controller=False)
    forces, speeds = ns.forces, ns.speeds
    return guarded("sweep", lambda: sweep.run(ns, forces, speeds, argv))
