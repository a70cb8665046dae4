"""``mts param``: the parameters of running nodes, through their parameter services, as
``ros2 param`` reads and changes them.

  mts param list [NODE] [--param-type] [--filter REGEX] [--param-prefixes P ...]
  mts param get NODE NAME [--hide-type]
  mts param set NODE NAME VALUE          (VALUE in YAML: 0.08, true, '[1, 2]', text)
  mts param describe NODE NAME ...
  mts param dump NODE > FILE             (a ROS 2 parameter file: --params-file and `load` read it)
  mts param load NODE FILE [--no-use-wildcard]

A value the node refuses prints "Setting parameter failed: <the node's reason>" on stderr and
exits 0, as ros2param set does.
"""

from __future__ import annotations

import argparse
import re
import sys
from typing import Any

from mts_bringup.rostools import session as s

NAME = "mts param"
SERVICE_WAIT = 5.0  # s: longest wait for a node's parameter services


def _node_arg(p: argparse.ArgumentParser, optional: bool = False) -> None:
    help_ = "node name (e.g. /rig/fuzzy_controller)" + ("; all nodes if omitted" if optional else "")
    a = p.add_argument("node_name", nargs="?" if optional else None, help=help_)
    s.completer(a, s.complete_nodes)
    p.add_argument("--include-hidden-nodes", action="store_true", help="hidden nodes as well")
    p.add_argument(
        "--timeout", type=float, default=s.DEFAULT_WAIT, metavar="S",
        help=f"s, wait this long for the node to appear (default {s.DEFAULT_WAIT:g})",
    )  # fmt: skip
    s.add_node_arguments(p)


def _complete_params(prefix: str = "", parsed_args: Any = None, **_: Any) -> list[str]:
    if parsed_args is None or not getattr(parsed_args, "node_name", None):
        return []
    with s.cli_node(None) as node:
        names = _list_names(node, s.absolute(parsed_args.node_name), [])
    return [n for n in names if n.startswith(prefix)]


def build_parser() -> argparse.ArgumentParser:
    p, sub = s.family_parser(NAME, __doc__)
    v = sub.add_parser("list", help="the parameter names of one node or of every node")
    _node_arg(v, optional=True)
    v.add_argument("--filter", nargs=1, help="only names matching this regular expression")
    v.add_argument("--param-prefixes", nargs="+", default=[], help="only names with these prefixes")
    v.add_argument("--param-type", action="store_true", help="also print each parameter's type")
    v = sub.add_parser("get", help="a parameter's value")
    _node_arg(v)
    s.completer(v.add_argument("parameter_name", help="parameter name"), _complete_params)
    v.add_argument("--hide-type", action="store_true", help="print the value alone")
    v = sub.add_parser("set", help="set a parameter (the node may refuse, with its reason)")
    _node_arg(v)
    s.completer(v.add_argument("parameter_name", help="parameter name"), _complete_params)
    v.add_argument("value", help="the value, in YAML (0.08, true, '[1, 2]', text)")
    v = sub.add_parser("describe", help="type, description and constraints of parameters")
    _node_arg(v)
    s.completer(v.add_argument("parameter_names", nargs="+", help="parameter names"), _complete_params)
    v = sub.add_parser("dump", help="every parameter of a node as a ROS 2 parameter file, on stdout")
    _node_arg(v)
    v = sub.add_parser("load", help="set the parameters of a ROS 2 parameter file on a node")
    _node_arg(v)
    v.add_argument("parameter_file", help="parameter file (YAML, as `mts param dump` writes)")
    v.add_argument("--no-use-wildcard", action="store_true", help="ignore the file's '/**' section")
    return p


def _client(node: Any, full: str) -> Any:
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(node, full)
    if not client.wait_for_services(timeout_sec=SERVICE_WAIT):
        raise s.CliError(f"Wait for service timed out waiting for parameter services for node {full}")
    return client


