"""The command-line tools' own node: rclpy started, a hidden node (``_mts_cli_<pid>``, which
`mts node list` leaves out, as ros2cli's are), and waiting for the graph.

A listing (topic, node and service list, tab completion) asks the graph daemon of its ROS
domain (rostools/daemon.py, ros2's daemon in spirit: started on first use, ``mts daemon``);
with ``--no-daemon``, or when no daemon can answer, the call discovers the graph itself. A
lookup of a named thing (a topic's type, a node's services) always discovers it itself and
returns as soon as it appears. Either way a listing waits until the graph has not changed for
``SETTLE`` seconds and every node it knows has shown its publishers and services, at most
``--spin-time``.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import signal
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

from mts_bringup.errors import CliError, guarded

T = TypeVar("T")

SETTLE = 1.0  # s: a listing is complete once the graph was unchanged this long
# Fast DDS's participant announcement period (leaseDuration_announcementperiod, 3 s by
# default): a participant that joins is seen by the others at once, but it sees them only at
# their next periodic announcement. Measured here, 12 fresh processes against a graph of two
# nodes: both seen after 0.08-2.93 s, spread evenly (1.5 s of watching, the old rule, gave
# five listings of one graph 3 to 23 topics).
DISCOVERY_PERIOD = 3.0
MIN_LISTING = DISCOVERY_PERIOD + 0.5  # s: a fresh participant watches this long before it lists
DEFAULT_SPIN_TIME = 5.0  # s: longest a listing waits for the graph to settle
DEFAULT_WAIT = 5.0  # s: longest a lookup of a named node/topic/service waits for it
COMPLETION_SPIN = 3.0  # s: longest a tab completion waits for the graph to settle
COMPLETION_EXTRA = 5.0  # s: then longest it waits for a first name that matches


def family_parser(name: str, doc: str | None) -> tuple[argparse.ArgumentParser, Any]:
    """The parser of one verb family (``mts topic``) and its subcommands' action."""
    p = argparse.ArgumentParser(
        prog=name, description=doc, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    return p, p.add_subparsers(dest="verb", required=True, metavar="VERB")


def add_node_arguments(p: argparse.ArgumentParser) -> None:
    """The options every graph verb takes (ros2cli's --spin-time, --use-sim-time, --no-daemon)."""
    p.add_argument(
        "--spin-time",
        type=float,
        default=DEFAULT_SPIN_TIME,
        metavar="S",
        help=f"s, longest wait for graph discovery (default {DEFAULT_SPIN_TIME})",
    )
    p.add_argument("-s", "--use-sim-time", action="store_true", help="the tool's node follows /clock")
    p.add_argument(
        "--no-daemon",
        action="store_true",
        help="discover the graph here instead of asking the graph daemon (listings use it; `mts daemon`)",
    )


def add_node_listing_arguments(p: argparse.ArgumentParser) -> None:
    """The options of a verb that lists nodes (``node list``, ``lifecycle nodes``), as ros2cli
    spells them for both, then the node options; the verb lists with :func:`listing` and
    prints with :func:`print_listing`."""
    p.add_argument("-a", "--all", action="store_true", help="hidden nodes as well")
    p.add_argument("-c", "--count-nodes", action="store_true", help="only the number of nodes")
    add_node_arguments(p)


def add_name_listing_arguments(p: argparse.ArgumentParser, kind: str) -> None:
    """The options that ``topic list`` and ``service list`` share, as ros2cli spells them for
    KIND (topic, service): -t for the types, -c for the count, hidden ones on request; the
    verb prints with :func:`typed_names` and :func:`print_listing`."""
    p.add_argument("-t", "--show-types", action="store_true", help=f"also show each {kind}'s type")
    p.add_argument("-c", f"--count-{kind}s", action="store_true", help=f"only the number of {kind}s")
    p.add_argument(f"--include-hidden-{kind}s", action="store_true", help=f"hidden {kind}s as well")


def add_values_arguments(p: argparse.ArgumentParser, values_help: str, stdin_help: str) -> None:
    """Where the fields of a message come from, as ``ros2 topic pub`` and ``ros2 service call``
    take them: YAML on the command line (default all zero) or, with --stdin, standard input.
    :func:`fill` reads them."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("values", nargs="?", default="{}", help=values_help)
    g.add_argument("--stdin", action="store_true", help=stdin_help)


def run_cli(
    name: str, parser: argparse.ArgumentParser, argv: list[str], dispatch: Callable[[Any], int]
) -> int:
    """Parse, run, and turn a CliError into its message on stderr and its exit code
    (mts_bringup.errors.guarded); a stop signal into ros2cli's status for it."""
    args = parser.parse_args(argv)
    if getattr(args, "spin_time", 1.0) <= 0:
        parser.error(f"--spin-time {args.spin_time}: must be > 0 s")
    from rclpy.executors import ExternalShutdownException

    try:
        return guarded(name.removeprefix("mts "), lambda: dispatch(args))
    except (ExternalShutdownException, KeyboardInterrupt):
        # ros2cli's main (ros2cli/cli.py): KeyboardInterrupt -> signal.SIGINT (2),
        # ExternalShutdownException (the context shut down by SIGTERM) -> signal.SIGTERM (15)
        return int(signal.SIGTERM if _Stop.signum == signal.SIGTERM else signal.SIGINT)
    except BrokenPipeError:  # `mts topic echo ... | head`
        sys.stderr.close()
        return 0


@contextmanager
def cli_node(args: Any = None, name: str | None = None) -> Iterator[Any]:
    """rclpy initialised and the tool's node; everything shut down afterwards."""
    import threading

    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    # rclpy's own handlers would shut the context down from the signal, under a take in
    # progress (a RuntimeError out of take_message), and a handler that raises at once can
    # raise inside rclpy's conversion of a message (the same RuntimeError): the handler only
    # notes the stop, and spin_once raises KeyboardInterrupt between two spins, which
    # run_cli turns into ros2cli's status for the signal
    startup = _guard(STARTUP_LIMIT, "rclpy's start-up (the DDS participant)", 1)
    rclpy.init(args=None, signal_handler_options=SignalHandlerOptions.NO)
    _Stop.requested = False
    _Stop.signum = 0
    main = threading.current_thread() is threading.main_thread()  # (signals are the main thread's)
    previous = (
        {sig: signal.signal(sig, _interrupt) for sig in (signal.SIGINT, signal.SIGTERM)} if main else {}
    )
    node = None
    try:
        overrides = []
        if args is not None and getattr(args, "use_sim_time", False):
            overrides.append(Parameter("use_sim_time", Parameter.Type.BOOL, True))
        node = rclpy.create_node(
            name or f"_mts_cli_{os.getpid()}",
            start_parameter_services=False,
            parameter_overrides=overrides,
        )
        startup.set()
        yield node
    finally:
        startup.set()
        guard = _guard(TEARDOWN_LIMIT, "rclpy's teardown", _status_of(sys.exc_info()[1]))
        try:
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
        finally:
            guard.set()
            for sig, handler in previous.items():
                signal.signal(sig, handler)


TEARDOWN_LIMIT = 10.0  # s: a command whose rclpy teardown takes longer exits without it
STARTUP_LIMIT = 30.0  # s: rclpy.init and the node's creation (a participant: milliseconds)


def _status_of(exc: BaseException | None) -> int:
    """The exit status a command's body had reached: 0, or that of the error it raised."""
    if exc is None:
        return 0
    code = getattr(exc, "code", 2 if isinstance(exc, KeyboardInterrupt) else 1)
    return code if isinstance(code, int) else 1


def _guard(limit: float, what: str, code: int) -> Any:
    """In an `mts` command's own process: an event that, not set within ``limit`` s, prints
    every thread's stack and ends the process with ``code``, its output flushed. For the
    teardown, the status the command had reached (its work done): once in several hundred
    calls here, `mts topic pub -1` printed its message and then hung 60 s in the node's
    teardown (a clean clone's CI failed on it). For the start-up 1: a clean clone's CI had
    `mts topic echo --once --timeout 20` still running after 80 s. A tool must not hang, and
    the stack says where it would have. Anywhere else (a test, a long-lived process using
    cli_node) the event does nothing."""
    import faulthandler
    import threading

    done = threading.Event()
    main = sys.modules.get("__main__")
    spec = getattr(main, "__spec__", None)
    if getattr(spec, "name", "") != "mts_bringup.cli.__main__":
        return done

    def watch() -> None:
        if done.wait(limit):
            return
        print(f"({what} did not end within {limit:g} s: exiting without it)", file=sys.stderr)
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)

    threading.Thread(target=watch, name="cli_guard", daemon=True).start()
    return done


