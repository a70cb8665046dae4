"""``mts interface``: the message, service and action types installed (the ament index), as
``ros2 interface`` lists and shows them.

  mts interface list [-m] [-s] [-a]
  mts interface show TYPE [--all-comments | --no-comments]     (TYPE '-' reads it from stdin)
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from mts_bringup.rostools import session as s
from mts_bringup.rostools.interfaces import InterfaceError, interface_path, interfaces, split_name

NAME = "mts interface"
SEPARATORS = ("---",)


def build_parser() -> argparse.ArgumentParser:
    p, sub = s.family_parser(NAME, __doc__)
    v = sub.add_parser("list", help="every installed interface type")
    v.add_argument("-m", "--only-msgs", action="store_true", help="only message types")
    v.add_argument("-s", "--only-srvs", action="store_true", help="only service types")
    v.add_argument("-a", "--only-actions", action="store_true", help="only action types")
    v = sub.add_parser("show", help="the definition of a type, nested types expanded")
    g = v.add_mutually_exclusive_group()
    g.add_argument("--all-comments", action="store_true", help="comments of nested definitions too")
    g.add_argument("--no-comments", action="store_true", help="no comments and no blank lines")
    s.completer(v.add_argument("type", help="type (e.g. mts_interfaces/msg/SheetState); '-' reads stdin"),
                s.complete_types)  # fmt: skip
    return p


def _list(a: Any) -> int:
    sections = [
        ("Messages:", "msg", a.only_msgs),
        ("Services:", "srv", a.only_srvs),
        ("Actions:", "action", a.only_actions),
    ]
    some = a.only_msgs or a.only_srvs or a.only_actions
    for title, kind, chosen in sections:
        if some and not chosen:
            continue
        print(title)
        found = interfaces(kind)
        for pkg in sorted(found):
            for n in found[pkg]:
                print(f"    {pkg}/{kind}/{n}")
    return 0


def _split_comment(line: str) -> tuple[str, str | None]:
    """A definition line -> (the line without its comment, the comment or None). A '#'
    inside a quoted string default is not a comment."""
    quote = None
    for i, c in enumerate(line):
        if quote:
            if c == quote:
                quote = None
        elif c in "'\"":
            quote = c
        elif c == "#":
            return line[:i].rstrip(), line[i:]
    return line, None


def _nested(code: str, pkg: str) -> str | None:
    """The nested message type a field line refers to ('pkg/msg/T'), or None for a
    primitive field, a constant or a separator."""
    parts = code.split()
    if len(parts) < 2 or "=" in parts[1] or (len(parts) > 2 and parts[2].startswith("=")):
        return None
    base = parts[0].split("[")[0].split("<")[0]
    if "/" in base:
        p, n = base.split("/", 1)
        return f"{p}/msg/{n.split('/')[-1]}"
    if base[:1].isupper():
        return "std_msgs/msg/Header" if base == "Header" else f"{pkg}/msg/{base}"
    return None


def _show(identifier: str, comments: bool, nested_comments: bool, indent: int, out: list[str]) -> None:
    pkg, _, _ = split_name(identifier, "msg")
    for raw in interface_path(identifier).read_text().splitlines():
        line = raw.rstrip()
        code, comment = _split_comment(line)
        text = line
        if not comments:
            if not code.strip():
                continue
            text = code
        out.append("\t" * indent + text if text else "")
        nested = _nested(code.strip(), pkg) if code.strip() not in SEPARATORS else None
        if nested:
            _show(nested, nested_comments, nested_comments, indent + 1, out)


def _show_cmd(a: Any) -> int:
    name = sys.stdin.readline().strip() if a.type == "-" else a.type
    if not name:
        raise s.CliError("no type given (stdin was empty)")
    try:
        split_name(name, "msg")
        if len(name.split("/")) != 3:
            raise InterfaceError(f"Invalid name '{name}'. Expected three parts separated by '/'")
        out: list[str] = []
        _show(name, not a.no_comments, a.all_comments, 0, out)
    except InterfaceError as e:
        # ros2interface show returns the ValueError's or LookupError's text: exit 1
        raise s.CliError(str(e)) from None
    print("\n".join(out))
    return 0


def main(argv: list[str]) -> int:
    return s.run_cli(NAME, build_parser(), argv, lambda a: {"list": _list, "show": _show_cmd}[a.verb](a))
