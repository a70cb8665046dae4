"""The command-line options the experiment verbs share, and what they mean for a run.

Every value is checked by argparse while the command line is read: a bad one is refused with
the reason on stderr and exit status 2 before a graph, a batch or an output directory exists.
The runs these options drive are :mod:`mts_bringup.experiments.common`'s.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import Any

# Argument limits of the experiment verbs (SI units). They are those of the node parameters
# the values end up in: sim_plant normal_force and seed, fuzzy_controller target_speed (at most
# its max_speed 0.2 m/s), stepper_driver max_speed (0.3 m/s, open-loop sweeps).
FORCE_RANGE = (0.01, 20.0)  # N, total nip normal force of a closed-loop run
TARGET_SPEED_RANGE = (0.001, 0.2)  # m/s
SEED_RANGE = (0, 2**31 - 1)

# the simulated plant's profiles: config/graph.yaml plant_profiles, mts_core.plant.config.PROFILES
PLANT_PROFILES = ("ideal", "testbed")


def number(what: str, lo: float, hi: float, integer: bool = False) -> Callable[[str], Any]:
    """An argparse ``type``: a finite number (an integer if ``integer``) in [lo, hi]. A bad
    value is refused by argparse before anything starts: the reason on stderr, exit 2."""

    def parse(text: str) -> float | int:
        try:
            v: float | int = int(text) if integer else float(text)
        except ValueError:
            kind = "an integer" if integer else "a number"
            raise argparse.ArgumentTypeError(f"{what} must be {kind}, got {text!r}") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{what} must be finite, got {text}")
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{what} = {text} is outside [{lo}, {hi}]")
        return v

    return parse


def number_list(what: str, lo: float, hi: float) -> Callable[[str], list[float]]:
    """An argparse ``type``: comma-separated finite numbers, each in [lo, hi], at least one."""
    one = number(what, lo, hi)

    def parse(text: str) -> list[float]:
        vals = [one(x.strip()) for x in text.split(",") if x.strip()]
        if not vals:
            raise argparse.ArgumentTypeError(f"{what} is empty")
        return vals

    return parse


def add_run_arguments(p: Any) -> None:
    """--force, --speed, --model, --seed of a closed-loop run (demo, step), checked by argparse."""
    p.add_argument("--force", type=number("force (N)", *FORCE_RANGE), default=0.7,
                   help="total nip normal force, N (sim only; default 0.7)")  # fmt: skip
    p.add_argument("--speed", type=number("speed (m/s)", *TARGET_SPEED_RANGE), default=0.06,
                   help="target sheet speed, m/s (default 0.06)")  # fmt: skip
    p.add_argument("--model", default="rigid", choices=["rigid", "flexible"], help="sheet model (sim only)")
    p.add_argument("--seed", type=number("seed", *SEED_RANGE, integer=True), default=0,
                   help="plant random seed (sim only)")  # fmt: skip


def add_profile_option(p: argparse.ArgumentParser, help_text: str, default: str = "ideal") -> None:
    """--profile, the simulated plant's profile; ``help_text`` says what it changes for the
    verb (a graph run's plant, or every sample of a Monte Carlo set)."""
    p.add_argument("--profile", default=default, choices=PLANT_PROFILES, help=help_text)


def add_overwrite_option(parser: argparse.ArgumentParser) -> None:
    """--overwrite: the consent ``common.fresh_output`` needs to replace an earlier run."""
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="replace what an earlier run left in --out (without it an --out that holds a run is refused)",
    )


def run_arguments(ns: argparse.Namespace, controller: str, **sim_only: str) -> dict[str, str]:
    """The launch arguments of one recorded closed-loop run of ``controller``, from the options
    of add_run_arguments, add_profile_option and --rig: the target speed always; in simulation
    also the plant's normal force, sheet model, seed and profile, then ``sim_only``. On the rig
    the operator sets the force and the sheet is real paper: the graph has none of them to set."""
    args = {"controller": controller, "target_speed": str(ns.speed)}
    if not ns.rig:
        args.update(
            normal_force=str(ns.force),
            sheet_model=ns.model,
            seed=str(ns.seed),
            profile=ns.profile,
            **sim_only,
        )
    return args
