"""The ros2cli and rosbag2 stand-ins exit as those tools' Jazzy sources do (docs/cli.md, "Exit
statuses"): one test per verb family, real `mts` processes, and `mts bag record` with
rosbag2's options recording exactly the topics it is given."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.graph import SAMPLE_BAGS, mts, probe_node, start_node, stop, wait_for

NS = "/exit_status"
CONTROLLER = f"{NS}/fuzzy_controller"


@pytest.fixture(scope="module")
def probe() -> Iterator[Any]:
    with probe_node("exit_status_probe", NS) as node:
        yield node


@pytest.fixture(scope="module")
def controller(probe: Any) -> Iterator[str]:
    """One node with parameters that refuse bad values: the fuzzy controller, alone."""
    proc = start_node("fuzzy_controller", {"controller": "pi"}, ns=NS)
    try:
        deadline = time.monotonic() + 30.0
        while True:
            r = mts("param", "get", CONTROLLER, "target_speed", "--timeout", "10")
            if r.returncode == 0:
                break
            assert time.monotonic() < deadline, (r.returncode, r.stdout, r.stderr)
        yield CONTROLLER
    finally:
        stop(proc)


def _signalled(
    probe: Any, argv: list[str], sig: int, ready: str | None = None
) -> subprocess.CompletedProcess[str]:
    """`mts ARGV` started, ``sig`` sent once its node is on the graph (its hidden tool node,
    or ``ready``), its exit awaited."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "mts_bringup.cli", *argv],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=os.environ.copy(),
    )  # fmt: skip
    name = ready or f"_mts_cli_{proc.pid}"
    try:
        import rclpy

        wait_for(lambda: name in probe.get_node_names(), 60.0,
                 spin=lambda: rclpy.spin_once(probe, timeout_sec=0.05), what=f"node {name}")  # fmt: skip
        time.sleep(0.5)  # its signal handler is installed with the node
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


@pytest.mark.graph
def test_topic_ctrl_c_is_2_sigterm_15_and_a_bad_value_or_type_1(probe: Any) -> None:
    """ros2cli/cli.py main: KeyboardInterrupt -> signal.SIGINT, ExternalShutdownException ->
    signal.SIGTERM; ros2topic pub returns 'Failed to populate field' and raises RuntimeError
    for an unknown type (both 1)."""
    echo = ["topic", "echo", f"{NS}/silent", "std_msgs/msg/String"]
    r = _signalled(probe, echo, signal.SIGINT)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    r = _signalled(probe, echo, signal.SIGTERM)
    assert r.returncode == 15 and "Traceback" not in r.stderr, r.stderr
    bad = mts("topic", "pub", f"{NS}/value", "std_msgs/msg/Float64", "{data: fast}", "-1")
    assert bad.returncode == 1 and "Failed to populate field" in bad.stderr, bad.stderr
    nope = mts("topic", "pub", f"{NS}/value", "std_msgs/msg/Nope", "{}", "-1")
    assert nope.returncode == 1 and "std_msgs/msg/Nope" in nope.stderr, nope.stderr
    field = mts("topic", "echo", f"{NS}/value", "std_msgs/msg/Float64", "--field", ".")
    assert field.returncode == 1 and "--field '.'" in field.stderr, field.stderr
    usage = mts("topic", "echo")  # argparse: the command line itself
    assert usage.returncode == 2 and "usage:" in usage.stderr


@pytest.mark.graph
def test_node_info_of_a_missing_node_is_1() -> None:
    r = mts("node", "info", f"{NS}/no_such_node", "--spin-time", "1")
    assert r.returncode == 1 and "no_such_node" in r.stderr and "Traceback" not in r.stderr, r.stderr


@pytest.mark.graph
def test_param_set_refused_is_0_with_the_reason_on_stderr_and_a_missing_node_1(controller: str) -> None:
    """ros2param set prints 'Setting parameter failed: reason' on stderr and returns None;
    load reports each refused parameter the same way; 'Node not found' is 1."""
    bad = mts("param", "set", controller, "target_speed", "5.0")
    assert bad.returncode == 0, bad.stderr
    assert bad.stderr.startswith("Setting parameter failed: ") and "target_speed" in bad.stderr
    assert not bad.stdout
    missing = mts("param", "set", f"{NS}/no_such_node", "target_speed", "0.05", "--timeout", "1")
    assert missing.returncode == 1 and "not found" in missing.stderr, missing.stderr
    nofile = mts("param", "load", controller, "/nonexistent/params.yaml")
    assert nofile.returncode == 1 and "/nonexistent/params.yaml: no such file" in nofile.stderr


@pytest.mark.graph
def test_service_call_with_a_bad_request_or_rate_is_1() -> None:
    """ros2service call: 'Failed to populate field' returned, RuntimeError for the rate and
    an unknown type: 1; argparse's own refusals 2."""
    bad = mts("service", "call", f"{NS}/enable", "std_srvs/srv/SetBool", "{data: 3}")
    assert bad.returncode == 1 and "Failed to populate field" in bad.stderr, bad.stderr
    rate = mts("service", "call", f"{NS}/enable", "std_srvs/srv/SetBool", "-r", "0")
    assert rate.returncode == 1 and "--rate 0.0: must be > 0 Hz" in rate.stderr, rate.stderr
    nope = mts("service", "call", f"{NS}/enable", "std_srvs/srv/Nope")
    assert nope.returncode == 1 and "std_srvs/srv/Nope" in nope.stderr, nope.stderr
    assert mts("service", "call").returncode == 2