def _call(node: Any, future: Any, full: str, what: str) -> Any:

    s.spin_until_future_complete(node, future, timeout_sec=SERVICE_WAIT)
    if not future.done():
        raise s.CliError(f"{what} on node {full}: no answer within {SERVICE_WAIT:g} s")
    if future.result() is None:
        raise s.CliError(f"Exception while calling service of node '{full}': {future.exception()}")
    return future.result()


def _list_names(node: Any, full: str, prefixes: list[str]) -> list[str]:
    client = _client(node, full)
    return sorted(
        _call(node, client.list_parameters(prefixes=prefixes), full, "list_parameters").result.names
    )


def type_name(t: int) -> str:
    from rcl_interfaces.msg import ParameterType as P

    return {
        P.PARAMETER_BOOL: "boolean", P.PARAMETER_INTEGER: "integer", P.PARAMETER_DOUBLE: "double",
        P.PARAMETER_STRING: "string", P.PARAMETER_BYTE_ARRAY: "byte array",
        P.PARAMETER_BOOL_ARRAY: "boolean array", P.PARAMETER_INTEGER_ARRAY: "integer array",
        P.PARAMETER_DOUBLE_ARRAY: "double array", P.PARAMETER_STRING_ARRAY: "string array",
        P.PARAMETER_NOT_SET: "not set",
    }.get(t, f"unknown ({t})")  # fmt: skip


def _list(a: Any) -> int:
    regex = re.compile(a.filter[0]) if a.filter else None
    with s.cli_node(a) as node:
        if a.node_name:
            targets = [s.wait_for_node(node, a.node_name, a.timeout, a.include_hidden_nodes)]
        else:
            targets = sorted(
                set(s.settled(node, lambda: sorted(s.node_names(node, a.include_hidden_nodes)), a.spin_time))
            )
        for full in targets:
            try:
                names = _list_names(node, full, a.param_prefixes)
            except s.CliError as e:
                if a.node_name:
                    raise
                print(e, file=sys.stderr)
                continue
            if regex is not None:
                names = [n for n in names if regex.match(n)]
            if not a.node_name and names:
                print(f"{full}:")
            types = {}
            if a.param_type and names:
                client = _client(node, full)
                res = _call(node, client.describe_parameters(names), full, "describe_parameters")
                types = {d.name: type_name(d.type) for d in res.descriptors}
            for n in names:
                print(f"  {n} (type: {types[n]})" if a.param_type else f"  {n}")
    return 0


def _get(a: Any) -> int:
    from rcl_interfaces.msg import ParameterType as P

    with s.cli_node(a) as node:
        full = s.wait_for_node(node, a.node_name, a.timeout, a.include_hidden_nodes)
        res = _call(node, _client(node, full).get_parameters([a.parameter_name]), full, "get_parameters")
    if not res.values:
        raise s.CliError(f"Parameter not set: {a.parameter_name!r} on {full}")
    v = res.values[0]
    table = {
        P.PARAMETER_BOOL: ("Boolean value is:", v.bool_value),
        P.PARAMETER_INTEGER: ("Integer value is:", v.integer_value),
        P.PARAMETER_DOUBLE: ("Double value is:", v.double_value),
        P.PARAMETER_STRING: ("String value is:", v.string_value),
        P.PARAMETER_BYTE_ARRAY: ("Byte values are:", v.byte_array_value),
        P.PARAMETER_BOOL_ARRAY: ("Boolean values are:", v.bool_array_value),
        P.PARAMETER_INTEGER_ARRAY: ("Integer values are:", list(v.integer_array_value)),
        P.PARAMETER_DOUBLE_ARRAY: ("Double values are:", list(v.double_array_value)),
        P.PARAMETER_STRING_ARRAY: ("String values are:", v.string_array_value),
        P.PARAMETER_NOT_SET: ("Parameter not set.", None),
    }
    if v.type not in table:
        raise s.CliError(f"Unknown parameter type '{v.type}'")
    label, value = table[v.type]
    if a.hide_type:
        print(value)
    else:
        print(label if value is None else f"{label} {value}")
    return 0


