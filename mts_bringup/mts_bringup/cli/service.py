"""``mts service``: the services of a running graph, as ``ros2 service`` lists and calls them.

mts service list [-t] [-c] [--include-hidden-services]
mts service type SERVICE
mts service call SERVICE TYPE [VALUES] [-r HZ]     (VALUES in YAML: '{data: true}')
"""

from __future__ import annotations

import argparse
import time
from typing import Any

from mts_bringup.rostools import session as s

NAME = "mts service"


def build_parser() -> argparse.ArgumentParser:
    p, sub = s.family_parser(NAME, __doc__)
    v = sub.add_parser("list", help="the services of the graph")
    s.add_name_listing_arguments(v, "service")
    s.add_node_arguments(v)
    v = sub.add_parser("type", help="the type of a service")
    s.completer(v.add_argument("service_name", help="service name"), s.complete_services)
    s.add_node_arguments(v)
    v = sub.add_parser("call", help="call a service with a request given in YAML")
    s.completer(v.add_argument("service_name", help="service name (e.g. /rig/stepper_driver/emergency_stop)"),
                s.complete_services)  # fmt: skip
    s.completer(v.add_argument("service_type", help="service type (e.g. std_srvs/srv/Trigger)"),
                s.complete_service_types)  # fmt: skip
    s.add_values_arguments(
        v,
        "request fields in YAML ('{data: true}'); default all zero",
        "read the request fields from standard input",
    )
    v.add_argument("-r", "--rate", type=float, metavar="N", help="Hz: repeat the call at this rate")
    s.add_node_arguments(v)
    return p


def _list(a: Any) -> int:
    found = s.listing(a, lambda node: sorted(s.services(node, a.include_hidden_services)))
    return s.print_listing(s.typed_names(found, a.show_types), a.count_services)


def _type(a: Any) -> int:
    with s.cli_node(a) as node:
        types = s.wait_until(
            node, lambda: next((t for n, t in node.get_service_names_and_types() if n == a.service_name), None),
            a.spin_time,
        )  # fmt: skip
    if types is None:
        raise s.CliError(f"Unknown service '{a.service_name}'")
    print("\n".join(types))
    return 0


def _call(a: Any) -> int:
    import rclpy

    from mts_bringup.rostools.interfaces import get_service

    if a.rate is not None and not a.rate > 0:
        raise s.CliError(f"--rate {a.rate}: must be > 0 Hz")  # ros2service: RuntimeError, exit 1
    srv = s.interface_class(get_service, a.service_type)
    request = srv.Request()
    s.fill(request, a, "request")
    with s.cli_node(a) as node:
        client = node.create_client(srv, a.service_name)
        if not client.service_is_ready():
            print("waiting for service to become available...", flush=True)
            while not client.wait_for_service(timeout_sec=1.0):
                s.check_stop()
        while True:
            print(f"requester: making request: {request!r}\n", flush=True)
            started = time.monotonic()
            future = client.call_async(request)
            s.spin_until_future_complete(node, future)
            if future.result() is None:
                raise s.CliError(f"Exception while calling service: {future.exception()!r}")
            print(f"response:\n{future.result()!r}\n", flush=True)
            if a.rate is None or not rclpy.ok():
                break
            time.sleep(max(0.0, started + 1.0 / a.rate - time.monotonic()))
            s.check_stop()
    return 0


def main(argv: list[str]) -> int:
    return s.run_cli(
        NAME, build_parser(), argv, lambda a: {"list": _list, "type": _type, "call": _call}[a.verb](a)
    )