@pytest.mark.graph
def test_lifecycle_of_a_node_not_on_the_graph_is_1() -> None:
    r = mts("lifecycle", "set", f"{NS}/no_such_node", "activate", "--spin-time", "1")
    assert r.returncode == 1 and "no_such_node" in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_interface_show_of_an_unknown_or_malformed_type_is_1() -> None:
    """ros2interface show returns the LookupError's or ValueError's text: 1."""
    r = mts("interface", "show", "std_msgs/msg/Nope")
    assert r.returncode == 1 and "std_msgs/msg/Nope" in r.stderr and "Traceback" not in r.stderr
    r = mts("interface", "show", "std_msgs/Nope")
    assert r.returncode == 1 and "Expected three parts" in r.stderr, r.stderr


def test_run_of_an_unknown_package_is_1() -> None:
    """ros2run: RuntimeError "Package '...' not found" and 'No executable found': 1."""
    r = mts("run", "no_such_package", "x")
    assert r.returncode == 1 and "no_such_package" in r.stderr, r.stderr


def test_bag_info_and_play_of_a_missing_path_are_2_convert_1(tmp_path: Path) -> None:
    """ros2bag's check_path_exists is an argparse type (2); convert checks nothing before
    bag_rewrite raises (1)."""
    for verb in ("info", "play"):
        r = mts("bag", verb, str(tmp_path / "nowhere"))
        assert r.returncode == 2, (verb, r.stderr)
        assert f"Bag path '{tmp_path / 'nowhere'}' does not exist!" in r.stderr, r.stderr
    opts = tmp_path / "out.yaml"
    opts.write_text(f"output_bags:\n- uri: {tmp_path / 'o'}\n  all_topics: true\n")
    r = mts("bag", "convert", "-i", str(tmp_path / "nowhere"), "-o", str(opts))
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    assert mts("bag", "info", str(SAMPLE_BAGS / "cdr_test")).returncode == 0


def test_bag_record_refusals_are_rosbag2s(tmp_path: Path) -> None:
    """Argparse's (2): a storage with no plugin, a compression format not registered. The
    record verb's own (validate_parsed_arguments, the writer: 1), nothing recorded."""
    cases: list[tuple[list[str], int, str]] = [
        (["-s", "sqlite3"], 2, "'sqlite3': no such storage plugin here; this recorder writes MCAP only"),
        (["--compression-mode", "file", "--compression-format", "lz4"], 2, "invalid choice: 'lz4'"),
        (["-o", str(tmp_path)], 1, f"Output folder '{tmp_path}' already exists."),
        (["--compression-format", "zstd"], 1, "Cannot specify compression format without a compression mode"),
        (["-b", "100"], 1, "--max-bag-size 100: must be 0 (no split) or at least 1024 bytes"),
        (["--max-cache-size", "-1"], 1, "--max-cache-size -1: must be 0 to 1073741824 bytes"),
        (["-e", "("], 1, "--regex '(': not a regular expression"),
        (["--node-name", "a-b"], 1, "--node-name 'a-b': Invalid node name"),
    ]  # fmt: skip
    for args, code, says in cases:
        r = mts("bag", "record", "-a", *args, cwd=tmp_path)
        assert r.returncode == code and says in r.stderr and "Traceback" not in r.stderr, (args, r.stderr)
    assert not list(tmp_path.iterdir()), "a refused record left a bag behind"


@pytest.mark.graph
def test_bag_record_storage_mcap_topics_a_b_records_exactly_a_and_b(probe: Any, tmp_path: Path) -> None:
    """`mts bag record -s mcap --topics A B -o DIR` against three published topics: A and B
    recorded, every message, C not; the node is rosbag2_recorder; Ctrl-C closes the bag and
    exits 0 (rosbag2's record catches KeyboardInterrupt)."""
    import rclpy
    from mts_core.bag.reader import open_bag, read_messages
    from rclpy.qos import QoSProfile
    from std_msgs.msg import String

    names = [f"{NS}/rec_a", f"{NS}/rec_b", f"{NS}/rec_c"]
    pubs = {n: probe.create_publisher(String, n, QoSProfile(depth=100)) for n in names}
    out = tmp_path / "bag"
    log = open(tmp_path / "record.log", "w")  # noqa: SIM115 - closed below
    rec = subprocess.Popen(
        [sys.executable, "-m", "mts_bringup.cli", "bag", "record", "-s", "mcap",
         "--topics", names[0], names[1], "-o", str(out), "--compression-mode", "file",
         "--compression-format", "zstd", "--max-cache-size", "0"],
        stdout=log, stderr=subprocess.STDOUT, text=True, env=os.environ.copy(),
    )  # fmt: skip
    try:
        spin = lambda: rclpy.spin_once(probe, timeout_sec=0.05)  # noqa: E731
        wait_for(lambda: all(pubs[n].get_subscription_count() > 0 for n in names[:2]), 60.0, spin=spin,
                 what="the recorder subscribing to A and B")  # fmt: skip
        assert "rosbag2_recorder" in probe.get_node_names()
        for i in range(20):
            for n in names:
                pubs[n].publish(String(data=f"{n} {i}"))
            time.sleep(0.01)
        time.sleep(1.5)  # two discovery periods: C would have been subscribed by now
        assert pubs[names[2]].get_subscription_count() == 0, "the recorder subscribed to C"
        rec.send_signal(signal.SIGINT)
        assert rec.wait(30) == 0, (tmp_path / "record.log").read_text()
    finally:
        if rec.poll() is None:
            rec.kill()
            rec.wait()
        log.close()
        for p in pubs.values():
            probe.destroy_publisher(p)
    info = open_bag(out).info()
    assert {t.name for t in info.topics} == set(names[:2]), info.topics
    assert info.compression == "zstd", info.compression  # --compression-mode file: zstd chunks
    got: dict[str, int] = {}
    for topic, _, _, _, _ in read_messages(out):
        got[topic] = got.get(topic, 0) + 1
    assert got == {names[0]: 20, names[1]: 20}, got
