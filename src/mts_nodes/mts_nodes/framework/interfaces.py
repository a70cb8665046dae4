"""Interface types by name: ``pkg/msg/Name``, ``pkg/srv/Name``, ``pkg/action/Name`` (or
``pkg/Name``, the default kind, as ROS 1 style schema names come) to the generated Python
class. The recorder, the player, the Foxglove bridge and the command line all resolve a
type name here."""

from __future__ import annotations

import importlib
from typing import Any

KINDS = ("msg", "srv", "action")


def split_interface_name(type_name: str, default_kind: str = "msg") -> tuple[str, str, str]:
    """'pkg/kind/Name' or 'pkg/Name' -> (pkg, kind, Name); ValueError naming the expected form."""
    parts = type_name.strip().split("/")
    if len(parts) == 2:
        parts = [parts[0], default_kind, parts[1]]
    if len(parts) != 3 or not all(parts) or parts[1] not in KINDS:
        raise ValueError(
            f"{type_name!r} is not an interface name (expected 'package/{default_kind}/Name', "
            f"e.g. 'std_msgs/msg/String')"
        )
    return parts[0], parts[1], parts[2]


def interface_class(type_name: str, default_kind: str = "msg") -> Any:
    """The generated Python class of ``type_name``: ValueError for a name of the wrong form,
    ImportError or AttributeError when no such interface is installed."""
    pkg, kind, name = split_interface_name(type_name, default_kind)
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
