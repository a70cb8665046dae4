"""The Foxglove layout for the rig (mts_bringup/config/foxglove_layout.json) is a well-formed
layout whose every topic is a topic of the graph (docs/graph.md) and whose every plotted
field exists in that topic's message."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest
import yaml

WS = Path(__file__).resolve().parents[1]
LAYOUT = WS / "mts_bringup" / "config" / "foxglove_layout.json"
GRAPH_DOC = WS / "docs" / "graph.md"
GRAPH_YAML = WS / "mts_bringup" / "config" / "graph.yaml"

# The message type of each topic the layout shows (the contract in docs/graph.md and
# mts_interfaces; graph.md names some of them in its table, checked below).
TOPIC_TYPES = {
    "/rig/sheet/state": "mts_interfaces/msg/SheetState",
    "/rig/rollers/surface_speeds": "mts_interfaces/msg/RollerSpeeds",
    "/rig/sheet/slip": "mts_interfaces/msg/Slip",
    "/rig/feed/speed_command": "mts_interfaces/msg/SpeedCommand",
    "/rig/controller/state": "mts_interfaces/msg/ControllerState",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}


def layout() -> dict[str, Any]:
    return json.loads(LAYOUT.read_text(encoding="utf-8"))


def graph_topics() -> dict[str, str]:
    """Absolute topic name -> the type graph.md names for it ('' when it names none)."""
    ns = "/" + yaml.safe_load(GRAPH_YAML.read_text(encoding="utf-8"))["namespace"].strip("/")
    topics: dict[str, str] = {}
    for line in GRAPH_DOC.read_text(encoding="utf-8").splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if not line.startswith("|") or len(cells) < 3 or set(cells[0]) <= {"-", " "}:
            continue
        for cell in cells[1:3]:  # the "in" and "out" columns
            for m in re.finditer(r"(/?[a-z_]+(?:/[a-z_]+)*)\s*(?:\(([^)]*)\))?", cell):
                name, paren = m.group(1), m.group(2) or ""
                if "/" not in name:
                    continue
                named = re.match(r"(?:[a-z_]+/)?[A-Z][A-Za-z0-9]*", paren)
                type_name = named.group(0) if named else ""
                full = name if name.startswith("/") else f"{ns}/{name}"
                topics[full] = type_name or topics.get(full, "")
    for absolute in re.findall(r"`(/[a-z_]+)`", GRAPH_DOC.read_text(encoding="utf-8")):
        topics.setdefault(absolute, "")
    return topics


def panel_ids(node: Any) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert set(node) >= {"first", "second", "direction"}, node
    assert node["direction"] in ("row", "column")
    assert 0 < node.get("splitPercentage", 50) < 100
    return panel_ids(node["first"]) + panel_ids(node["second"])


def referenced_paths() -> list[str]:
    """Every message path in the layout: plot series, raw-message and diagnostics topics."""
    paths: list[str] = []
    for panel_id, config in layout()["configById"].items():
        kind = panel_id.split("!")[0]
        if kind == "Plot":
            paths += [p["value"] for p in config["paths"]]
        elif kind == "RawMessages":
            paths.append(config["topicPath"])
        elif kind in ("DiagnosticSummary", "DiagnosticStatusPanel"):
            paths.append(config["topicToRender"])
        else:
            pytest.fail(f"{LAYOUT.name}: panel {panel_id} is of a kind this test does not check")
    return paths


def split_path(path: str) -> tuple[str, list[str]]:
    """'/rig/sheet/state.velocity' -> ('/rig/sheet/state', ['velocity'])."""
    topic, _, fields = path.partition(".")
    return topic, [f for f in fields.split(".") if f]


def msg_fields(type_name: str) -> dict[str, str]:
    """Field name -> field type of a message, from its installed .msg file."""
    from mts_core.bag.schema import interface_file

    fields: dict[str, str] = {}
    for line in interface_file(type_name, ".msg").read_text(encoding="utf-8").splitlines():
        parts = line.split("#", 1)[0].split()
        if len(parts) >= 2 and "=" not in parts[1] and not (len(parts) > 2 and parts[2].startswith("=")):
            fields[parts[1]] = parts[0]
    return fields


def test_layout_is_a_well_formed_foxglove_layout() -> None:
    doc = layout()
    assert set(doc) >= {"configById", "layout", "globalVariables", "userNodes", "playbackConfig"}
    placed = panel_ids(doc["layout"])
    assert sorted(placed) == sorted(doc["configById"]), "every panel placed once, and only configured panels"
    assert all(re.fullmatch(r"[A-Za-z0-9 ]+![A-Za-z0-9_]+", p) for p in placed)


def test_layout_shows_the_signals_of_the_rig() -> None:
    paths = referenced_paths()
    for wanted in (
        "/rig/sheet/state.velocity",
        "/rig/rollers/surface_speeds.driving",
        "/rig/sheet/slip.slip_percent",
        "/rig/feed/speed_command.speed",
        "/rig/controller/state",
        "/diagnostics",
    ):
        assert wanted in paths


def test_every_layout_topic_is_a_topic_of_the_graph() -> None:
    topics = graph_topics()
    assert "/rig/sheet/state" in topics and "/diagnostics" in topics  # the parser read graph.md
    for path in referenced_paths():
        topic, _ = split_path(path)
        assert topic in topics, f"{LAYOUT.name} shows {topic}, which docs/graph.md does not list"


def test_every_plotted_field_exists_in_its_message() -> None:
    topics = graph_topics()
    for path in referenced_paths():
        topic, fields = split_path(path)
        type_name = TOPIC_TYPES[topic]
        named = topics.get(topic, "")
        if named:  # where graph.md names the type, it is the one assumed here
            assert type_name.endswith("/" + named.split("/")[-1]), (topic, named, type_name)
        assert len(fields) <= 1, f"{path}: only top-level fields are checked here"
        known = msg_fields(type_name)
        for f in fields:
            assert f in known, f"{path}: {type_name} has no field {f!r} (fields: {', '.join(known)})"