def _report(name: str | None, result: Any) -> bool:
    what = f"Set parameter {name}" if name else "Set parameter"
    if result.successful:
        print(f"{what} successful" + (f": {result.reason}" if result.reason else ""))
        return True
    failed = f"Set parameter {name} failed" if name else "Setting parameter failed"
    print(failed + (f": {result.reason}" if result.reason else ""), file=sys.stderr)
    return False


def _set(a: Any) -> int:
    from rcl_interfaces.msg import Parameter

    from mts_bringup.rostools.convert import parameter_value

    with s.cli_node(a) as node:
        full = s.wait_for_node(node, a.node_name, a.timeout, a.include_hidden_nodes)
        client = _client(node, full)
        described = _call(node, client.describe_parameters([a.parameter_name]), full, "describe_parameters")
        declared = described.descriptors[0].type if described.descriptors else None
        p = Parameter(name=a.parameter_name, value=parameter_value(a.value, declared))
        res = _call(node, client.set_parameters([p]), full, "set_parameters")
    _report(None, res.results[0])
    return 0  # ros2param set: a refused value is reported on stderr, and the command succeeded


def _describe(a: Any) -> int:
    with s.cli_node(a) as node:
        full = s.wait_for_node(node, a.node_name, a.timeout, a.include_hidden_nodes)
        res = _call(
            node, _client(node, full).describe_parameters(a.parameter_names), full, "describe_parameters"
        )
    for d in res.descriptors:
        print("Parameter name:", d.name)
        print("  Type:", type_name(d.type))
        if d.description:
            print("  Description:", d.description)
        print("  Constraints:")
        if d.read_only:
            print("    Read only: true")
        ranges = list(d.floating_point_range) + list(d.integer_range)
        if ranges:
            print("    Min value:", ranges[0].from_value)
            print("    Max value:", ranges[0].to_value)
            if ranges[0].step:
                print("    Step:", ranges[0].step)
        if d.additional_constraints:
            print("    Additional constraints:", d.additional_constraints)
    return 0


def dump_text(full: str, values: dict[str, Any]) -> str:
    """A node's parameters as a ROS 2 parameter file: dotted names nest, as rcl reads them."""
    import yaml

    params: dict[str, Any] = {}
    for name in sorted(values):
        d = params
        *heads, last = name.split(".")
        for h in heads:
            d = d.setdefault(h, {})
        d[last] = values[name]
    return str(yaml.safe_dump({full: {"ros__parameters": params}}, default_flow_style=False))


def _dump(a: Any) -> int:
    from rclpy.parameter import parameter_value_to_python

    with s.cli_node(a) as node:
        full = s.wait_for_node(node, a.node_name, a.timeout, a.include_hidden_nodes)
        names = _list_names(node, full, [])
        res = _call(node, _client(node, full).get_parameters(names), full, "get_parameters")
    values = {n: parameter_value_to_python(v) for n, v in zip(names, res.values, strict=True)}
    print(dump_text(full, values))
    return 0


def _load(a: Any) -> int:
    from rclpy.parameter import parameter_dict_from_yaml_file

    try:
        params = list(parameter_dict_from_yaml_file(a.parameter_file, not a.no_use_wildcard).values())
    except FileNotFoundError:  # ros2param load: rclpy raises, exit 1
        raise s.CliError(f"{a.parameter_file}: no such file") from None
    except Exception as e:
        raise s.CliError(f"{a.parameter_file}: not a ROS 2 parameter file ({e})") from None
    with s.cli_node(a) as node:
        full = s.wait_for_node(node, a.node_name, a.timeout, a.include_hidden_nodes)
        client = _client(node, full)
        res = _call(
            node, client.load_parameter_file(a.parameter_file, not a.no_use_wildcard), full, "set_parameters"
        )
    for p, r in zip(params, res.results, strict=True):
        _report(p.name, r)
    return 0  # ros2param load: each refused parameter on stderr, the command succeeded


VERBS = {"list": _list, "get": _get, "set": _set, "describe": _describe, "dump": _dump, "load": _load}


def main(argv: list[str]) -> int:
    return s.run_cli(NAME, build_parser(), argv, lambda a: VERBS[a.verb](a))