class _Stop:
    requested = False
    signum = 0  # the signal that asked for the stop (SIGINT or SIGTERM)


def _interrupt(signum: int, frame: Any) -> None:
    if _Stop.requested:  # a second Ctrl-C: now
        raise KeyboardInterrupt
    _Stop.requested = True
    _Stop.signum = signum


def check_stop() -> None:
    """KeyboardInterrupt once SIGINT or SIGTERM has come (outside any rclpy call)."""
    if _Stop.requested:
        raise KeyboardInterrupt


def spin_once(node: Any, timeout_sec: float) -> None:
    """rclpy.spin_once, and a stop signal that came before or during it ends the command."""
    import rclpy

    check_stop()
    rclpy.spin_once(node, timeout_sec=timeout_sec)
    check_stop()


def spin_until_future_complete(node: Any, future: Any, timeout_sec: float | None = None) -> None:
    """rclpy.spin_until_future_complete in slices a stop signal can end."""
    end = math.inf if timeout_sec is None else time.monotonic() + timeout_sec
    while not future.done():
        left = end - time.monotonic()
        if left <= 0:
            return
        spin_once(node, min(0.1, left))


def spin_for(node: Any, seconds: float) -> None:

    end = time.monotonic() + seconds
    while time.monotonic() < end:
        spin_once(node, min(0.05, max(0.0, end - time.monotonic())))


