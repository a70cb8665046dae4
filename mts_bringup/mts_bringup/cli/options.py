"""The command-line options the verbs share: argparse types that check a value as it is
read (a number in its range, a list of controllers, estimators or seeds, a cluster address)
and the option groups of the experiment verbs (a closed-loop run, the simulated plant, a
Monte Carlo set, a batch).

Every value is checked while the command line is read (argparse, then :func:`parse_args` for
the plant: ``--plant`` loaded, ``--set`` applied to it): a bad one is refused with the reason
on stderr and exit status 2 before a graph, a batch or an output directory exists. What the
options mean for a run is :mod:`mts_bringup.experiments.options`'s.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from mts_bringup.experiments.options import (
    FORCE_RANGE,
    PLANT_PROFILES,
    RUN_CONDITIONS,
    SEED_RANGE,
    TARGET_SPEED_RANGE,
    resolve_options,
)


def verb_parser(prog: str, description: str | None) -> argparse.ArgumentParser:
    """The parser of a verb: ``prog`` (``mts step``) and its description as written (the
    docstring of the module that runs it), kept as laid out."""
    return argparse.ArgumentParser(
        prog=prog, description=description, formatter_class=argparse.RawDescriptionHelpFormatter
    )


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
    add_estimator_option(p)


def add_estimator_option(p: Any) -> None:
    """--estimator: the sheet-state method (the line_velocity_estimator's ``method``; in the
    core loop the same estimator); '' = the profile's own."""
    from mts_core.estimation.counting import METHODS

    p.add_argument("--estimator", default="", choices=METHODS, metavar="{" + ",".join(METHODS) + "}",
                   help="sheet-state method: kalman, counting (the paper's counted lines) or fused (the "
                        "driven roller's encoder fitted to the line edges; docs/estimator.md); default: the "
                        "profile's own (ideal kalman, testbed counting, the rig kalman)")  # fmt: skip


def add_plant_options(
    p: argparse.ArgumentParser,
    profile_help: str | None,
    default: str = "ideal",
    conditions: Mapping[str, str] = RUN_CONDITIONS,
) -> None:
    """The simulated plant's options: --plant FILE, --set SECTION.NAME=VALUE (repeatable) and,
    with ``profile_help`` (what the profile changes for the verb: a graph run's plant, or
    every sample of a Monte Carlo set), --profile. :func:`parse_args` resolves them into
    ``ns.plant`` (a :class:`PlantInput`) and ``ns.profile``: --profile when given, else a
    --set profile=, else the --plant file's own profile, else ``default``. ``conditions``:
    the plant parameters the verb's runs set themselves (name -> what sets them), which
    --set refuses."""
    from mts_core.plant.config import SECTIONS

    if profile_help is not None:
        p.add_argument(
            "--profile",
            default=None,
            choices=PLANT_PROFILES,
            help=f"{profile_help}; default: --plant's own profile, else {default}",
        )
    p.add_argument(
        "--plant",
        type=Path,
        default=None,
        metavar="FILE",
        dest="plant_file",
        help="the plant.yaml to simulate (default: the one mts_core ships; docs/plant.md), "
        "copied into the output directory as plant.yaml",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.NAME=VALUE",
        dest="plant_set",
        help="repeatable: one plant parameter by its dotted SI name (SECTION one of "
        f"{', '.join(SECTIONS)}; or profile=ideal|testbed), over --plant's value, e.g. "
        "--set contact.creep_coefficient=0.5 (not " + ", ".join(sorted(conditions)) + ": the runs set them); "
        "or an estimator or controller setting by its node parameter's name, e.g. --set estimator.count_window=0.1, "
        "--set controller.runout_feedforward=true",
    )
    p.set_defaults(plant_default_profile=default, plant_conditions=dict(conditions))


def parse_args(
    p: argparse.ArgumentParser, argv: list[str], laws: bool = True, controller: bool = True
) -> argparse.Namespace:
    """``p.parse_args(argv)``, then the plant, estimator and controller options resolved
    (:func:`mts_bringup.experiments.options.resolve_options`: ``ns.plant``, ``ns.profile``,
    ``ns.estimator_params``, ``ns.controller_params``); a bad plant file or --set value ends
    the verb here with ``PROG: reason`` on stderr and exit status 2, before anything is
    written; the notes on settings no run reads are printed. ``laws`` False: the verb runs no
    estimator or controller of its own settings (the paper's fixed set, the identification
    protocol), and --set of one is refused rather than ignored; ``controller`` False: the
    same for the controller's alone (a sweep runs the open loop, its estimator the user's)."""
    ns = p.parse_args(argv)
    try:
        notes = resolve_options(ns, p.prog, laws=laws, controller=controller)
    except ValueError as e:
        p.exit(2, f"{p.prog}: {e}\n")
    for note in notes:
        print(f"{p.prog}: note: {note}")
    return ns


