"""foxglove_bridge relays rig topics live; an independent client (Foxglove's npm packages)
subscribes, decodes the CDR with the advertised ros2msg schema and gets the published values.

The bridge runs as a real process; the test publishes real DDS messages; the client is
tests/js_ws/client.js on Node.js (@foxglove/ws-protocol + @foxglove/rosmsg2-serialization),
whose dependencies are installed into tests/js_ws/node_modules on the first run.
"""

from __future__ import annotations

import json
import shutil
import signal
import socket
import subprocess
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.graph import start_node, stop, wait_for

pytestmark = pytest.mark.graph

JS = Path(__file__).resolve().parents[1] / "js_ws"
JS_DEPS = ("@foxglove/ws-protocol", "@foxglove/rosmsg", "@foxglove/rosmsg2-serialization", "ws")
SHEET = "/rig/sheet/state"
JOINTS = "/rig/rollers/joint_states"
OUTSIDE = "/elsewhere/sheet/state"  # not under the bridge's namespace: never relayed
COUNT = 5  # messages the client must decode per topic
PUBLISH_PERIOD = 0.02  # s


def _npm_ready() -> bool:
    return all((JS / "node_modules" / dep / "package.json").is_file() for dep in JS_DEPS)


@pytest.fixture(scope="module")
def node_client() -> Path:
    """tests/js_ws with its npm dependencies installed (npm ci on the first run)."""
    if shutil.which("node") is None or shutil.which("npm") is None:
        pytest.skip("node/npm not on PATH: the independent Foxglove client cannot run")
    if not _npm_ready():
        r = subprocess.run(
            ["npm", "ci", "--no-audit", "--no-fund"], cwd=JS, capture_output=True, text=True, timeout=300
        )
        if r.returncode != 0:
            out = r.stdout + r.stderr
            if any(s in out for s in ("ENOTFOUND", "EAI_AGAIN", "ECONNREFUSED", "ETIMEDOUT", "ENETUNREACH")):
                pytest.skip(f"npm registry unreachable, cannot install {', '.join(JS_DEPS)}: {out[-300:]}")
            pytest.fail(f"npm ci in {JS} failed:\n{out[-2000:]}")
    assert _npm_ready()
    return JS / "client.js"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def port_open(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.2)
        return s.connect_ex(("127.0.0.1", port)) == 0


@dataclass
class Rig:
    """The test's own ROS node publishing project messages under /rig."""

    node: Any
    sheet_pub: Any
    joint_pub: Any
    outside_pub: Any
    k: int = 0
    sheets: dict[int, Any] = field(default_factory=dict)
    joints: dict[int, Any] = field(default_factory=dict)

    def publish(self) -> None:
        from sensor_msgs.msg import JointState

        from mts_interfaces.msg import SheetState

        k = self.k
        self.k += 1
        s = SheetState()
        s.header.stamp.sec = 1000 + k
        s.header.stamp.nanosec = 1000 * k + 7
        s.header.frame_id = "sheet"
        s.position = 1.0 / 3.0 + 1e-3 * k
        s.velocity = 0.06 + 1e-4 * k
        s.acceleration = -0.5 * k
        s.skew = 1.234e-3
        s.sheet_present = k % 2 == 0
        s.quality = 0.1 + 0.01 * k
        s.extrapolated = k % 3 == 0
        s.line_index = k - 1
        s.edges_accepted = 4_000_000_000 + k  # near the top of uint32
        s.edges_rejected = k
        j = JointState()
        j.header.stamp = s.header.stamp
        j.name = ["driving_roller", "driven_roller"]
        j.position = [0.1 * k, -0.1 * k]
        j.velocity = [6.0, 5.9 - 1e-3 * k]
        self.sheets[k], self.joints[k] = s, j
        self.sheet_pub.publish(s)
        self.joint_pub.publish(j)
        self.outside_pub.publish(s)

    def bridge_subscriptions(self, topic: str) -> int:
        # the bridge subscribes from its polled companion node (mts_nodes.framework.PolledReaders)
        return sum(
            i.node_name == "foxglove_bridge_readers" for i in self.node.get_subscriptions_info_by_topic(topic)
        )


