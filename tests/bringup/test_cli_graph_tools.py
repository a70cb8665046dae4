"""The ros2cli verbs (`mts topic|node|param|service|lifecycle`) against one running
`mts launch sim` (real processes over DDS), their output in ros2cli's formats."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

from tests.graph import mts

pytestmark = pytest.mark.graph

SAMPLE_PERIOD = 0.002  # s, the simulated rig's sample period (config/graph.yaml)
HZ_LINE = re.compile(
    r"average rate: (\d+\.\d{3})\n\tmin: \d+\.\d{3}s max: \d+\.\d{3}s std dev: \d+\.\d{5}s window: (\d+)"
)


TYPES = {
    "/rig/rollers/surface_speeds": "mts_interfaces/msg/RollerSpeeds",
    "/rig/controller/state": "mts_interfaces/msg/ControllerState",
}


def echo_once(topic: str, field: str | None = None, timeout: float = 30.0) -> Any:
    """One message (or field) of a topic, through `mts topic echo --once`, parsed back; None
    when none arrived within ``timeout`` s. The type is given, so echo waits for the topic
    instead of failing while the graph starts."""
    args = ["topic", "echo", topic, TYPES[topic], "--once", "--timeout", str(timeout)]
    r = mts(*args, *(["--field", field] if field else []), timeout=timeout + 60)
    assert r.returncode == 0, r.stderr
    docs = [d for d in r.stdout.split("---\n") if d.strip()]
    assert len(docs) <= 1, r.stdout
    return yaml.safe_load(docs[0]) if docs else None


def until_output(call: Any, line: str, timeout: float = 30.0) -> subprocess.CompletedProcess[str]:
    """``call()`` again until its stdout has ``line`` (or ``timeout`` s passed): the last result."""
    end = time.monotonic() + timeout
    while True:
        r = call()
        if line in r.stdout.splitlines() or time.monotonic() > end:
            return r  # type: ignore[no-any-return]


def param(*args: str) -> subprocess.CompletedProcess[str]:
    """``mts param ...`` with ``--timeout 30``: a loaded machine (another worker's graphs) can
    hold up discovery of the busiest processes by more than the default 5 s. The lookup
    returns as soon as the node is seen, so a found node costs no more; what the test checks
    is the answer, not the lookup."""
    return mts("param", *args, "--timeout", "30")


def wait_value(topic: str, field: str, pred: Any, timeout: float = 20.0) -> Any:
    end = time.monotonic() + timeout
    while True:
        v = echo_once(topic, field, timeout=max(1.0, end - time.monotonic()))
        if (v is not None and pred(v)) or time.monotonic() > end:
            return v
        time.sleep(0.2)


@pytest.fixture(scope="module")
def sim(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """One simulated rig for the whole module; the tests run in file order on it."""
    log = tmp_path_factory.mktemp("sim") / "launch.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "mts_bringup.cli", "launch", "sim", "controller:=fuzzy4"],
            stdout=out, stderr=subprocess.STDOUT, env=os.environ.copy(), start_new_session=True,
        )  # fmt: skip
    try:
        moving = wait_value("/rig/rollers/surface_speeds", "driving", lambda v: v > 0.02, timeout=90)
        assert moving is not None and moving > 0.02, (
            f"the rig never started feeding: {log.read_text()[-2000:]}"
        )
        yield log
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def test_topic_echo_once_prints_one_yaml_message_with_the_fields_in_definition_order(sim: Path) -> None:
    from mts_interfaces.msg import SheetState

    r = mts("topic", "echo", "/rig/sheet/state", "--once")
    assert r.returncode == 0, r.stderr
    assert r.stdout.endswith("\n---\n") and r.stdout.count("---\n") == 1, r.stdout
    msg = yaml.safe_load(r.stdout.split("---\n")[0])
    assert list(msg) == list(SheetState.get_fields_and_field_types())
    assert set(msg["header"]) == {"stamp", "frame_id"} and msg["header"]["stamp"]["sec"] > 0
    # --csv: one line, every leaf field; --field on a primitive prints the bare value
    csv = mts("topic", "echo", "/rig/sheet/state", "--once", "--csv")
    assert csv.returncode == 0 and len(csv.stdout.strip().split(",")) == 13, csv.stdout
    assert re.fullmatch(r"-?\d+(\.\d+)?(e-?\d+)?\n---\n", mts("topic", "echo", "/rig/sheet/state", "--once",
                                                            "--field", "velocity").stdout)  # fmt: skip


@pytest.mark.realtime  # a rate against a probe's count: wall clock
def test_topic_hz_reports_the_rate_the_sheet_state_arrives_at_500_hz_nominal(sim: Path) -> None:
    """hz's figures against a probe in this process that counts the same topic's arrivals over
    the same interval (between two of hz's reports), within 10 %. When the graph delivers its
    samples (at least 90 % of the 2 ms sample instants in that interval reached the probe), hz
    must report 500 Hz within 10 %; on a machine loaded far beyond its cores the graph itself
    falls behind real time, and hz must then report what arrives."""
    import threading

    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    from mts_interfaces.msg import SheetState

    rclpy.init()
    node = rclpy.create_node("hz_probe")
    arrivals: list[tuple[float, int]] = []
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST)
    node.create_subscription(
        SheetState, "/rig/sheet/state",
        lambda m: arrivals.append((time.monotonic(), m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)), qos,
    )  # fmt: skip
    proc = subprocess.Popen(
        [sys.executable, "-m", "mts_bringup.cli", "topic", "hz", "/rig/sheet/state"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=os.environ.copy(),
    )  # fmt: skip
    reports: list[tuple[float, float, int]] = []  # (when read, rate, window)
    text: list[str] = []

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            text.append(line)
            found = HZ_LINE.search("".join(text[-2:]))
            if found and line.startswith("\tmin"):
                reports.append((time.monotonic(), float(found[1]), int(found[2])))

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        end = time.monotonic() + 40
        while time.monotonic() < end and len(reports) < 5:
            rclpy.spin_once(node, timeout_sec=0.01)
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=20)
        node.destroy_node()
        rclpy.shutdown()
    assert proc.returncode == 2 and "Traceback" not in err, err  # Ctrl-C: ros2cli's signal.SIGINT
    assert len(reports) >= 3, "".join(text)
    (t1, r1, n1), (t2, r2, n2) = reports[1], reports[-1]
    # hz's rate over the messages between its second and its last report (about 3 s), and the
    # probe's over that interval
    hz_rate = (n2 - n1) / (n2 / r2 - n1 / r1)
    seen = [a for a in arrivals if t1 <= a[0] < t2]
    probe_rate = len(seen) / (t2 - t1)
    stamps = sorted(a[1] for a in seen)
    # states are stamped at the 2 ms sample instants: the share of them that reached the probe,
    # and the simulated seconds the stamps advanced per second of the interval (a graph that
    # fell behind on a loaded host and caught up runs faster than real time for a while: its
    # topic then arrives faster than 500 Hz, and hz must say so)
    span = (stamps[-1] - stamps[0]) * 1e-9
    delivered = len(stamps) / (span / SAMPLE_PERIOD + 1)
    pace = span / (t2 - t1)
    print(f"mts topic hz /rig/sheet/state: average rate {r2} Hz (window {n2}); between its reports "
          f"{hz_rate:.1f} Hz, probe {probe_rate:.1f} Hz; {100 * delivered:.0f} % of the samples delivered, "
          f"{pace:.3f} s simulated a second")  # fmt: skip
    assert abs(hz_rate - probe_rate) <= 0.1 * probe_rate, (hz_rate, probe_rate)
    if delivered >= 0.9 and abs(pace - 1.0) <= 0.05:  # kept real time and delivered: its 500 Hz
        assert 450 <= hz_rate <= 550, f"hz reports {hz_rate} Hz of a 500 Hz topic"


def test_param_set_changes_the_target_speed_and_a_refused_value_prints_the_nodes_reason(sim: Path) -> None:
    r = param("set", "/rig/fuzzy_controller", "target_speed", "0.08")
    assert (r.returncode, r.stdout.strip()) == (0, "Set parameter successful"), r.stderr
    assert param("get", "/rig/fuzzy_controller", "target_speed").stdout.strip() == "Double value is: 0.08"
    target = wait_value("/rig/controller/state", "target_speed", lambda v: v == 0.08)
    assert target == 0.08
    speed = wait_value("/rig/rollers/surface_speeds", "driving", lambda v: v > 0.075)
    assert speed is not None and speed > 0.075, f"the rollers did not speed up towards 0.08 m/s: {speed}"
    bad = param("set", "/rig/fuzzy_controller", "controller", "fuzzy9")
    assert bad.returncode == 0  # ros2param set reports a refused value on stderr and exits 0
    assert bad.stderr.startswith("Setting parameter failed: ") and "fuzzy9" in bad.stderr, bad.stderr
    assert "fuzzy4" in bad.stderr  # the reason names what is allowed
    high = param("set", "/rig/fuzzy_controller", "target_speed", "5.0")
    assert high.returncode == 0 and "target_speed" in high.stderr, high.stderr
    assert param("get", "/rig/fuzzy_controller", "target_speed", "--hide-type").stdout.strip() == "0.08"


def test_param_dump_is_a_parameter_file_that_load_sets_back(sim: Path, tmp_path: Path) -> None:
    from rclpy.parameter import parameter_dict_from_yaml_file

    r = param("dump", "/rig/fuzzy_controller")
    assert r.returncode == 0, r.stderr
    path = tmp_path / "fc.yaml"
    path.write_text(r.stdout)
    params = parameter_dict_from_yaml_file(str(path), target_nodes=["/rig/fuzzy_controller"])
    assert (
        params["target_speed"].value.double_value == 0.08
        and params["controller"].value.string_value == "fuzzy4"
    )
    assert param("set", "/rig/fuzzy_controller", "target_speed", "0.07").returncode == 0
    text = yaml.safe_load(r.stdout)
    only = {"/rig/fuzzy_controller": {"ros__parameters": {"target_speed": 0.08, "ki": 10.0}}}
    assert text["/rig/fuzzy_controller"]["ros__parameters"]["ki"] == 10.0
    path.write_text(yaml.safe_dump(only))
    load = param("load", "/rig/fuzzy_controller", str(path))
    assert load.returncode == 0, load.stderr
    assert "Set parameter target_speed successful" in load.stdout
    assert param("get", "/rig/fuzzy_controller", "target_speed").stdout.strip() == "Double value is: 0.08"


def test_node_and_topic_listings_and_info(sim: Path) -> None:
    info = mts("node", "info", "/rig/stepper_driver")
    assert info.returncode == 0, info.stderr
    lines = info.stdout.splitlines()
    assert lines[0] == "/rig/stepper_driver" and lines[1] == "  Subscribers:"
    assert "    /rig/feed/speed_command: mts_interfaces/msg/SpeedCommand" in lines
    assert "    /rig/stepper_driver/enable: std_srvs/srv/SetBool" in lines
    for section in ("  Publishers:", "  Service Servers:", "  Service Clients:", "  Action Servers:"):
        assert section in lines
    # the e-stop has a node (and a thread) of its own, ahead of the driver's queue
    estop = mts("node", "info", "/rig/stepper_driver_estop").stdout.splitlines()
    assert "    /rig/stepper_driver/emergency_stop: std_srvs/srv/Trigger" in estop
    assert "    /rig/estop: std_msgs/msg/Bool" in estop
    # discovery is asynchronous: on a loaded machine (another worker's graphs) one call can
    # settle before the busiest nodes' endpoints are known; a later call sees them
    topics = until_output(
        lambda: mts("topic", "list", "-t"), "/rig/sheet/state [mts_interfaces/msg/SheetState]"
    )
    assert "/rig/sheet/state [mts_interfaces/msg/SheetState]" in topics.stdout.splitlines()
    tinfo = until_output(
        lambda: mts("topic", "info", "/rig/sheet/state"), "Publisher count: 1"
    ).stdout.splitlines()
    assert tinfo[0] == "Type: mts_interfaces/msg/SheetState" and tinfo[1] == "Publisher count: 1"
    assert mts("topic", "type", "/rig/feed/speed_command").stdout == "mts_interfaces/msg/SpeedCommand\n"
    missing = mts("node", "info", "/rig/no_such_node", "--spin-time", "1")
    assert missing.returncode == 1 and "'/rig/no_such_node' not found" in missing.stderr
    assert "Traceback" not in missing.stderr


def test_tab_completion_offers_the_graphs_topic_and_node_names(sim: Path, tmp_path: Path) -> None:
    out = tmp_path / "completions"

    def complete(line: str) -> list[str]:
        env = {**os.environ, "_ARGCOMPLETE": "1", "COMP_LINE": line, "COMP_POINT": str(len(line)),
               "_ARGCOMPLETE_STDOUT_FILENAME": str(out)}  # fmt: skip
        subprocess.run([sys.executable, "-m", "mts_bringup.cli"], env=env, timeout=60, capture_output=True)
        return out.read_text().replace("\v", " ").split()

    assert "/rig/sheet/state" in complete("mts topic echo /rig/sheet/s")
    assert "/rig/stepper_driver" in complete("mts lifecycle set /rig/st")


@pytest.mark.realtime  # a rate: wall clock
def test_topic_bw_reports_bandwidth_and_message_sizes(sim: Path) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "mts_bringup.cli", "topic", "bw", "/rig/sheet/state"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=os.environ.copy(),
    )  # fmt: skip
    lines: list[str] = []
    try:
        assert proc.stdout is not None
        end = time.monotonic() + 30
        while time.monotonic() < end and sum("Message size mean" in line for line in lines) < 2:
            lines.append(proc.stdout.readline())
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=20)
    # (Fast DDS may log transport warnings on stdout before it)
    assert "Subscribed to [/rig/sheet/state]\n" in lines and "Traceback" not in err, (lines, err)
    report = re.search(
        r"([\d.]+) (B|KB|MB)/s from (\d+) messages\n\tMessage size mean: ([\d.]+ (?:B|KB|MB)) "
        r"min: [\d.]+ (?:B|KB|MB) max: [\d.]+ (?:B|KB|MB)\n",
        "".join(lines[-2:]),
    )
    assert report is not None, lines
    # a SheetState is 76 bytes of CDR (its 4-byte encapsulation header included), shown in the
    # unit of the rate as ros2cli does
    assert report[4] == {"B": "76 B", "KB": "0.08 KB", "MB": "0.00 MB"}[report[2]], report[0]


def test_param_list_prints_the_names_indented_sorted(sim: Path) -> None:
    r = param("list", "/rig/stepper_driver")
    assert r.returncode == 0, r.stderr
    names = r.stdout.splitlines()
    assert names == sorted(names) and all(n.startswith("  ") for n in names)
    assert "  max_speed" in names and "  use_sim_time" in names
    typed = param("list", "/rig/stepper_driver", "--param-type", "--filter", "max_")
    assert typed.stdout.splitlines() == ["  max_speed (type: double)"], typed.stdout


def test_topic_pub_once_publishes_the_yaml_values(sim: Path) -> None:
    r = mts("topic", "pub", "/rig/cli_test/value", "std_msgs/msg/Float64", "{data: 2}", "-1", "-w", "0")
    assert r.returncode == 0, r.stderr
    assert (
        "publisher: beginning loop" in r.stdout
        and "publishing #1: std_msgs.msg.Float64(data=2.0)" in r.stdout
    )
    bad = mts("topic", "pub", "/rig/cli_test/value", "std_msgs/msg/Float64", "{data: fast}", "-1")
    assert bad.returncode == 1 and "field 'data' (double)" in bad.stderr, bad.stderr


def test_lifecycle_set_deactivate_stops_the_motor_and_activate_restarts_it(sim: Path) -> None:
    nodes = mts("lifecycle", "get", "/rig/stepper_driver")
    assert nodes.stdout.strip() == "active [3]", nodes.stderr
    transitions = mts("lifecycle", "list", "/rig/stepper_driver").stdout
    assert "- deactivate [4]\n\tStart: active\n\tGoal: deactivating\n" in transitions
    r = mts("lifecycle", "set", "/rig/stepper_driver", "deactivate")
    assert (r.returncode, r.stdout.strip()) == (0, "Transitioning successful"), r.stderr
    assert mts("lifecycle", "get", "/rig/stepper_driver").stdout.strip() == "inactive [2]"
    speed = wait_value("/rig/rollers/surface_speeds", "driving", lambda v: abs(v) < 1e-6)
    assert speed is not None and abs(speed) < 1e-6, f"the rollers still turn at {speed} m/s after deactivate"
    wrong = mts("lifecycle", "set", "/rig/stepper_driver", "deactivate")
    assert wrong.returncode == 1 and "available ones are:\n- cleanup [2]" in wrong.stderr, wrong.stderr
    again = mts("lifecycle", "set", "/rig/stepper_driver", "3")  # by id: activate
    assert again.returncode == 0, again.stderr
    moving = wait_value("/rig/rollers/surface_speeds", "driving", lambda v: v > 0.02)
    assert moving is not None and moving > 0.02, "the motor did not run again after activate"


def test_service_call_emergency_stop_latches_the_estop(sim: Path) -> None:
    r = mts("service", "call", "/rig/stepper_driver/emergency_stop", "std_srvs/srv/Trigger")
    assert r.returncode == 0, r.stderr
    assert "requester: making request: std_srvs.srv.Trigger_Request()\n\nresponse:\n" in r.stdout
    assert "std_srvs.srv.Trigger_Response(success=True, message='output disabled; latched" in r.stdout
    speed = wait_value("/rig/rollers/surface_speeds", "driving", lambda v: abs(v) < 1e-6)
    assert speed is not None and abs(speed) < 1e-6, f"the rollers still turn at {speed} m/s after the e-stop"
    time.sleep(1.0)  # the controller keeps commanding: the latch holds
    still = echo_once("/rig/rollers/surface_speeds", "driving")
    assert still is not None and abs(still) < 1e-6, still
    # a bad request is refused before anything is called
    bad = mts("service", "call", "/rig/stepper_driver/enable", "std_srvs/srv/SetBool", "{data: 3}")
    assert bad.returncode == 1 and "expected true or false" in bad.stderr, bad.stderr