def wait_until(node: Any, find: Callable[[], T | None], timeout: float) -> T | None:
    """Spin until ``find()`` returns something other than None (returned), or None at timeout."""

    end = time.monotonic() + timeout
    while True:
        found = find()
        if found is not None:
            return found
        if time.monotonic() >= end:
            return None
        spin_once(node, 0.05)


# Services a node creates together: seeing some but not all of one family means discovery of
# that node is still under way.
SERVICE_FAMILIES = (
    ("describe_parameters", "get_parameter_types", "get_parameters", "list_parameters", "set_parameters",
     "set_parameters_atomically"),
    ("change_state", "get_available_states", "get_available_transitions", "get_state", "get_transition_graph"),
)  # fmt: skip


def graph_complete(node: Any) -> bool:
    """Every discovered node has shown a publisher, a service, and no partial family of
    services: on a loaded machine discovery delivers a node's endpoints seconds after its name,
    a few at a time."""
    for n, ns in node.get_node_names_and_namespaces():
        if n.startswith("_"):
            continue
        try:
            pubs = node.get_publisher_names_and_types_by_node(n, ns)
            srvs = node.get_service_names_and_types_by_node(n, ns)
        except Exception:  # the node vanished between the calls
            return False
        if not pubs or not srvs:
            return False
        base = ns.rstrip("/") + "/" + n + "/"
        have = {name[len(base) :] for name, _ in srvs if name.startswith(base)}
        for family in SERVICE_FAMILIES:
            seen = sum(1 for f in family if f in have)
            if 0 < seen < len(family):
                return False
    return True


def _graph(node: Any) -> tuple[Any, ...]:
    return (
        sorted(node.get_node_names_and_namespaces()),
        sorted(node.get_topic_names_and_types()),
        sorted(node.get_service_names_and_types()),
    )


def settled(node: Any, snapshot: Callable[[], T], spin_time: float) -> T:
    """``snapshot()`` once the graph has been unchanged for SETTLE s with every node's
    endpoints discovered (and MIN_LISTING s have passed), or when spin_time has passed."""

    start = time.monotonic()
    last = _graph(node)
    since = start
    while True:
        now = time.monotonic()
        if now - start >= spin_time or (
            now - start >= MIN_LISTING and now - since >= SETTLE and graph_complete(node)
        ):
            return snapshot()
        spin_once(node, 0.05)
        cur = _graph(node)
        if cur != last:
            last, since = cur, time.monotonic()