@pytest.fixture(scope="module")
def rig() -> Iterator[Rig]:
    import rclpy
    from mts_nodes.framework import SAMPLE_QOS
    from sensor_msgs.msg import JointState

    from mts_interfaces.msg import SheetState

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("foxglove_test_rig", namespace="/rig", context=ctx)
    yield Rig(
        node,
        node.create_publisher(SheetState, "sheet/state", SAMPLE_QOS),
        node.create_publisher(JointState, "rollers/joint_states", SAMPLE_QOS),
        node.create_publisher(SheetState, OUTSIDE, SAMPLE_QOS),
    )
    node.destroy_node()
    rclpy.shutdown(context=ctx)


def start_bridge(tmp: Path, **params: Any) -> tuple[subprocess.Popen[bytes], int, Path]:
    port = free_port()
    log = tmp / f"foxglove_bridge_{port}.log"
    proc = start_node("foxglove_bridge", {"port": port, "discovery_period": 0.2, **params}, log=log)
    wait_for(lambda: port_open(port) or proc.poll() is not None, 20.0, what=f"the bridge to listen on {port}")
    assert proc.poll() is None, log.read_text()
    return proc, port, log


@pytest.fixture(scope="module")
def bridge(rig: Rig, tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[int, Path]]:
    proc, port, log = start_bridge(tmp_path_factory.mktemp("bridge"))
    yield port, log
    stop(proc)


@dataclass
class ClientRun:
    advertised: dict[str, dict[str, Any]]
    messages: dict[str, list[dict[str, Any]]]
    max_bridge_subscriptions: int
    wall_ns: tuple[int, int]


