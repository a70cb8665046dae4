"""``mts launch``'s command line: its options, checked as they are read; the graph's start,
run and stop are :mod:`mts_bringup.runner.launch`'s."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mts_bringup.ament import NotFound
from mts_bringup.errors import guarded
from mts_bringup.graph import argument_defaults
from mts_bringup.graph.model import GraphError
from mts_bringup.isolation import DomainError
from mts_bringup.runner import launch as launch_module
from mts_bringup.runner.launch import launch, resolve_target, show_arguments


def build_parser() -> argparse.ArgumentParser:
    args_help = "\n".join(f"  {k} (default {d!r}): {desc}" for k, (d, desc) in argument_defaults().items())
    parser = argparse.ArgumentParser(
        prog="mts launch",
        description=launch_module.__doc__,
        epilog="launch arguments (NAME:=VALUE):\n" + args_help,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "profile",
        metavar="PROFILE|PACKAGE|FILE",
        help="which graph to start: sim, rig or replay; or as ros2 launch takes it, a package and one of "
        "its launch files (mts_bringup sim.launch.py) or a launch file's path",
    )
    parser.add_argument(
        "arguments", nargs="*", metavar="NAME:=VALUE", help="launch arguments, e.g. controller:=pi"
    )
    parser.add_argument(
        "-p",
        "--param",
        action="append",
        default=[],
        metavar="NODE.PARAM:=VALUE",
        help="override one node parameter (SI units), e.g. -p sim_plant.normal_force:=0.3",
    )
    parser.add_argument(
        "--params-file",
        action="append",
        default=[],
        metavar="FILE",
        help="a ROS 2 parameter YAML file (node: {ros__parameters: ...}); applied before -p",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=0.0,
        metavar="S",
        help="stop by itself after S wall-clock seconds (0 = until Ctrl-C)",
    )
    parser.add_argument(
        "--log-dir", type=Path, default=None, help="also write each node's output to DIR/<node>.log"
    )
    parser.add_argument(
        "--domain",
        default=None,
        metavar="N",
        help="ROS domain id to run the graph on (to join another graph); default: ROS_DOMAIN_ID when "
        "set, else (sim, replay) a free domain of its own, localhost only; rig: the network settings",
    )
    parser.add_argument(
        "--dry-run", action="store_true", help="print the processes and their parameters, start nothing"
    )
    parser.add_argument(
        "-s", "--show-args", "--show-arguments", action="store_true",
        help="show the arguments that may be given (as ros2 launch --show-args), start nothing",
    )  # fmt: skip
    return parser


def main(argv: list[str]) -> int:
    parser = build_parser()
    ns = parser.parse_args(argv)
    try:
        ns.profile, ns.arguments = resolve_target(ns.profile, ns.arguments)
    except RuntimeError as e:
        print(e, file=sys.stderr)  # ros2cli: a RuntimeError's text, exit 1
        return 1
    if ns.show_args:
        print(show_arguments())
        return 0
    # a graph, argument, parameter or domain refused: 2, before anything starts
    return guarded("launch", lambda: launch(ns), usage=(GraphError, NotFound, DomainError))
