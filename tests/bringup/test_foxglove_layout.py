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

WS = Path(__file__).resolve().parents[2]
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
        elif kind == "Publish":
            paths.append(config["topicName"])
        elif kind in ("CallService", "Parameters"):
            pass  # services, checked below; the Parameters panel names nothing
        else:
            pytest.fail(f"{LAYOUT.name}: panel {panel_id} is of a kind this test does not check")
    return paths


def graph_services() -> dict[str, str]:
    """Absolute service name -> its type as docs/graph.md's services column names it."""
    ns = "/" + yaml.safe_load(GRAPH_YAML.read_text(encoding="utf-8"))["namespace"].strip("/")
    services: dict[str, str] = {}
    for line in GRAPH_DOC.read_text(encoding="utf-8").splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if not line.startswith("|") or len(cells) < 4:
            continue
        for m in re.finditer(r"([a-z_]+(?:/[a-z_{},]+)+)\s*\(([^)]*)\)", cells[3]):
            names, type_name = m.group(1), m.group(2)
            head, _, tail = names.partition("{")
            for name in tail.rstrip("}").split(",") if tail else [""]:
                services[f"{ns}/{head}{name}"] = type_name
    return services


def service_panels() -> dict[str, dict[str, Any]]:
    return {k: v for k, v in layout()["configById"].items() if k.startswith("CallService!")}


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


def test_layout_has_the_panels_that_act_on_the_rig() -> None:
    """Parameters, e-stop, enable, target speed, tare and a speed-command Publish panel, each
    on a service or topic of the graph with a request the service's type takes."""
    from mts_core.bag.schema import interface_file

    configs = layout()["configById"]
    assert "Parameters!mts_parameters" in configs
    services = graph_services()
    assert "/rig/stepper_driver/emergency_stop" in services  # the parser read graph.md
    named = {c["serviceName"]: c for c in service_panels().values()}
    assert set(named) == {
        "/rig/stepper_driver/emergency_stop",
        "/rig/stepper_driver/enable",
        "/rig/fuzzy_controller/set_target_speed",
        "/rig/load_cell_reader/tare",
    }
    for name, config in named.items():
        assert name in services, f"{LAYOUT.name} calls {name}, which docs/graph.md does not list"
        short = services[name]
        pkg = "mts_interfaces" if "/" not in short else short.split("/")[0]
        srv = interface_file(f"{pkg}/srv/{short.split('/')[-1]}", ".srv").read_text(encoding="utf-8")
        request_fields = {
            parts[1]
            for line in srv.split("---")[0].splitlines()
            if len(parts := line.split("#")[0].split()) >= 2
        }
        assert set(json.loads(config["requestPayload"])) <= request_fields, (name, request_fields)
    (publish,) = [c for k, c in configs.items() if k.startswith("Publish!")]
    assert publish["topicName"] == "/rig/feed/speed_command"
    assert publish["datatype"] == TOPIC_TYPES[publish["topicName"]]
    assert set(json.loads(publish["value"])) <= set(msg_fields(publish["datatype"]))


def test_layout_follows_the_namespace() -> None:
    """`mts layout --namespace /lab/rig2` moves every topic and service name of the layout;
    the shipped file is what it gives for graph.yaml's namespace."""
    from mts_bringup.cli.layout import graph_namespace, layout_for

    assert layout_for(graph_namespace()) == layout()
    moved = json.dumps(layout_for("/lab/rig2"))
    assert '"/rig/' not in moved
    assert (
        '"/lab/rig2/sheet/state.velocity"' in moved and '"/lab/rig2/stepper_driver/emergency_stop"' in moved
    )
    assert '"/diagnostics"' in moved  # absolute names stay
    with pytest.raises(ValueError, match="not a ROS namespace"):
        layout_for("/rig 2")


def test_mts_layout_writes_a_file_and_refuses_to_overwrite_it(tmp_path: Path) -> None:
    import os
    import subprocess
    import sys

    out = tmp_path / "rig2.json"

    def mts(*args: str) -> subprocess.CompletedProcess[str]:
        cmd = [sys.executable, "-m", "mts_bringup.cli", "layout", *args]
        return subprocess.run(cmd, capture_output=True, text=True, env=os.environ.copy(), timeout=60)

    assert mts("--namespace", "/rig2", "-o", str(out)).returncode == 0
    assert json.loads(out.read_text())["configById"]["CallService!mts_estop"]["serviceName"] == (
        "/rig2/stepper_driver/emergency_stop"
    )
    again = mts("--namespace", "/rig3", "-o", str(out))
    assert again.returncode == 2 and "exists" in again.stderr and "--overwrite" in again.stderr
    assert "/rig2/" in out.read_text()  # kept
    assert mts("--namespace", "/rig3", "-o", str(out), "--overwrite").returncode == 0
    assert "/rig3/" in out.read_text()