def listing(args: Any, snapshot: Callable[[Any], T]) -> T:
    """What a listing verb lists: ``snapshot(graph)`` of the settled graph within
    ``--spin-time``: the graph daemon's (started if need be), or with ``--no-daemon`` (or no
    daemon that can answer) the graph seen by the tool's own node, started and shut down here."""
    spin_time = float(getattr(args, "spin_time", DEFAULT_SPIN_TIME))
    if not getattr(args, "no_daemon", False):
        from mts_bringup.rostools import daemon

        try:
            return snapshot(daemon.settled_graph(spin_time))
        except daemon.DaemonError as e:
            print(f"(no graph daemon: {e}; discovering the graph here)", file=sys.stderr)
    with cli_node(args) as node:
        return settled(node, lambda: snapshot(node), spin_time)


def typed_names(found: list[tuple[str, list[str]]], show_types: bool) -> list[str]:
    """Names as ``topic list`` and ``service list`` print them: 'NAME [TYPE, ...]' with -t."""
    return [f"{n} [{', '.join(types)}]" if show_types else n for n, types in found]


# what every graph has, the tool's own node included: a listing of only these found nothing
ALWAYS_THERE = {"/parameter_events", "/rosout"}


def print_listing(lines: list[str], count_only: bool) -> int:
    """A listing as ros2cli prints it: one entry a line, or with ``-c`` only how many; exit 0.
    One that finds nothing says on stderr which graphs run on this machine and how to join
    them: every graph mts starts is on a ROS domain of its own."""
    if count_only:
        print(len(lines))
    else:
        for line in lines:
            print(line)
    if not [n for n in lines if n.split(" [")[0] not in ALWAYS_THERE]:
        print(empty_listing_hint(), file=sys.stderr)
    return 0


def empty_listing_hint() -> str:
    from mts_bringup.isolation import running_graphs

    here = os.environ.get("ROS_DOMAIN_ID", "") or "0"
    graphs = [g for g in running_graphs() if str(g.domain_id) != here]
    head = f"(nothing found on ROS domain {here}: every graph mts starts runs on a domain of its own"
    if not graphs:
        return head + "; none is running on this machine)"
    lines = [head + "; running on this machine now:"]
    lines += [
        f"  domain {g.domain_id}" + (f" (pid {g.pid})" if g.pid else "") + f": {g.join()}" for g in graphs[:8]
    ]
    if len(graphs) > 8:
        lines.append(f"  ... and {len(graphs) - 8} more")
    return "\n".join(lines) + ")"


# --- interfaces -------------------------------------------------------------------------


def interface_class(get: Callable[[str], T], identifier: str) -> T:
    """``get(identifier)`` (``get_message``, ``get_service``) for a type the user named; a type
    that is not installed: CliError, exit 1 (ros2topic pub/echo and ros2service call raise
    RuntimeError 'The passed ... type is invalid', which ros2cli's main turns into 1)."""
    from mts_bringup.rostools.interfaces import InterfaceError

    try:
        return get(identifier)
    except InterfaceError as e:
        raise CliError(str(e)) from None


def fill(msg: Any, args: Any, what: str = "values", stamp_now: bool = False) -> list[Callable[[Any], None]]:
    """Fill ``msg`` from the YAML of :func:`add_values_arguments`; a field that does not fit is
    CliError "Failed to populate field: ...", exit 1 (ros2topic pub and ros2service call return
    that string, which ros2cli's main turns into 1). With ``stamp_now`` a
    Header given as 'auto' and a Time given as 'now' are left to the setters returned
    (``set_fields``), to be stamped at each publication."""
    from mts_bringup.rostools.convert import parse_yaml_values, set_fields

    try:
        values = parse_yaml_values(sys.stdin.read() if args.stdin else args.values, what)
        return set_fields(msg, values, expand_header_auto=stamp_now, expand_time_now=stamp_now)
    except ValueError as e:
        raise CliError(f"Failed to populate field: {e}") from None


# --- names ------------------------------------------------------------------------------


def is_hidden(name: str) -> bool:
    """A hidden topic, service or node: some part of the name starts with '_'."""
    return any(part.startswith("_") for part in name.split("/"))


def absolute(name: str) -> str:
    return name if name.startswith("/") else "/" + name


