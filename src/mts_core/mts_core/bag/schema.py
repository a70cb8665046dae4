"""Message definitions and type hashes for bag schemas, from the installed interface files.

``ros2msg_definition("pkg/msg/Type")`` builds the complete message definition the way
rosbag2 (``LocalMessageDefinitionSource``) does: the type's own ``.msg`` text first, then
every dependency not yet written, depth first, each dependency set taken in sorted order,
each preceded by a line of 80 ``=`` and a line ``MSG: pkg/Type`` (the name as the field
referenced it). The files are found through the ament index: for every prefix in
``AMENT_PREFIX_PATH`` (and the interpreter's prefix, where the pip wheels put ROS), ``share/ament_index/resource_index/packages/<pkg>`` marks a package
whose interfaces are in ``share/<pkg>/msg/<Type>.msg``.

``type_description_hash("pkg/msg/Type")`` is the RIHS01 hash the rosidl generator wrote into
``share/<pkg>/msg/<Type>.json`` (the same string rmw reports in endpoint info).

One deliberate difference from rosbag2: ``wstring`` counts as a primitive here (rosbag2
would look for a message named ``wstring`` and fall back to IDL).
"""

from __future__ import annotations

import functools
import json
import os
import re
import sys
from pathlib import Path

SEPARATOR = "=" * 80

_TYPE_RE = re.compile(r"^([a-zA-Z][a-zA-Z0-9_]*)/((?:msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$")
_FIELD_TYPE_RE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_IDL_INCLUDE_RE = re.compile(r"(?:^|\n)#include\s+(?:\"|<)([a-zA-Z0-9_/]+)\.idl(?:\"|>)")
PRIMITIVES = frozenset(
    "bool byte char float32 float64 int8 uint8 int16 uint16 int32 uint32 int64 uint64 string wstring".split()
)


class DefinitionNotFoundError(LookupError):
    """No interface file for a type in any ament prefix."""


def split_type(type_name: str) -> tuple[str, str, str]:
    """'pkg/msg/Type' or 'pkg/Type' -> (pkg, 'msg', 'Type'); ValueError if not a type name."""
    m = _TYPE_RE.match(type_name)
    if m is None:
        raise ValueError(f"{type_name!r} is not a ROS type name (pkg/msg/Type or pkg/Type)")
    return m.group(1), (m.group(2) or "msg/").rstrip("/"), m.group(3)


def normalize_type(type_name: str) -> str:
    """'pkg/Type' -> 'pkg/msg/Type' (unchanged when already complete)."""
    pkg, ns, name = split_type(type_name)
    return f"{pkg}/{ns}/{name}"


def ament_prefixes() -> list[Path]:
    """AMENT_PREFIX_PATH, then the interpreter's prefix (the pip wheels install ROS there)."""
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for extra in (os.environ.get("VIRTUAL_ENV", ""), sys.prefix):
        if extra and Path(extra) not in prefixes:
            prefixes.append(Path(extra))
    return prefixes


@functools.lru_cache(maxsize=256)
def _share_dir(package: str, prefixes: tuple[Path, ...]) -> Path | None:
    for prefix in prefixes:
        marker = prefix / "share" / "ament_index" / "resource_index" / "packages" / package
        if marker.exists():
            return prefix / "share" / package
    return None


def interface_file(type_name: str, ext: str) -> Path:
    """The installed interface file for a type ('.msg', '.idl' or '.json')."""
    pkg, ns, name = split_type(type_name)
    share = _share_dir(pkg, tuple(ament_prefixes()))
    if share is None:
        raise DefinitionNotFoundError(
            f"package {pkg!r} of {type_name} is not in the ament index (AMENT_PREFIX_PATH)"
        )
    path = share / ns / f"{name}{ext}"
    if not path.is_file():
        raise DefinitionNotFoundError(f"{type_name}: {path} does not exist")
    return path


def _msg_dependencies(text: str, package: str) -> list[str]:
    deps: set[str] = set()
    for m in _FIELD_TYPE_RE.finditer(text):
        t = m.group(1)
        if t in PRIMITIVES:
            continue
        deps.add(t if "/" in t else f"{package}/{t}")
    return sorted(deps)


