"""``mts run PKG EXE [args...]``: run one node executable as ``ros2 run PKG EXE`` does.

Arguments after EXE go to the node unchanged, e.g.
``mts run mts_nodes sim_plant --ros-args -r __ns:=/rig -p normal_force:=0.7``.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from mts_bringup.ament import NotFound, executable
from mts_bringup.errors import CliError, UsageError, guarded
from mts_bringup.graph.files import read_yaml
from mts_bringup.graph.model import GraphError


def ros_params_files(args: list[str]) -> list[str]:
    """The files of ``--params-file FILE`` inside the --ros-args sections of a node's arguments."""
    files, in_ros = [], False
    for i, a in enumerate(args):
        if a == "--ros-args":
            in_ros = True
        elif a == "--":
            in_ros = False
        elif in_ros and a == "--params-file" and i + 1 < len(args):
            files.append(args[i + 1])
    return files


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(
        prog="mts run", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("package", help="package name, e.g. mts_nodes")
    parser.add_argument("executable", help="executable name, e.g. sim_plant")
    parser.add_argument("args", nargs=argparse.REMAINDER, help="passed to the node (--ros-args ...)")
    ns = parser.parse_args(argv)
    return guarded("run", lambda: _run(ns))


def _run(ns: argparse.Namespace) -> int:
    try:  # rcl would block on a FIFO and read /dev/zero forever: refused here first
        for f in ros_params_files(ns.args):
            read_yaml(Path(f))
    except GraphError as e:
        raise UsageError(f"--params-file {e}") from None
    try:
        path = executable(ns.package, ns.executable)
    except NotFound as e:
        # 1, not 2: a ros2cli stand-in keeps ros2cli's code, and `ros2 run` answers an unknown
        # package or executable with 1 (ros2run's "No executable found"; README, exit status)
        raise CliError(str(e), 1) from None
    os.execv(sys.executable, [sys.executable, str(path), *ns.args])
    return 0  # not reached
