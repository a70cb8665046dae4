"""``mts launch sim|rig|replay``: the pip-only stand-in for ``ros2 launch``.

Each node of the graph (config/graph.yaml, the same definition the launch files read) runs in
its own process with the same parameters and remaps, or, composed (launch argument compose;
the default in lockstep), with the other nodes of its container in one process; output lines
are prefixed with the process's name; lifecycle drivers are configured and activated; a
process that dies is restarted when its respawn policy says so. Ctrl-C or SIGTERM stops the
motor first (the stepper driver is deactivated, then stopped), then the other nodes in
reverse start order, and the recorder last so the bag is closed cleanly and holds the
shutdown.
"""

from __future__ import annotations

import os
import re
import signal
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mts_bringup.ament import NotFound, executable, package_share
from mts_bringup.graph import argument_defaults, load_graph
from mts_bringup.graph.model import Graph, GraphError
from mts_bringup.graph.params import check_node_parameters, parse_param_override, read_params_file
from mts_bringup.isolation import DomainError, parse_domain
from mts_bringup.runner.graph_runner import Runner


def build_graph_from_cli(
    profile: str, arg_items: Sequence[str], param_items: Sequence[str], params_files: Sequence[str]
) -> Graph:
    arguments: dict[str, str] = {}
    for item in arg_items:
        if ":=" not in item and "=" not in item:
            raise GraphError(f"launch argument {item!r}: expected NAME:=VALUE")
        k, v = item.split(":=", 1) if ":=" in item else item.split("=", 1)
        arguments[k.strip()] = v.strip()
    overrides: dict[str, dict[str, Any]] = {}
    for f in params_files:
        for node, params in read_params_file(Path(f)).items():
            overrides.setdefault(node, {}).update(params)
    for item in param_items:
        node, param, value = parse_param_override(item)
        overrides.setdefault(node, {})[param] = value
    return load_graph(profile, arguments, overrides)


PROFILES = ("sim", "rig", "replay")


def resolve_target(target: str, arguments: Sequence[str]) -> tuple[str, list[str]]:
    """The profile and launch arguments of a command line given as ``mts launch`` takes it
    (``sim``) or as ``ros2 launch`` does: ``PACKAGE LAUNCH_FILE`` (the file looked up in the
    package's share directory) or a launch file's path. A launch file is run only if it is
    one of mts_bringup's graph launch files (it calls ``generate("<profile>")``): any other
    needs launch_ros. RuntimeError with ros2launch's message where it would fail."""
    if target in PROFILES:
        return target, list(arguments)
    rest = list(arguments)
    share: Path | None = None
    why = f"{target!r} is not a package name"
    if re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", target):  # (a path is never one)
        try:
            share = package_share(target)
        except NotFound as e:
            why = str(e)
    if share is None and not os.path.exists(target):
        if not rest:
            raise RuntimeError("No launch file supplied")
        raise RuntimeError(f"Package '{target}' not found: {why}")
    if share is None or not rest:  # a launch file's path (ros2launch's "single file" mode)
        if not os.path.isfile(target):
            raise RuntimeError("No launch file supplied")
        path = Path(target)
    else:
        name, rest = rest[0], rest[1:]
        found = sorted(Path(root) / name for root, _, files in os.walk(share) if name in files)
        if not found:
            raise RuntimeError(
                f"file '{name}' was not found in the share directory of package '{target}' which is at '{share}'"
            )
        if len(found) > 1:
            raise RuntimeError(
                f"file '{name}' was found more than once in the share directory of package '{target}': "
                f"[{', '.join(repr(str(p)) for p in found)}]"
            )
        path = found[0]
    m = re.search(r"\bgenerate\(\s*[\"'](\w+)[\"']\s*\)", path.read_text(encoding="utf-8", errors="replace"))
    if m is None or m.group(1) not in PROFILES:
        raise RuntimeError(
            f"{path}: not one of mts_bringup's graph launch files ({', '.join(p + '.launch.py' for p in PROFILES)}); "
            "any other launch file needs ros2 launch (launch_ros), which this environment lacks"
        )
    return m.group(1), rest


