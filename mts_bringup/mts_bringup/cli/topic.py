"""``mts topic``: look at and drive the topics of a running graph, as ``ros2 topic`` does.

  mts topic list [-t] [-c] [-v] [--include-hidden-topics]
  mts topic info TOPIC [-v]
  mts topic type TOPIC
  mts topic echo TOPIC [TYPE] [--once] [--field a.b] [--csv] [--timeout S] [--qos-* ...]
  mts topic hz TOPIC [--window N] [--wall-time]
  mts topic bw TOPIC [--window N]
  mts topic pub TOPIC TYPE [VALUES] [-1 | -t N] [-r HZ] [-w N] [--qos-* ...]

Arguments, options and output are those of ros2cli on Jazzy: echo prints one YAML document
per message, each followed by '---'; hz prints 'average rate' with min, max, std dev and the
window once a second; pub and echo take and print YAML.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections import deque
from collections.abc import Callable
from typing import Any, TypeVar

from mts_bringup.rostools import session as s
from mts_bringup.rostools.qos import add_qos_arguments, profile_from_args, subscription_profile

T = TypeVar("T")

NAME = "mts topic"
DEFAULT_WINDOW = 10000
HZ_QUEUE_DEPTH = 1000  # messages held for `hz` while it waits for the CPU


def _checked(
    convert: Callable[[str], T], ok: Callable[[T], bool], must: str, unreadable: str = ""
) -> Callable[[str], T]:
    """An argparse type: ``convert(text)`` where ``ok`` holds for it; otherwise argparse reports
    "argument -w/--window: 'TEXT': MUST" (UNREADABLE instead, when given, for text ``convert``
    cannot read) and exits 2. The number options differ only in what they convert to, test
    and say."""

    def parse(text: str) -> T:
        try:
            v = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: {unreadable or must}") from None
        if not ok(v):
            raise argparse.ArgumentTypeError(f"{text!r}: {must}")
        return v

    return parse


_positive_int = _checked(int, lambda v: v > 0, "must be a positive integer")
_nonnegative_int = _checked(int, lambda v: v >= 0, "must be an integer >= 0")
_positive_float = _checked(float, lambda v: v > 0 and math.isfinite(v), "must be > 0", "not a number")


def _filter_arg(p: argparse.ArgumentParser, help_: str, metavar: str | None = None) -> None:
    """``--filter``: a Python expression of the message ``m`` (echo, hz), compiled by
    :func:`_filter` into the test each message passes."""
    p.add_argument("--filter", dest="filter_expr", metavar=metavar, help=help_)


def _topic_arg(
    p: argparse.ArgumentParser, dest: str = "topic_name", help_: str = "topic name (e.g. /rig/sheet/state)"
) -> None:
    s.completer(p.add_argument(dest, help=help_), s.complete_topics)


def build_parser() -> argparse.ArgumentParser:
    p, sub = s.family_parser(NAME, __doc__)

    v = sub.add_parser("list", help="the topics of the graph")
    s.add_name_listing_arguments(v, "topic")
    v.add_argument("-v", "--verbose", action="store_true", help="publishers and subscribers of each topic")
    s.add_node_arguments(v)

    v = sub.add_parser("info", help="type and publisher/subscription counts of a topic")
    _topic_arg(v)
    v.add_argument("-v", "--verbose", action="store_true", help="each endpoint: node, type, GID, QoS")
    s.add_node_arguments(v)

    v = sub.add_parser("type", help="the type of a topic")
    _topic_arg(v)
    v.add_argument("--include-hidden-topics", action="store_true", help="hidden topics as well")
    s.add_node_arguments(v)

    v = sub.add_parser("echo", help="print the messages of a topic (YAML documents separated by ---)")
    _topic_arg(v)
    s.completer(v.add_argument("message_type", nargs="?", help="type (e.g. mts_interfaces/msg/SheetState)"),
                s.complete_message_types)  # fmt: skip
    add_qos_arguments(v, "subscribe", "sensor_data")
    v.add_argument(
        "--csv", action="store_true", help="all leaf fields of each message on one comma-separated line"
    )
    v.add_argument(
        "--field", default=None, help="print only this field ('.' selects sub-fields: header.stamp)"
    )
    v.add_argument("-f", "--full-length", action="store_true", help="do not truncate arrays and strings")
    v.add_argument("-l", "--truncate-length", type=_nonnegative_int, default=128,
                   help="cut arrays, bytes and strings after this many elements (default 128)")  # fmt: skip
    v.add_argument("--no-arr", action="store_true", help="do not print array fields")
    v.add_argument("--no-str", action="store_true", help="do not print string fields")
    v.add_argument("--flow-style", action="store_true", help="YAML flow style (not with --csv)")
    v.add_argument("--no-lost-messages", action="store_true", help="do not report lost messages")
    v.add_argument("--raw", action="store_true", help="print the serialized bytes")
    _filter_arg(v, "print only messages for which this Python expression of m is true")
    v.add_argument("--once", action="store_true", help="print the first message and exit")
    v.add_argument("--timeout", type=_positive_float, metavar="S", help="s, stop after this long")
    v.add_argument("-i", "--include-message-info", action="store_true", help="also print each message's info")
    s.add_node_arguments(v)

    v = sub.add_parser("hz", help="the rate a topic is published at")
    _topic_arg(v)
    v.add_argument("-w", "--window", dest="window_size", type=_positive_int, default=DEFAULT_WINDOW, metavar="WINDOW",
                   help=f"window, in messages, of the statistics (default {DEFAULT_WINDOW})")  # fmt: skip
    _filter_arg(v, "count only messages for which EXPR of m is true", "EXPR")
    v.add_argument(
        "--wall-time", dest="use_wtime", action="store_true", help="measure on the wall clock, not ROS time"
    )
    s.add_node_arguments(v)

    v = sub.add_parser("bw", help="the bandwidth a topic uses")
    _topic_arg(v, "topic", "topic to measure")
    v.add_argument("-w", "--window", type=_positive_int, default=100, metavar="WINDOW",
                   help="window, in messages, of the statistics (default 100)")  # fmt: skip
    s.add_node_arguments(v)

    v = sub.add_parser("pub", help="publish a message given in YAML")
    _topic_arg(v)
    s.completer(v.add_argument("message_type", help="type (e.g. mts_interfaces/msg/SpeedCommand)"),
                s.complete_message_types)  # fmt: skip
    s.add_values_arguments(
        v, "field values in YAML ('{speed: 0.05}'); default all zero", "read the values from standard input"
    )
    v.add_argument(
        "-r", "--rate", type=_positive_float, default=1.0, metavar="N", help="Hz, publishing rate (default 1)"
    )
    v.add_argument(
        "-p",
        "--print",
        type=int,
        default=1,
        metavar="N",
        help="print every N-th message (default 1; 0: none)",
    )
    g = v.add_mutually_exclusive_group()
    g.add_argument("-1", "--once", action="store_true", help="publish one message and exit")
    g.add_argument(
        "-t", "--times", type=_nonnegative_int, default=0, help="publish this many messages and exit"
    )
    v.add_argument("-w", "--wait-matching-subscriptions", type=_nonnegative_int, default=None,
                   help="wait for this many matching subscriptions (default 1 with --once/--times, else 0)")  # fmt: skip
    v.add_argument("--max-wait-time-secs", type=_positive_float, default=None,
                   help="s, longest wait for the matching subscriptions")  # fmt: skip
    v.add_argument("--keep-alive", type=_positive_float, default=0.1, metavar="S",
                   help="s, keep the publisher alive after the last message (default 0.1)")  # fmt: skip
    v.add_argument("-n", "--node-name", help="name of the publishing node")
    add_qos_arguments(v, "publish", "default")
    s.add_node_arguments(v)
    return p


def _list(a: Any) -> int:
    # the endpoint counts of -v are taken from the same settled graph as the names
    def snapshot(node: Any) -> tuple[list[tuple[str, list[str]]], dict[str, tuple[int, int]]]:
        found = sorted(s.topics(node, a.include_hidden_topics))
        counts = (
            {n: (node.count_publishers(n), node.count_subscribers(n)) for n, _ in found} if a.verbose else {}
        )
        return found, counts

    found, counts = s.listing(a, snapshot)
    if a.verbose and not a.count_topics:
        for pub in (True, False):
            lines = ["Published topics:" if pub else "Subscribed topics:"]
            for n, types in found:
                c = counts[n][0 if pub else 1]
                if c:
                    kind = "publisher" if pub else "subscriber"
                    lines.append(f" * {n} [{', '.join(types)}] {c} {kind}{'s' if c > 1 else ''}")
            print("\n".join(lines) + "\n")
        return 0
    return s.print_listing(s.typed_names(found, a.show_types), a.count_topics)


def _types_of(node: Any, topic: str, spin_time: float) -> list[str] | None:
    return s.wait_until(
        node, lambda: next((t for n, t in node.get_topic_names_and_types() if n == topic), None), spin_time
    )


def _info(a: Any) -> int:
    with s.cli_node(a) as node:
        types = _types_of(node, a.topic_name, a.spin_time)
        if types is None:
            raise s.CliError(f"Unknown topic '{a.topic_name}'")
        # the endpoints of a topic arrive one by one: the counts and the -v lists are read
        # together from the settled graph, so they agree (read apart, 2 subscriptions were
        # counted and then 1 listed)
        pubs, subs = s.settled(
            node,
            lambda: (
                node.get_publishers_info_by_topic(a.topic_name),
                node.get_subscriptions_info_by_topic(a.topic_name),
            ),
            a.spin_time,
        )
        end = "\n\n" if a.verbose else "\n"
        print(f"Type: {types[0] if len(types) == 1 else types}", end=end)
        print(f"Publisher count: {len(pubs)}", end=end)
        if a.verbose:
            for info in pubs:
                print(info, end=end)
        print(f"Subscription count: {len(subs)}", end=end)
        if a.verbose:
            for info in subs:
                print(info, end=end)
    return 0


def _type(a: Any) -> int:
    with s.cli_node(a) as node:
        types = _types_of(node, a.topic_name, a.spin_time)
    if types is None or (s.is_hidden(a.topic_name) and not a.include_hidden_topics):
        raise s.CliError(f"Unknown topic '{a.topic_name}'")
    print("\n".join(types))
    return 0


def _msg_class(node: Any, topic: str, type_name: str | None, wait: float) -> Any:
    from mts_bringup.rostools.interfaces import get_message

    return s.interface_class(get_message, type_name or s.wait_for_topic_type(node, topic, wait))


def _filter(expr: str | None) -> Any:
    if not expr:
        return None
    try:
        code = compile(expr, "--filter", "eval")
    except SyntaxError as e:
        # ros2topic compiles it unguarded: the SyntaxError ends the command with 1
        raise s.CliError(f"--filter {expr!r}: not a Python expression ({e.msg})") from None
    return lambda m: eval(code, {}, {"m": m})  # the user's own expression, as ros2cli evaluates it


def _echo(a: Any) -> int:
    from rclpy.event_handler import SubscriptionEventCallbacks

    from mts_bringup.rostools.convert import to_csv, to_yaml

    field = [f for f in a.field.split(".") if f] if a.field is not None else None
    if field is not None and not field:
        raise s.CliError(f"--field {a.field!r}: not a field name")  # ros2topic: RuntimeError, 1
    keep = _filter(a.filter_expr)
    trunc = None if a.full_length else a.truncate_length
    state = {"done": False, "printed": 0}

    def on_message(msg: Any, info: Any = None) -> None:
        sub = msg
        for f in field or ():
            try:
                sub = getattr(sub, f)
            except AttributeError:
                raise s.CliError(f"--field {a.field!r}: {type(sub).__name__} has no field {f!r}") from None
        if keep is not None and not keep(sub):
            return
        if a.once:
            state["done"] = True
        if not hasattr(sub, "__slots__"):  # raw bytes or a field of a primitive type
            if a.include_message_info:
                print(f"---Got new message, message info:---\n{info}\n---Message data:---")
            print(sub, end="\n---\n", flush=True)
            return
        if a.csv:
            text = to_csv(sub, truncate_length=trunc, no_arr=a.no_arr, no_str=a.no_str)
            if a.include_message_info and info is not None:
                text = ",".join(str(x) for x in dict(info).values()) + "," + text
            print(text, flush=True)
            return
        if a.include_message_info and info is not None:
            import yaml

            print(yaml.safe_dump(dict(info)), end="---\n")
        print(to_yaml(sub, truncate_length=trunc, no_arr=a.no_arr, no_str=a.no_str, flow_style=a.flow_style),
              end="---\n", flush=True)  # fmt: skip

    def on_lost(status: Any) -> None:
        print(
            f"A message was lost!!!\n\ttotal count change:{status.total_count_change}"
            f"\n\ttotal count: {status.total_count}",
            end="---\n",
        )

    with s.cli_node(a) as node:
        cls = _msg_class(
            node, a.topic_name, a.message_type, a.spin_time if a.message_type else s.DEFAULT_WAIT
        )
        profile, notes = subscription_profile(node, a.topic_name, a)
        for n in notes:
            print(n)
        events = None if a.no_lost_messages else SubscriptionEventCallbacks(message_lost=on_lost)
        try:
            node.create_subscription(
                cls, a.topic_name, on_message, profile, event_callbacks=events, raw=a.raw
            )
        except Exception:  # the RMW may not support the message-lost event
            node.create_subscription(cls, a.topic_name, on_message, profile, raw=a.raw)
        end = time.monotonic() + a.timeout if a.timeout else math.inf
        while not state["done"] and time.monotonic() < end:
            s.spin_once(node, min(0.1, max(0.0, end - time.monotonic())))
    return 0


def _hz(a: Any) -> int:
    import rclpy
    from rclpy.clock import Clock, ClockType
    from rclpy.qos import QoSProfile, qos_profile_sensor_data

    keep = _filter(a.filter_expr)
    with s.cli_node(a) as node:
        cls = _msg_class(node, a.topic_name, None, s.DEFAULT_WAIT)
        clock = Clock(clock_type=ClockType.SYSTEM_TIME) if a.use_wtime else node.get_clock()
        deltas: deque[int] = deque(maxlen=a.window_size)
        st = {"t0": -1, "tn": 0, "printed": 0}

        def on_message(m: Any) -> None:
            if keep is not None and not keep(m):
                return
            now = clock.now().nanoseconds
            if now == 0:  # ROS time not started, or reset
                if deltas:
                    print("time has reset, resetting counters")
                    deltas.clear()
                return
            if st["t0"] < 0 or st["t0"] > now:
                st["t0"] = st["tn"] = now
                deltas.clear()
                return
            deltas.append(now - st["tn"])
            st["tn"] = now

        # sensor-data QoS as ros2cli, with a deeper queue: a process starved of CPU for a few
        # ms then still counts every message that arrived, and the rate is the publisher's
        profile = QoSProfile(
            history=qos_profile_sensor_data.history,
            depth=HZ_QUEUE_DEPTH,
            reliability=qos_profile_sensor_data.reliability,
            durability=qos_profile_sensor_data.durability,
        )
        node.create_subscription(cls, a.topic_name, on_message, profile)
        while rclpy.ok():
            s.spin_once(node, 0.1)
            if not deltas:
                continue
            if st["printed"] == 0:
                st["printed"] = st["tn"]
                continue
            if st["tn"] < st["printed"] + 1_000_000_000:
                continue
            n = len(deltas)
            mean = sum(deltas) / n
            rate = 1e9 / mean if mean > 0 else 0.0
            std = math.sqrt(sum((x - mean) ** 2 for x in deltas) / n)
            st["printed"] = st["tn"]
            print(
                f"average rate: {rate:.3f}\n\tmin: {min(deltas) * 1e-9:.3f}s max: {max(deltas) * 1e-9:.3f}s "
                f"std dev: {std * 1e-9:.5f}s window: {n}",
                flush=True,
            )
    return 0


def _size_text(n: float, scale: float) -> str:
    if scale == 1:
        return f"{n:.0f} B"
    return f"{n / scale:.2f} {'KB' if scale == 1e3 else 'MB'}"


def _bw(a: Any) -> int:
    import rclpy
    from rclpy.qos import qos_profile_sensor_data

    with s.cli_node(a) as node:
        cls = _msg_class(node, a.topic, None, s.DEFAULT_WAIT)
        clock = node.get_clock()
        samples: deque[tuple[int, int]] = deque(maxlen=a.window)
        node.create_subscription(
            cls, a.topic, lambda raw: samples.append((clock.now().nanoseconds, len(raw))), qos_profile_sensor_data,
            raw=True,
        )  # fmt: skip
        print(f"Subscribed to [{a.topic}]", flush=True)
        next_print = time.monotonic() + 1.0
        while rclpy.ok():
            s.spin_once(node, 0.1)
            if time.monotonic() < next_print:
                continue
            next_print += 1.0
            if len(samples) < 2:
                continue
            t0, now = samples[0][0], clock.now().nanoseconds
            if now <= t0:
                print("WARNING: time is reset!", file=sys.stderr)
                samples.clear()
                continue
            sizes = [n for _, n in samples]
            total = sum(sizes)
            per_s = total / ((now - t0) * 1e-9)
            scale = 1.0 if per_s < 1e3 else 1e3 if per_s < 1e6 else 1e6
            mean, lo, hi = (_size_text(x, scale) for x in (total / len(sizes), min(sizes), max(sizes)))
            print(f"{_size_text(per_s, scale)}/s from {len(sizes)} messages\n\tMessage size mean: {mean} "
                  f"min: {lo} max: {hi}", flush=True)  # fmt: skip
    return 0


def _pub(a: Any) -> int:
    import rclpy

    from mts_bringup.rostools.interfaces import get_message

    cls = s.interface_class(get_message, a.message_type)
    msg = cls()
    stampers = s.fill(msg, a, stamp_now=True)
    times = 1 if a.once else a.times
    wait_subs = (
        a.wait_matching_subscriptions if a.wait_matching_subscriptions is not None else int(times != 0)
    )
    if wait_subs == 0 and a.max_wait_time_secs is not None:
        raise s.CliError(
            "--max-wait-time-secs is only effective with --wait-matching-subscriptions, --once or --times", 2
        )
    with s.cli_node(a, name=a.node_name) as node:
        pub = node.create_publisher(cls, a.topic_name, profile_from_args(a))
        waited = 0.0
        while pub.get_subscription_count() < wait_subs:
            if waited % 1.0 < 0.05:
                print(f"Waiting for at least {wait_subs} matching subscription(s)...", flush=True)
            if a.max_wait_time_secs is not None and waited >= a.max_wait_time_secs:
                raise s.CliError(
                    f"Timed out waiting for subscribers: Expected {wait_subs} subscribers but only got "
                    f"{pub.get_subscription_count()} subscribers"
                )
            s.spin_for(node, 0.1)
            waited += 0.1
        print("publisher: beginning loop", flush=True)
        count = 0

        def publish() -> None:
            nonlocal count
            stamp = node.get_clock().now().to_msg()
            for st in stampers:
                st(stamp)
            count += 1
            if a.print and count % a.print == 0:
                print(f"publishing #{count}: {msg!r}\n", flush=True)
            pub.publish(msg)

        publish()
        if times != 1:
            node.create_timer(1.0 / a.rate, publish)
            while rclpy.ok() and (times == 0 or count < times):
                s.spin_once(node, 0.1)
        s.spin_for(node, a.keep_alive)
    return 0


VERBS = {"list": _list, "info": _info, "type": _type, "echo": _echo, "hz": _hz, "bw": _bw, "pub": _pub}


def main(argv: list[str]) -> int:
    return s.run_cli(NAME, build_parser(), argv, lambda a: VERBS[a.verb](a))