def node_names(node: Any, include_hidden: bool = False) -> list[str]:
    """Fully qualified names of the graph's nodes (with duplicates, as discovered)."""
    out = []
    for n, ns in node.get_node_names_and_namespaces():
        if not n or (not include_hidden and n.startswith("_")):
            continue
        out.append(ns.rstrip("/") + "/" + n)
    return out


def split_node_name(full: str) -> tuple[str, str]:
    """'/rig/stepper_driver' -> ('stepper_driver', '/rig')."""
    ns, _, base = absolute(full).rpartition("/")
    return base, ns or "/"


def topics(node: Any, include_hidden: bool = False) -> list[tuple[str, list[str]]]:
    return [(n, t) for n, t in node.get_topic_names_and_types() if include_hidden or not is_hidden(n)]


def services(node: Any, include_hidden: bool = False) -> list[tuple[str, list[str]]]:
    return [(n, t) for n, t in node.get_service_names_and_types() if include_hidden or not is_hidden(n)]


def wait_for_node(node: Any, name: str, timeout: float, include_hidden: bool = False) -> str:
    """The absolute name of a node once discovered; CliError (exit 1) if it never appears."""
    full = absolute(name)
    found = wait_until(node, lambda: full if full in node_names(node, include_hidden) else None, timeout)
    if found is None:
        raise CliError(f"node '{full}' not found (not discovered within {timeout:g} s; see `mts node list`)")
    return full


def wait_for_topic_type(node: Any, topic: str, timeout: float) -> str:
    """The one type of a topic once discovered; CliError if it never appears or has several."""
    from rclpy.expand_topic_name import expand_topic_name

    try:
        full = expand_topic_name(topic, node.get_name(), node.get_namespace())
    except Exception as e:
        raise CliError(f"'{topic}' is not a valid topic name: {e}") from None  # rclpy raises: 1

    def find() -> list[str] | None:
        return next((t for n, t in node.get_topic_names_and_types() if n == full), None)

    types = wait_until(node, find, timeout)
    if types is None:
        raise CliError(
            f"topic '{full}' does not appear to be published yet (not discovered within {timeout:g} s); "
            "give the type after the topic name to wait for it"
        )
    if len(types) > 1:
        raise CliError(f"topic '{full}' has more than one type: [{', '.join(types)}]; give the type")
    return str(types[0])


# --- completion -------------------------------------------------------------------------


def _complete(lister: Callable[[Any], list[str]]) -> Callable[..., list[str]]:
    def completer(prefix: str = "", parsed_args: Any = None, **_: Any) -> list[str]:
        from mts_bringup.rostools import daemon

        with contextlib.suppress(daemon.DaemonError):
            graph = daemon.settled_graph(COMPLETION_SPIN)
            return sorted({n for n in lister(graph) if n.startswith(prefix)})
        with cli_node(None) as node:
            names = settled(node, lambda: sorted(set(lister(node))), COMPLETION_SPIN)
            found = [n for n in names if n.startswith(prefix)]
            if not found:  # a loaded machine discovers late: wait a little longer for a match
                found = (
                    wait_until(
                        node,
                        lambda: [n for n in lister(node) if n.startswith(prefix)] or None,
                        COMPLETION_EXTRA,
                    )
                    or []
                )
        return sorted(set(found))

    return completer


complete_topics = _complete(lambda node: [n for n, _ in topics(node)])
complete_services = _complete(lambda node: [n for n, _ in services(node)])
complete_nodes = _complete(lambda node: node_names(node))


def complete_types(prefix: str = "", **_: Any) -> list[str]:
    from mts_bringup.rostools.interfaces import all_type_names

    return [n for n in all_type_names() if n.startswith(prefix)]


def complete_message_types(prefix: str = "", **_: Any) -> list[str]:
    return [n for n in complete_types(prefix) if "/msg/" in n]


def complete_service_types(prefix: str = "", **_: Any) -> list[str]:
    return [n for n in complete_types(prefix) if "/srv/" in n]


def completer(action: argparse.Action, fn: Callable[..., list[str]]) -> None:
    """Attach an argcomplete completer to an argument."""
    action.completer = fn  # type: ignore[attr-defined]
