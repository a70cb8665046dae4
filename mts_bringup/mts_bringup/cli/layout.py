"""``mts layout``: the Foxglove layout of the rig, for the graph's namespace.

The shipped layout (``config/foxglove_layout.json``: plots of the sheet and roller speeds and
the slip, the controller's state, diagnostics, and the panels that act: Parameters, e-stop,
enable, set target speed, tare, a speed-command Publish panel) is written for the namespace
``/rig``. This writes it for another namespace (every topic and service name under ``/rig/``
moved under it), by default the one ``config/graph.yaml`` names, so a lab that runs its rig
as ``/rig2`` imports a layout that shows that rig.

  mts layout                          the layout for graph.yaml's namespace, on stdout
  mts layout --namespace /rig2 -o FILE [--overwrite]

Exit codes: 0 written, 2 bad namespace or an output that exists (without --overwrite).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path
from typing import Any

from mts_bringup.errors import UsageError, guarded
from mts_bringup.graph.files import config_dir, default_graph_file, read_yaml
from mts_bringup.graph.model import GraphError

LAYOUT_FILE = "foxglove_layout.json"
LAYOUT_NAMESPACE = "/rig"  # the namespace the shipped layout is written for
_NAMESPACE_RE = re.compile(r"^(/[A-Za-z][A-Za-z0-9_]*)+$")


def graph_namespace(graph_file: Path | None = None) -> str:
    """The namespace a graph file runs its nodes in, as an absolute name ('/rig')."""
    doc = read_yaml(graph_file or default_graph_file())
    return "/" + str((doc or {}).get("namespace", "rig")).strip("/")


def layout_for(namespace: str, layout: dict[str, Any] | None = None) -> dict[str, Any]:
    """The layout with every name under ``/rig/`` moved under ``namespace``; ValueError for a
    namespace that is not a ROS name."""
    ns = "/" + namespace.strip("/")
    if not _NAMESPACE_RE.match(ns):
        raise ValueError(
            f"namespace {namespace!r} is not a ROS namespace (/name[/name...], letters, digits, _)"
        )
    if layout is None:
        layout = json.loads((config_dir() / LAYOUT_FILE).read_text(encoding="utf-8"))

    def move(v: Any) -> Any:
        if isinstance(v, dict):
            return {k: move(x) for k, x in v.items()}
        if isinstance(v, list):
            return [move(x) for x in v]
        if isinstance(v, str) and v.startswith(LAYOUT_NAMESPACE + "/"):
            return ns + v[len(LAYOUT_NAMESPACE) :]
        return v

    return dict(move(layout))


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="mts layout", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--namespace", help="the rig's namespace (default: the one config/graph.yaml names)")
    p.add_argument("-o", "--output", help="file to write (default: stdout)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    return p


def main(argv: list[str]) -> int:
    a = build_parser().parse_args(argv)
    return guarded("layout", lambda: _layout(a), usage=(ValueError, GraphError))


def _layout(a: argparse.Namespace) -> int:
    namespace = a.namespace if a.namespace is not None else graph_namespace()
    text = json.dumps(layout_for(namespace), indent=2) + "\n"
    if a.output is None:
        sys.stdout.write(text)
        return 0
    out = Path(a.output)
    if out.exists() and not a.overwrite:
        raise UsageError(f"{out} exists; pass --overwrite to replace it")
    out.write_text(text, encoding="utf-8")
    print(f"wrote {out} (namespace {'/' + namespace.strip('/')})", file=sys.stderr)
    return 0