def add_overwrite_option(parser: argparse.ArgumentParser) -> None:
    """--overwrite: the consent ``mts_bringup.outputs.fresh_output`` needs to replace an earlier run."""
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="replace what an earlier run left in --out (without it an --out that holds a run is refused)",
    )


def controller_list(text: str) -> list[str]:
    """An argparse ``type``: comma-separated controller names, at least one, no repeats."""
    from mts_core.control import CONTROLLERS

    names = [c.strip() for c in text.split(",") if c.strip()]
    bad = [c for c in names if c not in CONTROLLERS]
    if not names or bad:
        raise argparse.ArgumentTypeError(
            f"--controller {text!r}: each must be one of {', '.join(CONTROLLERS)}"
        )
    if len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"--controller {text!r} names a controller twice")
    return names


def add_set_options(p: argparse.ArgumentParser, samples: int) -> None:
    """The Monte Carlo set's options (shared with mts tune)."""
    add_estimator_option(p)
    p.add_argument(
        "--samples",
        type=number("samples", 1, 100000, integer=True),
        default=samples,
        help=f"Monte Carlo samples per controller (default {samples})",
    )
    from mts_core.montecarlo import DRAWN

    add_plant_options(
        p,
        "plant profile: ideal, or testbed (the paper's rig, its run-out used; docs/plant.md)",
        conditions={
            "contact.normal_force": "--force, each sample +-20 %",
            "sheet.model": "rigid in a Monte Carlo set",
            **{k: "each sample's draw, docs/batch.md" for k in DRAWN},
        },
    )
    p.add_argument(
        "--seed",
        type=number("seed", *SEED_RANGE, integer=True),
        default=0,
        help="root of the set's random streams (numpy SeedSequence; default 0)",
    )
    p.add_argument(
        "--force",
        type=number("force (N)", *FORCE_RANGE),
        default=0.7,
        help="nominal normal force, N (each sample +-20 %%; default 0.7)",
    )
    p.add_argument(
        "--seconds",
        type=number("seconds (s)", 1.0, 20.0),
        default=5.0,
        help="simulated time per run, s (default 5.0: one sheet through the nip)",
    )
    p.add_argument("--out", type=Path, default=None, help="output directory (default runs/<timestamp>-KIND)")
    add_overwrite_option(p)
    add_batch_options(p)


def add_verify_option(p: argparse.ArgumentParser, help_text: str) -> None:
    """--verify N of a Monte Carlo verb (shared with mts tune): how many of the core engine's
    results to run again as recorded lockstep graph runs, to compare the two (at most 50)."""
    p.add_argument("--verify", type=number("verify", 0, 50, integer=True), default=0, help=help_text)


def estimator_list(text: str) -> list[str]:
    """An argparse ``type``: comma-separated estimator methods, at least one, no repeats."""
    from mts_core.estimation.counting import METHODS

    names = [c.strip() for c in text.split(",") if c.strip()]
    bad = [c for c in names if c not in METHODS]
    if not names or bad or len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"--estimators {text!r}: each once, of {', '.join(METHODS)}")
    return names


def seed_list(text: str) -> list[int]:
    """An argparse ``type``: comma-separated plant seeds, at least one, no repeats."""
    one = number("seed", *SEED_RANGE, integer=True)
    seeds = [int(one(x.strip())) for x in text.split(",") if x.strip()]
    if not seeds or len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"--seeds {text!r}: at least one, each once")
    return seeds


def parse_cluster(text: str) -> str:
    """An argparse ``type`` for --cluster: ``local:N`` (N >= 1) or a scheduler address."""
    if text.startswith("local:"):
        try:
            k = int(text[6:])
        except ValueError:
            k = 0
        if not 1 <= k <= 256:
            raise argparse.ArgumentTypeError(f"--cluster {text}: local:N needs N workers in [1, 256]")
        return text
    if not text or any(c.isspace() for c in text):
        raise argparse.ArgumentTypeError(
            f"--cluster {text!r}: give local:N or a Dask scheduler address (tcp://host:8786)"
        )
    return text


def add_batch_options(parser: Any, resume: bool = True) -> None:
    """--cluster, --workers, --engine (and --resume) of a batch verb."""
    from mts_bringup.experiments.batch import ENGINES

    parser.add_argument(
        "--cluster",
        type=parse_cluster,
        default=None,
        metavar="ADDRESS",
        help="run the batch on a Dask cluster: local:N starts N worker processes here; "
        "tcp://host:8786 an existing scheduler (default: a process pool on every core)",
    )
    parser.add_argument(
        "--workers",
        type=number("workers", 1, 256, integer=True),
        default=None,
        help="local pool: processes (default: one per core)",
    )
    parser.add_argument(
        "--engine",
        default="core",
        choices=ENGINES,
        help="core (default): every run through the core-only loop, on every core or a cluster; "
        "graph: every run a recorded lockstep graph run (runs/<run_hash>/bag), one after another",
    )
    if resume:
        parser.add_argument(
            "--resume",
            action="store_true",
            help="continue the batch in --out: reuse every result stored there, run the rest",
        )