def run_client(client: Path, rig: Rig, port: int, topics: list[str]) -> ClientRun:
    """Run the Node.js client while publishing every PUBLISH_PERIOD until it exits."""
    t0 = time.time_ns()
    proc = subprocess.Popen(
        [
            "node",
            str(client),
            "--url",
            f"ws://127.0.0.1:{port}",
            "--topics",
            ",".join(topics),
            "--count",
            str(COUNT),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    most = 0
    end = time.monotonic() + 25.0
    while proc.poll() is None and time.monotonic() < end:
        rig.publish()
        most = max(most, rig.bridge_subscriptions(SHEET))
        time.sleep(PUBLISH_PERIOD)
    if proc.poll() is None:
        proc.kill()
    out, err = proc.communicate()
    assert proc.returncode == 0, f"client failed ({proc.returncode}): {err}\n{out[-2000:]}"
    advertised: dict[str, dict[str, Any]] = {}
    messages: dict[str, list[dict[str, Any]]] = {t: [] for t in topics}
    for line in out.splitlines():
        event = json.loads(line)
        if event["event"] == "advertise":
            advertised[event["channel"]["topic"]] = event["channel"]
        elif event["event"] == "message":
            messages[event["topic"]].append(event)
    return ClientRun(advertised, messages, most, (t0, time.time_ns()))


@pytest.fixture(scope="module")
def first_run(node_client: Path, rig: Rig, bridge: tuple[int, Path]) -> ClientRun:
    return run_client(node_client, rig, bridge[0], [SHEET, JOINTS])


def test_rig_topics_are_advertised_as_cdr_with_the_full_ros2msg_schema(first_run: ClientRun) -> None:
    from mts_core.bag.schema import ros2msg_definition

    for topic, type_name in (
        (SHEET, "mts_interfaces/msg/SheetState"),
        (JOINTS, "sensor_msgs/msg/JointState"),
    ):
        ch = first_run.advertised[topic]
        assert (ch["encoding"], ch["schemaEncoding"], ch["schemaName"]) == ("cdr", "ros2msg", type_name)
        assert ch["schema"] == ros2msg_definition(type_name)
        assert "MSG: std_msgs/Header" in ch["schema"]  # dependencies included, rosbag2 style
    assert "/diagnostics" in first_run.advertised  # absolute, always relayed
    assert OUTSIDE not in first_run.advertised  # outside the namespace


def test_client_decodes_sheet_state_equal_to_what_was_published(first_run: ClientRun, rig: Rig) -> None:
    got = first_run.messages[SHEET]
    assert len(got) == COUNT
    for event in got:
        m = event["message"]
        k = m["header"]["stamp"]["sec"] - 1000
        sent = rig.sheets[k]
        assert m["header"] == {"stamp": {"sec": 1000 + k, "nanosec": 1000 * k + 7}, "frame_id": "sheet"}
        # float64 exact (JSON round-trips doubles); float32 as the float32 the publisher sent
        for name in ("position", "velocity", "acceleration", "skew"):
            assert m[name] == getattr(sent, name), name
        assert m["quality"] == float(np.float32(sent.quality))
        for name in ("sheet_present", "extrapolated", "line_index", "edges_accepted", "edges_rejected"):
            assert m[name] == getattr(sent, name), name
    ks = [e["message"]["header"]["stamp"]["sec"] for e in got]
    assert ks == sorted(ks) and len(set(ks)) == COUNT  # in order, none twice


def test_client_decodes_joint_state_equal_to_what_was_published(first_run: ClientRun, rig: Rig) -> None:
    got = first_run.messages[JOINTS]
    assert len(got) == COUNT
    for event in got:
        m = event["message"]
        sent = rig.joints[m["header"]["stamp"]["sec"] - 1000]
        assert m["name"] == ["driving_roller", "driven_roller"]
        assert m["position"] == list(sent.position)
        assert m["velocity"] == list(sent.velocity)
        assert m["effort"] == []


def test_messages_carry_their_receive_time(first_run: ClientRun) -> None:
    t0, t1 = first_run.wall_ns
    for topic in (SHEET, JOINTS):
        times = [int(e["logTime"]) for e in first_run.messages[topic]]
        assert all(t0 <= t <= t1 for t in times), "log time is the bridge's receive time (wall clock, ns)"
        assert times == sorted(times)


def test_subscribes_to_ros_only_while_a_client_watches(
    node_client: Path, first_run: ClientRun, rig: Rig, bridge: tuple[int, Path]
) -> None:
    assert first_run.max_bridge_subscriptions == 1
    # the client has disconnected: the bridge drops its subscription (an idle bridge costs nothing)
    wait_for(lambda: rig.bridge_subscriptions(SHEET) == 0, 5.0, what="the bridge to unsubscribe")
    assert rig.bridge_subscriptions(JOINTS) == 0
    # and a new client is served as the first was
    again = run_client(node_client, rig, bridge[0], [SHEET])
    assert len(again.messages[SHEET]) == COUNT
    assert again.max_bridge_subscriptions == 1


def test_bad_topics_regex_is_refused_at_runtime_and_the_old_value_kept(
    rig: Rig, bridge: tuple[int, Path]
) -> None:
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters
    from rclpy.executors import SingleThreadedExecutor

    node = rig.node
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    setter = node.create_client(SetParameters, "/rig/foxglove_bridge/set_parameters")
    getter = node.create_client(GetParameters, "/rig/foxglove_bridge/get_parameters")
    try:
        assert setter.wait_for_service(timeout_sec=10.0) and getter.wait_for_service(timeout_sec=10.0)
        bad = Parameter(
            name="topics", value=ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="([")
        )
        future = setter.call_async(SetParameters.Request(parameters=[bad]))
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        result = future.result().results[0]
        assert not result.successful
        assert "topics" in result.reason and "regular expression" in result.reason
        future = getter.call_async(GetParameters.Request(names=["topics"]))
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        assert future.result().values[0].string_value == ".*"
    finally:
        executor.remove_node(node)
        executor.shutdown()
        node.destroy_client(setter)
        node.destroy_client(getter)


def test_bad_topics_regex_stops_start_up_naming_it(tmp_path: Path) -> None:
    log = tmp_path / "bad.log"
    proc = start_node("foxglove_bridge", {"port": 0, "topics": "(["}, log=log)
    assert proc.wait(20.0) == 2
    text = log.read_text()
    assert "topics" in text and "not a valid regular expression" in text


def test_sigint_stops_the_server_cleanly(rig: Rig, tmp_path: Path) -> None:
    proc, port, log = start_bridge(tmp_path)
    assert stop(proc, signal.SIGINT) == 0, log.read_text()
    assert not port_open(port)
    assert "Foxglove WebSocket server stopped" in log.read_text()


def test_reports_its_url_and_channels_on_diagnostics(rig: Rig, bridge: tuple[int, Path]) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor

    port, log = bridge
    seen: list[dict[str, str]] = []

    def on_diagnostics(msg: DiagnosticArray) -> None:
        seen.extend(
            {kv.key: kv.value for kv in s.values} for s in msg.status if s.name == "/rig/foxglove_bridge"
        )

    node = rig.node
    sub = node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 10)
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        wait_for(
            lambda: bool(seen),
            5.0,
            spin=lambda: executor.spin_once(timeout_sec=0.05),
            what=f"bridge diagnostics ({log})",
        )
    finally:
        executor.remove_node(node)
        executor.shutdown()
        node.destroy_subscription(sub)
    assert seen[-1]["url"] == f"ws://127.0.0.1:{port}"
    assert int(seen[-1]["channels"]) >= 3  # /diagnostics, sheet/state, rollers/joint_states