def show_arguments() -> str:
    """The graph's launch arguments as ``ros2 launch --show-args`` prints a launch file's."""
    lines = ["Arguments (pass arguments as '<name>:=<value>'):"]
    for name, (default, description) in argument_defaults().items():
        lines += ["", f"    '{name}':", f"        {description}", f"        (default: '{default}')"]
    return "\n".join(lines)


def died(runner: Runner) -> dict[str, str]:
    """The processes with no respawn that ended by themselves on a failure: name -> what."""
    return {
        name: why
        for name, why in runner.failed.items()
        if name in runner.exit_codes
        and runner.exit_codes[name] not in (0, None)
        and name not in runner.refused
    }


def launch(ns: Any) -> int:
    domain_id = parse_domain(ns.domain, "--domain") if ns.domain is not None else None
    graph = build_graph_from_cli(ns.profile, ns.arguments, ns.param, ns.params_file)
    check_node_parameters(graph)
    for proc in graph.processes:
        executable(proc.package, proc.executable)
    if ns.dry_run:
        for proc in graph.processes:
            where = f"/{proc.namespace}/{proc.name} (container)" if proc.container else proc.nodes[0].fqn
            sched = f" (SCHED_FIFO {proc.sched_priority})" if proc.sched_priority else ""
            print(
                f"{where}{sched}: {proc.package}/{proc.executable} "
                f"{' '.join([*proc.executable_args(), *proc.ros_args()])}"
            )
        return 0

    stop = threading.Event()

    def on_signal(signum: int, _frame: Any) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    runner = Runner(graph, log_dir=ns.log_dir, requested_domain=domain_id)
    graph_daemon = None
    deadline = time.monotonic() + ns.duration if ns.duration > 0 else None
    try:
        try:
            domain = runner.choose_domain()
        except DomainError as e:
            print(f"mts launch: {e}", file=sys.stderr)
            return 1
        join = " ".join(f"{k}={v}" for k, v in domain.env().items())
        if ns.log_dir is not None:
            join = f"source {domain.write(ns.log_dir)}"
        runner.say(f"to join this graph ({domain.describe()}): {join}")
        runner.start()
        from mts_bringup.rostools.daemon import LaunchedGraphDaemon

        graph_daemon = LaunchedGraphDaemon({**os.environ, **domain.env()})  # `mts topic list` answers at once
        runner.say(
            f"{graph.profile} graph up: {len(graph.nodes)} nodes in {len(graph.processes)} processes "
            f"under /{graph.namespace}; Ctrl-C stops"
        )
        runner.run(
            lambda: (
                stop.is_set()
                or bool(runner.refused)
                # a process the graph cannot do its job without ended by itself on a failure
                # (no respawn: the recorder, the plant): the run ends, motor first, as `mts
                # demo`'s does (a player at the end of its bag exits 0 and is not a failure)
                or bool(died(runner))
                or (deadline is not None and time.monotonic() > deadline)
            )
        )
    finally:
        runner.say("stopping: motor first")
        codes = runner.shutdown()
        if graph_daemon is not None:
            graph_daemon.close()
    if runner.refused:
        for name, why in runner.refused.items():
            print(f"mts launch: {name} exited with 2 at start-up: {why}", file=sys.stderr)
        return 2
    if died(runner) and not stop.is_set():
        for why in died(runner).values():
            print(f"mts launch: {why}: the graph cannot go on without it, the run ended (motor first)",
                  file=sys.stderr)  # fmt: skip
        return 1
    bad = {k: v for k, v in codes.items() if v not in (0, None, -signal.SIGINT)}
    if bad:
        runner.say("nodes that did not exit cleanly: " + ", ".join(f"{k} ({v})" for k, v in bad.items()))
        return 1
    runner.say("all nodes stopped cleanly")
    return 0
