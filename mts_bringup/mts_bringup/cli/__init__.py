"""The ``mts`` command line: one verb per job, each in its own module.

``./mts VERB ...`` (or ``mts VERB ...`` inside the venv) dispatches here. Tab completion:
``eval "$(register-python-argcomplete mts)"`` in the venv. Every verb is a module of this
package (``cli/step.py``, ``cli/bag.py``, ``cli/launch.py``, ...) that exposes
``main(argv: list[str]) -> int`` and parses its own options (``build_parser()``, which tab
completion reads too), so ``mts VERB --help`` explains that verb's options (with units).
What a verb does is library code: the experiments' in ``experiments/`` (no argparse there:
a run takes its options as one object), ``mts launch``'s in ``runner/launch.py``; cli/
imports them, never the other way round. Errors: one mechanism, ``mts_bringup.errors``
(``guarded``). Exit status (README, "Everything else"): 0 done, 2 the request is wrong
(nothing done), 1 it failed while running; the ros2cli stand-ins answer as ros2cli does.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# verb -> (module, one-line description). Modules are imported only when their verb runs,
# so `mts --help` and the fast verbs do not pay for rclpy or matplotlib.
VERBS: dict[str, tuple[str, str]] = {
    "demo": (
        "mts_bringup.cli.demo",
        "the main job: one sheet fed at 60 mm/s, 0.7 N, fuzzy4, recorded and reported",
    ),
    "sweep": (
        "mts_bringup.cli.sweep",
        "open-loop slip over a grid of normal forces and roller speeds (Fig. 5)",
    ),
    "step": (
        "mts_bringup.cli.step",
        "closed-loop runs of one or more controllers, plots and metrics (Figs. 9-13)",
    ),
    "paper": (
        "mts_bringup.cli.paper",
        "the paper's Figs. 5-13 and claims reproduced, one HTML report and claims.csv",
    ),
    "robust": (
        "mts_bringup.cli.robust",
        "controllers over a Monte Carlo set of papers and rigs: distributions, worst cases",
    ),
    "tune": (
        "mts_bringup.cli.tune",
        "optuna tunes a controller's gains or rule base against a robust Monte Carlo objective",
    ),
    "envelope": (
        "mts_bringup.cli.envelope",
        "controllers and estimators over force x speed: steady, whole-sheet and registration heat maps",
    ),
    "identify": (
        "mts_bringup.cli.identify",
        "record the identification protocol and fit the test-bed plant to a rig's bags",
    ),
    "analyze": ("mts_bringup.cli.analyze", "summary, metrics and plots from any recorded bag"),
    "launch": ("mts_bringup.cli.launch", "start a graph (sim | rig | replay), each node its own process"),
    "run": ("mts_bringup.cli.run", "run one node executable, as `ros2 run PKG EXE` does"),
    "bag": ("mts_bringup.cli.bag", "record, play, info, filter, convert, recover, export rosbag2 MCAP bags"),
    "fuzzy": ("mts_bringup.cli.fuzzy", "evaluate, benchmark and plot fuzzy rule bases"),
    "calibrate": ("mts_bringup.cli.calibrate", "build line-sensor look-up tables"),
    "topic": ("mts_bringup.cli.topic", "list, info, type, echo, hz, bw, pub: the topics of a running graph"),
    "node": ("mts_bringup.cli.node", "list, info: the nodes of a running graph"),
    "param": ("mts_bringup.cli.param", "list, get, set, describe, dump, load node parameters"),
    "service": ("mts_bringup.cli.service", "list, type, call the services of a running graph"),
    "daemon": ("mts_bringup.cli.daemon", "start, stop, status: the graph daemon the listings answer from"),
    "lifecycle": ("mts_bringup.cli.lifecycle", "nodes, list, get, set: lifecycle states and transitions"),
    "interface": ("mts_bringup.cli.interface", "list, show: the installed message and service types"),
    "layout": ("mts_bringup.cli.layout", "the Foxglove layout of the rig for the graph's namespace"),
    "bench": ("mts_bringup.cli.bench", "run a benchmark of benchmarks/ with the workspace environment"),
    "test": ("mts_bringup.cli.test", "run ruff, mypy on every Python package, and pytest"),
}


# the verbs that stand in for ros2cli's and rosbag2's: their exit statuses are those tools'
# (docs/cli.md, "Exit statuses"), not the convention of the other verbs
ROS2CLI_VERBS = ("topic", "node", "param", "service", "lifecycle", "interface", "bag", "run", "daemon")


def usage() -> str:
    width = max(len(v) for v in VERBS)
    lines = ["usage: mts VERB [options]   (mts VERB --help for a verb's options)", "", "verbs:"]
    lines += [f"  {verb:<{width}}  {desc}" for verb, (_, desc) in VERBS.items()]
    return "\n".join(lines)


def complete() -> None:
    """Tab completion through argcomplete (``eval "$(register-python-argcomplete mts)"``):
    verbs, then the options, subcommands and graph names of a verb module that exposes
    ``build_parser()``. argcomplete writes the candidates and exits the process."""
    import argcomplete

    line = os.environ.get("COMP_LINE", "")
    point = int(os.environ.get("COMP_POINT", len(line)))
    head = line[:point]
    words = head.split()
    if len(words) >= 2 and (len(words) > 2 or head.endswith((" ", "\t"))) and words[1] in VERBS:
        build = getattr(importlib.import_module(VERBS[words[1]][0]), "build_parser", None)
        parser = build() if build is not None else argparse.ArgumentParser(prog=f"mts {words[1]}")
        # complete the verb's own command line: drop the verb word from what argcomplete sees
        start = head.index(words[1], len(words[0])) + len(words[1])
        os.environ["COMP_LINE"] = words[0] + line[start:]
        os.environ["COMP_POINT"] = str(point - start + len(words[0]))
        argcomplete.autocomplete(parser)
        return
    top = argparse.ArgumentParser(prog="mts")
    top.add_argument("verb", choices=list(VERBS))
    argcomplete.autocomplete(top)


def main(argv: list[str] | None = None) -> int:
    if "_ARGCOMPLETE" in os.environ and argv is None:
        complete()
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help", "help"):
        print(usage())
        return 0
    verb, rest = args[0], args[1:]
    if verb not in VERBS:
        print(f"mts: unknown verb {verb!r}\n\n{usage()}", file=sys.stderr)
        return 2
    module = importlib.import_module(VERBS[verb][0])
    try:
        return int(module.main(rest) or 0)
    except KeyboardInterrupt:
        # the ros2cli stand-ins answer Ctrl-C as ros2cli's main does (signal.SIGINT, 2)
        return 2 if verb in ROS2CLI_VERBS else 130


if __name__ == "__main__":
    sys.exit(main())
