"""``mts node``: the nodes of a running graph, as ``ros2 node`` lists and describes them.

mts node list [-a] [-c]
mts node info NODE [--include-hidden]
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from mts_bringup.rostools import session as s

NAME = "mts node"


def build_parser() -> argparse.ArgumentParser:
    p, sub = s.family_parser(NAME, __doc__)
    s.add_node_listing_arguments(sub.add_parser("list", help="the nodes of the graph"))
    v = sub.add_parser("info", help="a node's subscriptions, publishers, services and actions")
    s.completer(v.add_argument("node_name", help="node name (e.g. /rig/stepper_driver)"), s.complete_nodes)
    v.add_argument("--include-hidden", action="store_true", help="hidden topics and services as well")
    s.add_node_arguments(v)
    return p


def _list(a: Any) -> int:
    names = s.listing(a, lambda node: sorted(s.node_names(node, a.all)))
    if not a.count_nodes and len(set(names)) < len(names):
        print(
            "WARNING: Be aware that there are nodes in the graph that share an exact name, "
            "which can have unintended side effects.",
            file=sys.stderr,
        )
    return s.print_listing(names, a.count_nodes)


def _section(title: str, entries: list[tuple[str, list[str]]], hidden: bool) -> None:
    print(f"  {title}:")
    shown = [(n, t) for n, t in entries if hidden or not s.is_hidden(n)]
    print(*[f"    {n}: {', '.join(t)}" for n, t in shown], sep="\n")


def _info(a: Any) -> int:
    full = s.absolute(a.node_name)
    with s.cli_node(a) as node:
        s.wait_for_node(node, full, a.spin_time, a.include_hidden)
        base, ns = s.split_node_name(full)

        def snapshot() -> tuple[Any, ...]:
            return (
                node.get_subscriber_names_and_types_by_node(base, ns),
                node.get_publisher_names_and_types_by_node(base, ns),
                node.get_service_names_and_types_by_node(base, ns),
                node.get_client_names_and_types_by_node(base, ns),
            )

        subs, pubs, srvs, clients = s.settled(node, snapshot, a.spin_time)
        try:
            from rclpy.action import (
                get_action_client_names_and_types_by_node,
                get_action_server_names_and_types_by_node,
            )

            asrv = get_action_server_names_and_types_by_node(node, base, ns)
            acli = get_action_client_names_and_types_by_node(node, base, ns)
        except ImportError:
            asrv, acli = [], []
        count = s.node_names(node, a.include_hidden).count(full)
    if count > 1:
        print(
            f'There are {count} nodes in the graph with the exact name "{full}". '
            "You are seeing information about only one of them.",
            file=sys.stderr,
        )
    print(full)
    _section("Subscribers", subs, a.include_hidden)
    _section("Publishers", pubs, a.include_hidden)
    _section("Service Servers", srvs, a.include_hidden)
    _section("Service Clients", clients, a.include_hidden)
    _section("Action Servers", asrv, a.include_hidden)
    _section("Action Clients", acli, a.include_hidden)
    return 0


def main(argv: list[str]) -> int:
    return s.run_cli(NAME, build_parser(), argv, lambda a: {"list": _list, "info": _info}[a.verb](a))
