"""``mts daemon``: the graph daemon of this shell's ROS domain, as ``ros2 daemon``.

  mts daemon start     The daemon has been started | The daemon is already running
  mts daemon stop      The daemon has been stopped | The daemon is not running
  mts daemon status    The daemon is running | The daemon is not running

The listings (``mts topic list``, ``node list``, ``service list``, tab completion) start it on
first use and answer from its graph; ``--no-daemon`` on each of them discovers the graph in
the call instead. One daemon serves one ROS domain and discovery set-up (ROS_DOMAIN_ID,
ROS_AUTOMATIC_DISCOVERY_RANGE, ROS_STATIC_PEERS, the rmw and its configuration); it exits after
``--timeout`` s without a request (2 h, as ros2's). One that dies, hangs or runs older code is
started again, never trusted. Exit status 0 in every case, as ros2daemon's verbs.
"""

from __future__ import annotations

import argparse

from mts_bringup.rostools import daemon as d
from mts_bringup.rostools import session as s

NAME = "mts daemon"


def build_parser() -> argparse.ArgumentParser:
    p, sub = s.family_parser(NAME, __doc__)
    start = sub.add_parser("start", help="start the daemon if it is not running")
    start.add_argument(
        "--timeout", type=float, default=d.IDLE_TIMEOUT, metavar="S",
        help="s without a request before the daemon exits (default %(default)g)",
    )  # fmt: skip
    sub.add_parser("stop", help="stop the daemon if it is running")
    sub.add_parser("status", help="whether the daemon is running")
    return p


def _start(a: argparse.Namespace) -> int:
    try:
        _, started = d.ensure(timeout=a.timeout)
    except d.DaemonError as e:
        raise s.CliError(str(e)) from None
    print("The daemon has been started" if started else "The daemon is already running")
    return 0


def _stop(a: argparse.Namespace) -> int:
    print("The daemon has been stopped" if d.stop() else "The daemon is not running")
    return 0


def _status(a: argparse.Namespace) -> int:
    print("The daemon is running" if d.running() is not None else "The daemon is not running")
    return 0


def main(argv: list[str]) -> int:
    verbs = {"start": _start, "stop": _stop, "status": _status}
    return s.run_cli(NAME, build_parser(), argv, lambda a: verbs[a.verb](a))
