"""Node parameters: ROS 2 parameter files, ``NODE.PARAM:=VALUE`` overrides, values typed as
ROS types them, and the check of a graph's parameters against what each node declares."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from mts_bringup.graph.files import line_of, read_yaml
from mts_bringup.graph.model import Graph, GraphError, NodeSpec


def parse_scalar(text: str) -> Any:
    """A command-line value as ROS would type it: true/false, int, float, list, else string.
    An unquoted number YAML 1.1 leaves as text (``1e-5``: its floats need a dot) is the float,
    as rcl's own parser of ``-p NAME:=VALUE`` (rcl_yaml_param_parser's get_value: strtol,
    then strtod, over the whole text) makes it a double; quoted, it stays text."""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    if value is None:
        return ""
    if isinstance(value, str) and text.strip()[:1] not in ("'", '"'):
        return number_text(value)
    return value


def number_text(text: str) -> float | str:
    """A number YAML 1.1 left as text (``6e-2``, ``1e308``: its floats need a dot) as the
    float float() reads; text float() cannot read stays text (for the caller to refuse)."""
    try:
        return float(text)
    except ValueError:
        return text


def declared_params(spec: NodeSpec) -> dict[str, Any]:
    """name -> Param: what the node ``spec`` runs declares (its module's ``PARAMS``); empty for
    a node that is not one of ours."""
    import importlib

    try:
        module = importlib.import_module(f"{spec.package}.{spec.executable}")
    except ImportError:
        return {}
    return {p.name: p for p in getattr(module, "PARAMS", [])}


def check_node_parameters(graph: Graph) -> None:
    """Check every node's parameters against what the node itself declares (its module's
    ``PARAMS``: type, range, choices, checks), so that a launch argument or ``-p`` value the
    node would refuse stops the launch before anything starts, ``--dry-run`` included (a
    ``controller:=bogus`` used to pass it). GraphError listing each refusal."""
    problems: list[str] = []
    for spec in graph.nodes:
        declared = declared_params(spec)  # none: not one of ours, it checks its own at start
        for name, value in spec.parameters.items():
            p = declared.get(name)
            if p is None:
                continue  # a ROS parameter (use_sim_time) or one the node declares itself
            reason = _param_type_reason(name, p.default, value) or p.validate(value)
            if reason is not None:
                problems.append(f"{spec.name}: {reason}")
    if problems:
        raise GraphError("parameters the nodes would refuse:\n  " + "\n  ".join(problems))


def _param_type_reason(name: str, default: Any, value: Any) -> str | None:
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, float):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    elif isinstance(default, str):
        ok = isinstance(value, str)
    else:
        return None
    return None if ok else f"{name} = {value!r} is not a {type(default).__name__}"


def read_params_file(path: Path) -> dict[str, dict[str, Any]]:
    """A ROS 2 parameter file -> node name -> parameters. Node keys may be ``name``,
    ``/ns/name``, ``ns/name`` or the wildcard ``/**``."""
    doc = read_yaml(path)
    if not isinstance(doc, dict):
        raise GraphError(f"{path}:1: a parameter file maps node names to {{ros__parameters: ...}}")
    out: dict[str, dict[str, Any]] = {}
    for key, body in doc.items():
        if (
            not isinstance(body, dict)
            or "ros__parameters" not in body
            or not isinstance(body["ros__parameters"], dict)
        ):
            raise GraphError(f"{line_of(path, str(key))}: {key!r} has no ros__parameters mapping")
        name = "**" if str(key).strip("/") in ("**", "*") else str(key).strip("/").split("/")[-1]
        out.setdefault(name, {}).update(body["ros__parameters"])
    return out


def parse_param_override(text: str) -> tuple[str, str, Any]:
    """``node.param:=value`` (or ``node.param=value``) -> (node, param, typed value)."""
    m = re.fullmatch(r"([A-Za-z_]\w*)\.([A-Za-z_][\w.]*)\s*:?=(.*)", text)
    if not m:
        raise GraphError(f"parameter override {text!r}: expected NODE.PARAM:=VALUE")
    return m.group(1), m.group(2), parse_scalar(m.group(3))
