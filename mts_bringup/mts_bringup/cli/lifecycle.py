"""``mts lifecycle``: states and transitions of managed (lifecycle) nodes, as
``ros2 lifecycle`` shows and triggers them.

  mts lifecycle nodes [-a] [-c]
  mts lifecycle get [NODE]
  mts lifecycle list NODE [-a]
  mts lifecycle set NODE TRANSITION          (a label such as deactivate, or its id)
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from mts_bringup.rostools import session as s

NAME = "mts lifecycle"
SERVICE_WAIT = 5.0  # s: longest wait for a lifecycle service and its answer


def build_parser() -> argparse.ArgumentParser:
    p, sub = s.family_parser(NAME, __doc__)
    s.add_node_listing_arguments(sub.add_parser("nodes", help="the nodes that have a lifecycle"))
    v = sub.add_parser("get", help="the current state of one lifecycle node, or of all")
    s.completer(v.add_argument("node_name", nargs="?", help="node name; all lifecycle nodes if omitted"),
                s.complete_nodes)  # fmt: skip
    v.add_argument("--include-hidden-nodes", action="store_true", help="hidden nodes as well")
    s.add_node_arguments(v)
    v = sub.add_parser("list", help="the transitions available from the current state")
    s.completer(v.add_argument("node_name", help="node name"), s.complete_nodes)
    v.add_argument("--include-hidden-nodes", action="store_true", help="hidden nodes as well")
    v.add_argument("-a", "--all", action="store_true", help="every transition of the state machine")
    s.add_node_arguments(v)
    v = sub.add_parser("set", help="trigger a transition")
    s.completer(v.add_argument("node_name", help="node name (e.g. /rig/stepper_driver)"), s.complete_nodes)
    v.add_argument("--include-hidden-nodes", action="store_true", help="hidden nodes as well")
    v.add_argument(
        "transition", help="transition label (configure, activate, deactivate, cleanup, shutdown) or id"
    )
    s.add_node_arguments(v)
    return p


def _lifecycle_nodes(node: Any, include_hidden: bool) -> list[str]:
    """Nodes that serve <node>/get_state of type lifecycle_msgs/srv/GetState."""
    srvs = dict(node.get_service_names_and_types())
    return sorted(
        {
            n
            for n in s.node_names(node, include_hidden)
            if "lifecycle_msgs/srv/GetState" in srvs.get(f"{n}/get_state", [])
        }
    )


def _find(node: Any, name: str | None, include_hidden: bool, timeout: float) -> str:
    full = s.absolute(name or "")
    found = s.wait_until(
        node, lambda: full if full in _lifecycle_nodes(node, include_hidden) else None, timeout
    )
    if found is None:
        raise s.CliError(f"lifecycle node '{full}' not found (see `mts lifecycle nodes`)")
    return full


def _request(node: Any, srv_type: Any, service: str, request: Any) -> Any:

    client = node.create_client(srv_type, service)
    try:
        if not client.wait_for_service(timeout_sec=SERVICE_WAIT):
            raise s.CliError(f"service {service} not available within {SERVICE_WAIT:g} s")
        future = client.call_async(request)
        s.spin_until_future_complete(node, future, timeout_sec=SERVICE_WAIT)
        if not future.done() or future.result() is None:
            raise s.CliError(
                f"Exception while calling service {service}: {future.exception() or 'no answer'}"
            )
        return future.result()
    finally:
        node.destroy_client(client)


def _nodes(a: Any) -> int:
    return s.print_listing(s.listing(a, lambda node: _lifecycle_nodes(node, a.all)), a.count_nodes)


def _get(a: Any) -> int:
    from lifecycle_msgs.srv import GetState

    with s.cli_node(a) as node:
        if a.node_name:
            targets = [_find(node, a.node_name, a.include_hidden_nodes, a.spin_time)]
        else:
            targets = s.settled(node, lambda: _lifecycle_nodes(node, a.include_hidden_nodes), a.spin_time)
        for full in targets:
            try:
                st = _request(node, GetState, f"{full}/get_state", GetState.Request()).current_state
            except s.CliError as e:
                if a.node_name:
                    raise
                print(e, file=sys.stderr)
                continue
            print(("" if a.node_name else f"{full}: ") + f"{st.label} [{st.id}]")
    return 0


def _transitions(node: Any, full: str, graph: bool) -> list[Any]:
    from lifecycle_msgs.srv import GetAvailableTransitions

    service = f"{full}/get_transition_graph" if graph else f"{full}/get_available_transitions"
    return list(
        _request(
            node, GetAvailableTransitions, service, GetAvailableTransitions.Request()
        ).available_transitions
    )


def _list(a: Any) -> int:
    with s.cli_node(a) as node:
        full = _find(node, a.node_name, a.include_hidden_nodes, a.spin_time)
        for t in _transitions(node, full, a.all):
            print(
                f"- {t.transition.label} [{t.transition.id}]\n\tStart: {t.start_state.label}\n\tGoal: {t.goal_state.label}"
            )
    return 0


def _set(a: Any) -> int:
    from lifecycle_msgs.srv import ChangeState

    with s.cli_node(a) as node:
        full = _find(node, a.node_name, a.include_hidden_nodes, a.spin_time)
        available = _transitions(node, full, False)
        chosen = next((t.transition for t in available if t.transition.label == a.transition), None)
        if chosen is None:
            chosen = next((t.transition for t in available if str(t.transition.id) == a.transition), None)
        if chosen is None:
            listing = "".join(f"\n- {t.transition.label} [{t.transition.id}]" for t in available)
            raise s.CliError(f"Unknown transition requested, available ones are:{listing}")
        # ros2lifecycle set: a refused transition, or a change_state call that raised, is
        # reported on stderr and the command returns nothing (exit 0); an unknown transition
        # or node returns its message (exit 1)
        try:
            ok = _request(
                node, ChangeState, f"{full}/change_state", ChangeState.Request(transition=chosen)
            ).success
        except s.CliError as e:
            print(f"{NAME}: {e}", file=sys.stderr)
            return 0
    if ok:
        print("Transitioning successful")
    else:
        print("Transitioning failed", file=sys.stderr)
    return 0


def main(argv: list[str]) -> int:
    return s.run_cli(
        NAME,
        build_parser(),
        argv,
        lambda a: {"nodes": _nodes, "get": _get, "list": _list, "set": _set}[a.verb](a),
    )
