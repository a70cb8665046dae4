"""The DDS profile a graph's processes get (mts_bringup/config/fastdds.xml): a reliable
writer learns within a heartbeat of 0.1 s, not Fast DDS's 3 s, that its last sample arrived,
so a stopping node process (run_nodes waits for its acks) does not sit out the default
period. Real processes on a real DDS graph."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from mts_bringup.graph.files import config_dir
from mts_bringup.isolation import DDS_PROFILE_VARIABLES, dds_profile_env

PUBLISHER = textwrap.dedent("""
    import time
    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String
    rclpy.init()
    node = rclpy.create_node("ack_publisher")
    pub = node.create_publisher(String, "ack_probe", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    end = time.monotonic() + 20.0
    while pub.get_subscription_count() == 0 and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(0.5)
    pub.publish(String(data="last sample"))
    time.sleep(0.3)  # the reader has it long since; only its acknowledgement is outstanding
    t = time.monotonic()
    ok = pub.wait_for_all_acked(Duration(seconds=10))
    print(f"acked {ok} after {time.monotonic() - t:.3f} s", flush=True)
""")


def _ack_wait(tmp_path: Path, env: dict[str, str]) -> float:
    """s the publisher process waited for the acknowledgement of its last sample, with a
    reliable subscriber (this process) that received it."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    script = tmp_path / "publisher.py"
    script.write_text(PUBLISHER)
    got: list[object] = []
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node("ack_subscriber", context=ctx)
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        node.create_subscription(String, "ack_probe", got.append, qos)
        from rclpy.executors import SingleThreadedExecutor

        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True, env=env)
        try:
            while proc.poll() is None:
                ex.spin_once(timeout_sec=0.05)
            out = proc.stdout.read() if proc.stdout else ""
        finally:
            if proc.poll() is None:
                proc.kill()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    m = re.search(r"acked True after ([0-9.]+) s", out)
    assert m and got, (out, got)
    return float(m.group(1))


def test_the_profile_is_the_shipped_file_unless_the_user_names_one(tmp_path: Path) -> None:
    path = Path(dds_profile_env({})[DDS_PROFILE_VARIABLES[0]])
    assert path == config_dir() / "fastdds.xml" and path.is_file()
    ns = {"d": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    writer = ET.parse(path).getroot().find("d:profiles/d:data_writer", ns)
    assert writer is not None and writer.get("is_default_profile") == "true"
    period = writer.find("d:times/d:heartbeatPeriod", ns)
    assert period is not None
    sec, nsec = (int(period.findtext(f"d:{k}", namespaces=ns) or "0") for k in ("sec", "nanosec"))
    assert sec + nsec * 1e-9 == pytest.approx(0.1)
    for name in DDS_PROFILE_VARIABLES:  # the user's own profile is theirs: nothing is added
        assert dds_profile_env({name: str(tmp_path / "mine.xml")}) == {}


def test_a_runner_gives_its_processes_the_profile(monkeypatch: pytest.MonkeyPatch) -> None:
    """As a user's shell has it: no profile named (the tests' own environment names it)."""
    from mts_bringup.graph import load_graph
    from mts_bringup.runner.graph_runner import Runner

    for name in DDS_PROFILE_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    runner = Runner(load_graph("sim", {}), out=open(os.devnull, "w"))  # noqa: SIM115
    try:
        runner.choose_domain()
        assert runner._env[DDS_PROFILE_VARIABLES[0]] == str(config_dir() / "fastdds.xml")
    finally:
        runner.shutdown()


@pytest.mark.graph
def test_a_writer_learns_its_last_sample_arrived_within_the_profiles_heartbeat(tmp_path: Path) -> None:
    """With the profile (the tests' environment has it, as every graph's processes) the
    acknowledgement comes within about 0.1 s; with Fast DDS's defaults the same exchange waits
    for the 3 s heartbeat (2.7 s here): the file is read, and it is what shortens a stop."""
    env = dict(os.environ)
    assert env.get(DDS_PROFILE_VARIABLES[0]) == str(config_dir() / "fastdds.xml")
    with_profile = _ack_wait(tmp_path, env)
    for name in DDS_PROFILE_VARIABLES:
        env.pop(name, None)
    defaults = _ack_wait(tmp_path, env)
    assert with_profile < 1.0 < 2.0 < defaults, (with_profile, defaults)