def run_params(port: int, *args: str) -> list[dict[str, Any]]:
    """tests/js_ws/params.js against the bridge: its JSON events."""
    r = subprocess.run(
        ["node", str(JS / "params.js"), "--url", f"ws://127.0.0.1:{port}", *args],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert r.returncode == 0, f"params.js failed ({r.returncode}): {r.stderr}\n{r.stdout[-2000:]}"
    return [json.loads(line) for line in r.stdout.splitlines()]


def _values(events: list[dict[str, Any]], request: str) -> dict[str, Any]:
    (reply,) = [e for e in events if e["event"] == "parameterValues" and e["id"] == request]
    return {p["name"]: p["value"] for p in reply["parameters"]}


# alone, after the parallel pass: the bridge lists a node's parameters through parameter
# clients it makes as nodes appear, each within a 3 s deadline; beside the heaviest tests of
# the parallel pass (two demos and a launch at once) that took over 90 s to come through
@pytest.mark.realtime
def test_parameters_panel_reads_and_sets_node_parameters_and_shows_a_refusal(
    node_client: Path, tmp_path: Path
) -> None:
    """What the Foxglove app's Parameters panel does, through the bridge: read every parameter
    of the rig's nodes, set one, and see a refused value's reason."""
    name = "/rig/fuzzy_controller.target_speed"
    fc = start_node("fuzzy_controller", {"target_speed": 0.06}, log=tmp_path / "fc.log")
    proc, port, log = start_bridge(tmp_path)
    try:
        found: dict[str, Any] = {}

        def discovered() -> bool:
            found.update(_values(run_params(port, "--get", ""), "get"))
            return name in found

        # (on a loaded machine the controller's start-up and the bridge's discovery of its
        # parameter services take a while; the bridge leaves out a node that does not answer)
        wait_for(discovered, 90.0, what="the bridge to list the controller's parameters")
        events = run_params(port, "--get", name)
        assert "parameters" in events[0]["capabilities"]
        assert _values(events, "get") == {name: 0.06}
        assert found["/rig/fuzzy_controller.controller"] == "fuzzy4"
        assert not any(n.startswith("/rig/foxglove_bridge") for n in found)  # its own are not offered
        ok = run_params(port, "--set", f"{name}=0.08")
        assert _values(ok, "set") == {name: 0.08}
        assert not [e for e in ok if e["event"] == "status"]
        assert _values(run_params(port, "--get", name), "get") == {name: 0.08}
        bad = run_params(port, "--set", f"{name}=5")
        assert _values(bad, "set") == {name: 0.08}  # refused: the node keeps its value
        (status,) = [e for e in bad if e["event"] == "status"]
        assert status["level"] == 2 and status["message"].startswith(f"parameter not set: {name}: ")
        assert "out of range" in status["message"] or "5" in status["message"], status
    finally:
        stop(proc)
        stop(fc)
    assert "Traceback" not in log.read_text()


def run_act(port: int, *args: str, timeout: float = 60.0) -> list[dict[str, Any]]:
    """tests/js_ws/act.js against the bridge: its JSON events."""
    r = subprocess.run(
        ["node", str(JS / "act.js"), "--url", f"ws://127.0.0.1:{port}", *args],
        capture_output=True, text=True, timeout=timeout,
    )  # fmt: skip
    assert r.returncode == 0, f"act.js failed ({r.returncode}): {r.stderr}\n{r.stdout[-2000:]}"
    return [json.loads(line) for line in r.stdout.splitlines()]


class Spin:
    """Spins the test's node on a thread while a client acts; collects messages per topic."""

    def __init__(self, node: Any) -> None:
        from rclpy.executors import SingleThreadedExecutor

        self.node = node
        self.got: dict[str, list[Any]] = {}
        self._subs: list[Any] = []
        self._executor = SingleThreadedExecutor(context=node.context)
        self._executor.add_node(node)
        self._run = True
        import threading

        self._thread = threading.Thread(target=self._spin, daemon=True)

    def listen(self, msg_type: Any, topic: str, qos: Any) -> None:
        self.got[topic] = []
        self._subs.append(self.node.create_subscription(msg_type, topic, self.got[topic].append, qos))

    def _spin(self) -> None:
        while self._run:
            self._executor.spin_once(timeout_sec=0.05)

    def __enter__(self) -> Spin:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._run = False
        self._thread.join(5.0)
        self._executor.remove_node(self.node)
        self._executor.shutdown()
        for s in self._subs:
            self.node.destroy_subscription(s)


def test_service_call_and_publish_panels_act_on_the_rig(node_client: Path, rig: Rig, tmp_path: Path) -> None:
    """What the Foxglove app's Service Call and Publish panels do, through the bridge: latch
    the stepper driver's e-stop, clear it, then drive the motor with speed commands from the
    client; when the client stops publishing the driver's watchdog stops the motor. A channel
    outside the namespace is refused with a reason, and a call the node does not answer in
    time fails with one."""
    from mts_core.bag.schema import ros2msg_definition
    from mts_nodes.framework import SAMPLE_QOS

    from mts_interfaces.msg import SpeedCommand, StepperOutput

    driver = start_node("stepper_driver", {"autostart": True}, log=tmp_path / "driver.log")
    cells = start_node(
        "load_cell_reader", {"autostart": True}, log=tmp_path / "cells.log"
    )  # no plant: no samples
    proc, port, log = start_bridge(tmp_path, service_timeout=1.0)
    schema = tmp_path / "SpeedCommand.msg"
    schema.write_text(ros2msg_definition("mts_interfaces/msg/SpeedCommand"))
    command = {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}, "speed": 0.05}  # 0 stamp: now
    try:
        with Spin(rig.node) as spin:
            spin.listen(SpeedCommand, "/rig/feed/speed_command", SAMPLE_QOS)
            spin.listen(StepperOutput, "/rig/sim/stepper", SAMPLE_QOS)
            events = run_act(
                port,
                "--advertise", "/elsewhere/cmd=mts_interfaces/msg/SpeedCommand",
                "--call", "/rig/stepper_driver/emergency_stop={}",
                "--call", '/rig/stepper_driver/enable={"data": true}',
                "--call", "/rig/load_cell_reader/tare={}",
                "--publish", f"/rig/feed/speed_command={json.dumps(command)}",
                "--type", "mts_interfaces/msg/SpeedCommand", "--schema-file", str(schema), "--count", "25",
            )  # fmt: skip
            outputs = spin.got["/rig/sim/stepper"]
            wait_for(
                lambda: len(spin.got["/rig/feed/speed_command"]) >= 25,
                10.0,
                what=f"the client's 25 commands (got {len(spin.got['/rig/feed/speed_command'])}; {events})",
            )
            wait_for(
                lambda: bool(outputs) and not outputs[-1].enabled, 5.0, what="the watchdog to stop the motor"
            )
    finally:
        stop(proc)
        stop(driver)
        stop(cells)
    info = events[0]
    assert {"services", "clientPublish", "parameters"} <= set(info["capabilities"]) and info[
        "supportedEncodings"
    ] == ["cdr"]
    assert "time" not in info["capabilities"]  # wall clock: the app's own
    by_service = {e["service"]: e for e in events if e["event"] in ("response", "failure")}
    estop = by_service["/rig/stepper_driver/emergency_stop"]
    assert (
        estop["event"] == "response" and estop["type"] == "std_srvs/srv/Trigger" and estop["data"]["success"]
    )
    enable = by_service["/rig/stepper_driver/enable"]
    assert enable["event"] == "response" and enable["data"]["success"], enable
    tare = by_service["/rig/load_cell_reader/tare"]
    assert tare["event"] == "failure" and "no answer within 1 s" in tare["message"], tare
    (refused,) = [e for e in events if e["event"] == "status"]
    assert (
        refused["level"] == 2
        and "/elsewhere/cmd" in refused["message"]
        and "only topics under /rig/" in refused["message"]
    )
    sent = spin.got["/rig/feed/speed_command"]
    assert [m.speed for m in sent] == [0.05] * 25 and all(m.header.stamp.sec == 0 for m in sent)
    running = [o for o in outputs if o.enabled and o.step_rate > 0]
    assert running, "the motor ran on the client's commands"
    assert max(o.step_rate for o in running) <= 0.05 / (2 * np.pi * 0.010) * 200 * 16 * 1.001
    assert not outputs[-1].enabled  # the commander went silent: the driver stopped the motor
    assert "Traceback" not in log.read_text()