def _with_dependencies(text: str, package: str, ext: str, header: str, root: str) -> str:
    """``text`` followed by every type it depends on, as rosbag2 writes them (see above)."""
    seen: set[str] = set()

    def append(text: str, pkg: str, depth: int) -> str:
        if depth <= 0:
            raise RecursionError(f"reached the maximum depth resolving the definition of {root}")
        deps = _msg_dependencies(text, pkg) if ext == ".msg" else sorted(set(_IDL_INCLUDE_RE.findall(text)))
        out = text
        for dep in deps:
            if dep not in seen:
                seen.add(dep)
                dep_text = interface_file(dep, ext).read_text(encoding="utf-8")
                out += f"\n{SEPARATOR}\n{header}: {dep}\n" + append(dep_text, split_type(dep)[0], depth - 1)
        return out

    return append(text, package, 50)


def _full_text(root: str, ext: str, header: str) -> str:
    text = interface_file(root, ext).read_text(encoding="utf-8")
    return _with_dependencies(text, split_type(root)[0], ext, header, root)


@functools.lru_cache(maxsize=256)
def _ros2msg_cached(type_name: str, prefixes: tuple[Path, ...]) -> str:
    del prefixes  # part of the cache key only
    return _full_text(type_name, ".msg", "MSG")


def ros2msg_definition(type_name: str) -> str:
    """The complete ``ros2msg`` definition of a message type (raises DefinitionNotFoundError)."""
    split_type(type_name)
    return _ros2msg_cached(type_name, tuple(ament_prefixes()))


@functools.lru_cache(maxsize=64)
def _srv_cached(type_name: str, prefixes: tuple[Path, ...]) -> tuple[str, str]:
    del prefixes
    pkg, _, name = split_type(type_name)
    text = interface_file(f"{pkg}/srv/{name}", ".srv").read_text(encoding="utf-8")
    lines = text.split("\n")
    cut = next((i for i, line in enumerate(lines) if line.strip() == "---"), None)
    if cut is None:
        raise DefinitionNotFoundError(f"{type_name}: its .srv file has no '---' between request and response")
    request, response = "\n".join(lines[:cut]).rstrip("\n"), "\n".join(lines[cut + 1 :]).strip("\n")
    return (
        _with_dependencies(request + "\n" if request else "", pkg, ".msg", "MSG", type_name),
        _with_dependencies(response + "\n" if response else "", pkg, ".msg", "MSG", type_name),
    )


def ros2srv_definitions(type_name: str) -> tuple[str, str]:
    """The complete ``ros2msg`` definitions of a service's request and response
    (``pkg/srv/Type_Request``, ``pkg/srv/Type_Response``), each with its dependencies as
    :func:`ros2msg_definition` writes them; raises DefinitionNotFoundError."""
    split_type(type_name)
    return _srv_cached(type_name, tuple(ament_prefixes()))


def message_definition(type_name: str) -> tuple[str, str]:
    """(schema encoding, text) as rosbag2 stores it: ros2msg, else ros2idl, else ('', '')."""
    try:
        return "ros2msg", ros2msg_definition(type_name)
    except DefinitionNotFoundError:
        pass
    except ValueError:
        return "", ""
    try:
        pkg, ns, name = split_type(type_name)
        root = f"{pkg}/{ns}/{name}"
        return "ros2idl", f"{SEPARATOR}\nIDL: {root}\n" + _full_text(root, ".idl", "IDL")
    except (DefinitionNotFoundError, ValueError):
        return "", ""


@functools.lru_cache(maxsize=256)
def _hash_cached(type_name: str, prefixes: tuple[Path, ...]) -> str:
    del prefixes
    try:
        path = interface_file(type_name, ".json")
    except (DefinitionNotFoundError, ValueError):
        return ""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return ""
    want = normalize_type(type_name)
    for entry in doc.get("type_hashes", []):
        if entry.get("type_name") == want:
            return str(entry.get("hash_string", ""))
    return ""


def type_description_hash(type_name: str) -> str:
    """The RIHS01 type hash string of a type, or '' when its .json file is not installed."""
    return _hash_cached(type_name, tuple(ament_prefixes()))
