"""Interface types by name: import the generated Python class of ``pkg/msg/T``,
``pkg/srv/T`` (or ``pkg/T``), list what the ament index knows, find the definition file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mts_nodes.framework.interfaces import KINDS, interface_class, split_interface_name


class InterfaceError(ValueError):
    """An interface name that does not name an installed interface of the expected kind."""


def split_name(identifier: str, default_kind: str) -> tuple[str, str, str]:
    """'pkg/msg/T' or 'pkg/T' -> (pkg, kind, T); InterfaceError naming the expected form."""
    try:
        return split_interface_name(identifier, default_kind)
    except ValueError as e:
        raise InterfaceError(str(e)) from None


def _import(identifier: str, default_kind: str) -> Any:
    pkg, kind, name = split_name(identifier, default_kind)
    try:
        return interface_class(f"{pkg}/{kind}/{name}")
    except (ImportError, AttributeError):
        raise InterfaceError(
            f"{pkg}/{kind}/{name} is not an installed interface (see `mts interface list`)"
        ) from None


def get_message(identifier: str) -> Any:
    """The generated class of a message type."""
    cls = _import(identifier, "msg")
    if not hasattr(cls, "SLOT_TYPES"):
        raise InterfaceError(f"{identifier!r} is not a message type")
    return cls


def get_service(identifier: str) -> Any:
    """The generated class of a service type (with .Request and .Response)."""
    cls = _import(identifier, "srv")
    if not (hasattr(cls, "Request") and hasattr(cls, "Response")):
        raise InterfaceError(f"{identifier!r} is not a service type")
    return cls


def get_interface(identifier: str) -> Any:
    """A message, service or action class by its full name."""
    return _import(identifier, "msg")


def interfaces(kind: str) -> dict[str, list[str]]:
    """package -> sorted names of its interfaces of ``kind`` ('msg', 'srv', 'action'), from the
    ament index's rosidl_interfaces resources (each lists files such as 'msg/String.idl')."""
    from ament_index_python.resources import get_resource, get_resources

    out: dict[str, list[str]] = {}
    for pkg in get_resources("rosidl_interfaces"):
        content, _ = get_resource("rosidl_interfaces", pkg)
        names = set()
        for line in content.splitlines():
            path = line.strip()
            if path.startswith(f"{kind}/") and path.endswith((".idl", ".msg", ".srv", ".action")):
                names.add(path.rsplit(".", 1)[0].split("/", 1)[1])
        if names:
            out[pkg] = sorted(names)
    return out


def all_type_names() -> list[str]:
    """Every installed interface as 'pkg/kind/Name', sorted."""
    return sorted(f"{pkg}/{kind}/{n}" for kind in KINDS for pkg, ns in interfaces(kind).items() for n in ns)


def interface_path(identifier: str) -> Path:
    """The definition file (.msg/.srv/.action) of an interface, in its package's share dir."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    pkg, kind, name = split_name(identifier, "msg")
    try:
        share = Path(get_package_share_directory(pkg))
    except PackageNotFoundError:
        raise InterfaceError(f"package {pkg!r} is not installed (see `mts interface list`)") from None
    path = share / kind / f"{name}.{kind}"
    if not path.is_file():
        raise InterfaceError(f"{pkg}/{kind}/{name}: no definition {path}")
    return path