def test_time_capability_follows_the_simulated_clock(node_client: Path, rig: Rig, tmp_path: Path) -> None:
    """With use_sim_time the bridge advertises the Time capability and broadcasts /clock's time,
    so the app's timeline follows a lockstep run."""
    import threading

    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock

    clock_pub = rig.node.create_publisher(Clock, "/clock", 10)
    proc, port, log = start_bridge(tmp_path, use_sim_time=True, time_period=0.01)
    stop_clock = threading.Event()

    def tick() -> None:
        t = 5_000_000_000
        while not stop_clock.is_set():
            t += 10_000_000
            clock_pub.publish(Clock(clock=Time(sec=t // 1_000_000_000, nanosec=t % 1_000_000_000)))
            time.sleep(0.01)

    ticker = threading.Thread(target=tick, daemon=True)
    ticker.start()
    try:
        events = run_act(port, "--time", "5")
    finally:
        stop_clock.set()
        ticker.join(2.0)
        stop(proc)
        rig.node.destroy_publisher(clock_pub)
    assert "time" in events[0]["capabilities"]
    stamps = [int(e["timestamp"]) for e in events if e["event"] == "time"]
    assert len(stamps) == 5 and stamps == sorted(stamps)
    assert all(
        5_000_000_000 < s < 5_000_000_000 + 600 * 10_000_000 for s in stamps
    )  # simulated, not wall, time
    assert "Traceback" not in log.read_text()
