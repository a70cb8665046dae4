"""bag_recorder and bag_player as real processes over DDS; the bag checked by independent readers
(rosbags AnyReader, mcap_ros2, and Node.js @mcap/core + @foxglove/rosmsg2-serialization)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from tests.graph import skip_without_sched_fifo, start_node, stop, thread_policy, wait_for

pytestmark = pytest.mark.graph
JS = Path(__file__).resolve().parents[1] / "js"
N = 40  # messages per topic


def _published_messages() -> list[tuple[str, Any]]:
    from builtin_interfaces.msg import Time
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Header, String

    from mts_interfaces.msg import SheetState

    out: list[tuple[str, Any]] = []
    for i in range(N):
        stamp = Time(sec=100 + i, nanosec=2_000_000 * i)
        out.append(("/rig/chatter", String(data=f"hello {i}")))
        out.append(
            (
                "/rig/rollers/joint_states",
                JointState(
                    header=Header(stamp=stamp, frame_id="rollers"),
                    name=["driving_roller", "driven_roller"],
                    position=[0.1 * i, 0.2 * i],
                    velocity=[6.0, 5.9 - 0.01 * i],
                    effort=[],
                ),
            )
        )
        out.append(
            (
                "/rig/sheet/state",
                SheetState(
                    header=Header(stamp=stamp),
                    position=0.001 * i,
                    velocity=0.06,
                    acceleration=-0.5 * i,
                    skew=1e-4,
                    sheet_present=i % 2 == 0,
                    quality=0.75,
                    extrapolated=True,
                    line_index=i - 1,
                    edges_accepted=2 * i,
                    edges_rejected=i // 3,
                ),
            )
        )
    return out


class _Pub:
    """A publisher node in the test process."""

    def __init__(self) -> None:
        import rclpy
        from mts_nodes.framework import SAMPLE_QOS
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String

        from mts_interfaces.msg import SheetState

        self.rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("bag_test_pub", context=self.ctx)
        self.pubs = {
            "/rig/chatter": self.node.create_publisher(String, "/rig/chatter", 10),
            "/rig/rollers/joint_states": self.node.create_publisher(
                JointState, "/rig/rollers/joint_states", SAMPLE_QOS
            ),
            "/rig/sheet/state": self.node.create_publisher(SheetState, "/rig/sheet/state", SAMPLE_QOS),
        }

    def matched(self) -> bool:
        return all(p.get_subscription_count() > 0 for p in self.pubs.values())

    def close(self) -> None:
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.ctx)


def _to_plain(msg: Any) -> Any:
    """An rclpy/rosbags/mcap_ros2 message -> nested dicts/lists of Python scalars."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {k: _to_plain(getattr(msg, k)) for k in msg.get_fields_and_field_types()}
    slots = getattr(type(msg), "__slots__", None) or getattr(type(msg), "__dataclass_fields__", None)
    if slots and not isinstance(msg, (str, bytes)):
        return {k: _to_plain(getattr(msg, k)) for k in slots if not k.startswith("_")}
    if hasattr(msg, "tolist"):
        return msg.tolist()
    if isinstance(msg, (list, tuple)):
        return [_to_plain(x) for x in msg]
    if isinstance(msg, float):
        return round(msg, 6)
    return msg


def _normalize(d: Any) -> Any:
    if isinstance(d, dict):
        return {k: _normalize(v) for k, v in d.items()}
    if isinstance(d, list):
        return [_normalize(x) for x in d]
    if isinstance(d, float):
        return round(d, 6)
    if isinstance(d, str) and d.lstrip("-").isdigit() and len(d) > 15:
        return int(d)
    return d


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[tuple[str, Any]]]:
    out = tmp_path_factory.mktemp("rec") / "bag"
    rec = start_node(
        "bag_recorder",
        {"output": str(out), "regex": "/rig/.*", "flush_interval": 0.2, "discovery_period": 0.1},
        log=out.parent / "rec.log",
    )
    pub = _Pub()
    try:
        wait_for(pub.matched, 20.0, what="recorder subscribed to the three topics")
        sent = _published_messages()
        for topic, msg in sent:
            pub.pubs[topic].publish(msg)
            time.sleep(0.001)
        time.sleep(0.5)
    finally:
        rc = stop(rec, signal.SIGINT)
        pub.close()
    assert rc == 0, (out.parent / "rec.log").read_text()
    return out, sent


def _expected(sent: list[tuple[str, Any]]) -> dict[str, list[Any]]:
    exp: dict[str, list[Any]] = {}
    for topic, msg in sent:
        exp.setdefault(topic, []).append(_normalize(_to_plain(msg)))
    return exp


def test_recorded_bag_decoded_by_rosbags_equals_what_was_published(recorded) -> None:  # type: ignore[no-untyped-def]
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    bag, sent = recorded
    got: dict[str, list[Any]] = {}
    # rosbags knows no mts_interfaces: it must learn SheetState from the schema stored in the bag
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        for c, _, raw in r.messages():
            got.setdefault(c.topic, []).append(_normalize(_to_plain(r.deserialize(raw, c.msgtype))))
    assert got == _expected(sent)


def test_recorded_bag_decoded_by_mcap_ros2_equals_what_was_published(recorded) -> None:  # type: ignore[no-untyped-def]
    from mts_core.bag.reader import decode_messages

    bag, sent = recorded
    got: dict[str, list[Any]] = {}
    for topic, _, log_t, pub_t, msg in decode_messages(bag):
        assert 0 < pub_t <= log_t < pub_t + 5_000_000_000  # receive after source stamp, same clock
        got.setdefault(topic, []).append(_normalize(_to_plain(msg)))
    assert got == _expected(sent)


def test_recorded_channels_carry_qos_and_type_hash(recorded) -> None:  # type: ignore[no-untyped-def]
    from mts_core.bag.reader import open_bag
    from mts_core.bag.schema import type_description_hash

    bag, _ = recorded
    topics = {t.name: t for t in open_bag(bag).info().topics}
    t = topics["/rig/sheet/state"]
    assert t.type == "mts_interfaces/msg/SheetState" and t.message_count == N
    assert t.offered_qos_profiles[0]["reliability"] == "reliable"
    assert t.type_description_hash == type_description_hash("mts_interfaces/msg/SheetState")


def _npm_ready() -> str | None:
    wanted = json.loads((JS / "package.json").read_text())["dependencies"]
    if all((JS / "node_modules" / name).is_dir() for name in wanted):
        return None
    if shutil.which("npm") is None:
        return "npm is not installed"
    r = subprocess.run(
        ["npm", "install", "--no-audit", "--no-fund", "--loglevel=error"],
        cwd=JS,
        capture_output=True,
        text=True,
        timeout=240,
    )
    return None if r.returncode == 0 else f"npm install failed (no registry?): {r.stderr.strip()[-300:]}"


@pytest.mark.parametrize("compression", ["none", "zstd", "lz4"])
def test_nodejs_mcap_core_reads_the_same_counts_and_values(
    recorded, compression: str, tmp_path: Path
) -> None:  # type: ignore[no-untyped-def]
    """The recorder's bag, and the same bag with zstd and lz4 chunks, read by Foxglove's own
    reader and decoders (what the Foxglove app uses on a dropped bag)."""
    reason = _npm_ready()
    if reason:
        pytest.skip(reason)
    from mts_core.bag.reader import read_messages
    from mts_core.bag.rewrite import OutputBag, rewrite

    bag, sent = recorded
    if compression != "none":
        out = tmp_path / "bag"
        rewrite(
            [bag],
            [
                OutputBag(
                    uri=str(out), all_topics=True, compression_mode="file", compression_format=compression
                )
            ],
        )
        bag = out
    from mcap.stream_reader import StreamReader

    with open(bag / "bag_0.mcap", "rb") as f:
        chunks = [r for r in StreamReader(f, emit_chunks=True).records if type(r).__name__ == "Chunk"]
    assert chunks and {c.compression or "none" for c in chunks} == {compression}  # type: ignore[attr-defined]
    r = subprocess.run(
        ["node", str(JS / "read_bag.js"), str(bag / "bag_0.mcap")], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["profile"] == "ros2"
    exp = _expected(sent)
    ours = {}
    for topic, _, log_t, _, _ in read_messages(bag):
        ours.setdefault(topic, []).append(log_t)
    for topic, msgs in exp.items():
        t = doc["topics"][topic]
        assert t["encoding"] == "ros2msg" and t["count"] == len(msgs) == N
        assert [int(m["log_time"]) for m in t["messages"]] == ours[topic]
        assert t["metadata"]["topic_type_hash"].startswith("RIHS01_")
    js_sheet = [_normalize(m["data"]) for m in doc["topics"]["/rig/sheet/state"]["messages"]]
    assert js_sheet == exp["/rig/sheet/state"]
    js_joint = [_normalize(m["data"]) for m in doc["topics"]["/rig/rollers/joint_states"]["messages"]]
    assert js_joint == exp["/rig/rollers/joint_states"]


def test_player_republishes_the_bag_with_clock(recorded, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    import rclpy
    from mts_nodes.framework import SAMPLE_QOS
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    from mts_interfaces.msg import SheetState

    bag, sent = recorded
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("bag_test_sub", context=ctx)
    got: dict[str, list[Any]] = {"chatter": [], "replay": [], "clock": []}
    node.create_subscription(String, "/rig/chatter", lambda m: got["chatter"].append(m.data), 100)
    node.create_subscription(SheetState, "/replay/sheet", lambda m: got["replay"].append(m), SAMPLE_QOS)
    node.create_subscription(
        Clock, "/clock", lambda m: got["clock"].append(m.clock.sec * 10**9 + m.clock.nanosec), 10
    )
    player = start_node(
        "bag_player",
        {
            "bag": str(bag),
            "rate": 2.0,
            "clock": True,
            "start_paused": True,
            "topics": ["/rig/chatter", "/rig/sheet/state"],
            "remap": ["/rig/sheet/state:=/replay/sheet"],
        },
        log=tmp_path / "play.log",
    )
    try:
        from rosbag2_interfaces.srv import Resume

        cli = node.create_client(Resume, "/rig/bag_player/resume")
        assert cli.wait_for_service(timeout_sec=20.0)

        def spin() -> None:
            _spin(node, ctx)

        wait_for(lambda: len(got["clock"]) > 0, 10.0, spin, "a /clock message while paused")
        fut = cli.call_async(Resume.Request())
        wait_for(fut.done, 10.0, spin, "resume answered")
        wait_for(
            lambda: len(got["chatter"]) == N and len(got["replay"]) == N, 20.0, spin, "all messages replayed"
        )
        assert player.wait(10.0) == 0, (tmp_path / "play.log").read_text()  # exits at the end of the bag
    finally:
        stop(player)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert got["chatter"] == [f"hello {i}" for i in range(N)]
    assert [round(m.acceleration, 6) for m in got["replay"]] == [round(-0.5 * i, 6) for i in range(N)]
    assert got["clock"] == sorted(got["clock"])


def _spin(node: Any, ctx: Any) -> None:
    from rclpy.executors import SingleThreadedExecutor

    ex = getattr(node, "_test_executor", None)
    if ex is None:
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        node._test_executor = ex
    ex.spin_once(timeout_sec=0.02)


def test_the_recorders_reading_thread_runs_at_its_real_time_priority(tmp_path: Path) -> None:
    """graph.yaml runs the recorder at SCHED_FIFO 20 in real time, so that ordinary processes
    cannot starve it into a full history. Its samples are taken by a poll thread, started
    before the executor's thread went real-time: it kept the normal scheduler, and the
    priority held only the thread that takes nothing. It runs at 20 now. The writer thread
    stays normal, as DDS's own threads do: at 20, compressing a backlog without a pause, it
    could starve the DDS threads that receive the samples it is there to keep."""
    from std_msgs.msg import String

    skip_without_sched_fifo(20)
    rec = start_node("bag_recorder", {"output": str(tmp_path / "bag"), "topics": ["/rig/prio"]},
                     log=tmp_path / "rec.log", env={"MTS_SCHED_FIFO": "20"})  # fmt: skip
    pub = _Pub()
    p = pub.node.create_publisher(String, "/rig/prio", 10)

    def threads() -> dict[str, tuple[int, int]]:
        """The recorder's own threads by their OS name (framework.name_os_thread): policy, priority."""
        task = Path(f"/proc/{rec.pid}/task")
        got = {
            (task / t / "comm").read_text().strip(): thread_policy(rec.pid, int(t)) for t in os.listdir(task)
        }
        return {k: v for k, v in got.items() if k in ("bag_writer", "readers-poll")}

    try:
        wait_for(lambda: p.get_subscription_count() > 0, 20.0, what="recorder subscribed")
        wait_for(lambda: thread_policy(rec.pid, rec.pid) == (os.SCHED_FIFO, 20), 10.0,
                 what="the executor's thread at SCHED_FIFO 20")  # fmt: skip
        wait_for(lambda: len(threads()) == 2, 10.0, what="the poll and writer threads named")
        assert threads() == {"bag_writer": (os.SCHED_OTHER, 0), "readers-poll": (os.SCHED_FIFO, 20)}
    finally:
        stop(rec)
        pub.close()


@pytest.mark.realtime  # loss bounded by a flush interval of wall time
def test_recorder_killed_with_sigkill_loses_at_most_the_flush_interval(tmp_path: Path) -> None:
    from mts_core.bag.reader import decode_messages
    from std_msgs.msg import String

    flush = 0.25
    out = tmp_path / "bag"
    rec = start_node(
        "bag_recorder",
        {"output": str(out), "topics": ["/rig/crash"], "flush_interval": flush, "discovery_period": 0.1},
        log=tmp_path / "rec.log",
    )
    pub = _Pub()
    p = pub.node.create_publisher(String, "/rig/crash", 100)
    sent: list[tuple[int, str]] = []
    try:
        wait_for(lambda: p.get_subscription_count() > 0, 20.0, what="recorder subscribed")
        time.sleep(0.3)
        end = time.monotonic() + 2.0
        i = 0
        while time.monotonic() < end:
            p.publish(String(data=f"crash {i}"))
            sent.append((time.time_ns(), f"crash {i}"))
            i += 1
            time.sleep(0.002)
        kill_ns = time.time_ns()
        os.kill(rec.pid, signal.SIGKILL)
        rec.wait(10.0)
    finally:
        stop(rec)
        pub.close()
    assert not (out / "metadata.yaml").exists()  # killed: no clean close
    r = subprocess.run(
        [sys.executable, "-m", "mts_bringup.cli", "bag", "recover", str(out)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    got = {m[4].data for m in decode_messages(tmp_path / "bag_recovered")}
    # every message older than the flush interval (plus 0.15 s for delivery and scheduling)
    old = [text for t, text in sent if t < kill_ns - int((flush + 0.15) * 1e9)]
    assert len(old) > 300
    missing = [text for text in old if text not in got]
    assert missing == []


def test_bag_play_keyboard_controls_in_a_terminal(tmp_path: Path) -> None:
    """`mts bag play` in a terminal, as ros2 bag play: SPACE pauses (nothing is published
    while paused), RIGHT and s play one message, UP/DOWN add and subtract 0.1 to the rate
    (rosbag2's keys and steps), SPACE resumes."""
    import os
    import pty
    import threading

    import rclpy
    from mts_core.bag.writer import BagWriter
    from rosbags.typesys import Stores, get_typestore
    from std_msgs.msg import String

    store = get_typestore(Stores.ROS2_JAZZY)
    bag = tmp_path / "kbd"
    with BagWriter(bag) as w:
        w.add_topic("/kbd/chatter", "std_msgs/msg/String")
        for i in range(400):  # 20 s at 20 Hz
            t = 1_000_000_000 + i * 50_000_000
            w.write(
                "/kbd/chatter",
                t,
                t,
                store.serialize_cdr(store.types["std_msgs/msg/String"](data=f"m{i}"), "std_msgs/msg/String"),
            )
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("kbd_probe", context=ctx)
    got: list[str] = []
    node.create_subscription(String, "/kbd/chatter", lambda m: got.append(m.data), 100)
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    master, slave = pty.openpty()
    proc = subprocess.Popen(
        [sys.executable, "-m", "mts_bringup.cli", "bag", "play", str(bag)],
        stdin=slave, stdout=slave, stderr=slave, env=os.environ.copy(), start_new_session=True,
    )  # fmt: skip
    os.close(slave)
    out = bytearray()

    def read_terminal() -> None:
        while True:
            try:
                chunk = os.read(master, 1024)
            except OSError:
                return
            if not chunk:
                return
            out.extend(chunk)

    reader = threading.Thread(target=read_terminal, daemon=True)
    reader.start()
    spin = lambda: executor.spin_once(timeout_sec=0.02)  # noqa: E731

    def said(text: str) -> bool:
        return text in out.decode("utf-8", "replace")

    def settle(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            spin()

    try:
        wait_for(lambda: said("Press SPACE") and len(got) >= 5, 30.0, spin, "playback and the controls' help")
        os.write(master, b" ")
        wait_for(lambda: said("Paused at"), 5.0, spin, f"pause on SPACE ({bytes(out)!r})")
        settle(0.3)  # what was on the wire arrives
        paused_at = len(got)
        settle(1.0)
        assert len(got) == paused_at, "nothing is published while paused"
        os.write(master, b"\x1b[C")  # RIGHT, rosbag2's play-next key
        wait_for(
            lambda: len(got) == paused_at + 1 and said("played the next message"),
            5.0,
            spin,
            "one message on RIGHT",
        )
        assert got[-1] == f"m{int(got[-2][1:]) + 1}"
        os.write(master, b"s")  # mts's older key still steps
        wait_for(lambda: len(got) == paused_at + 2, 5.0, spin, "one message on s")
        assert got[-1] == f"m{int(got[-2][1:]) + 1}"
        stepped = 2
        os.write(master, b"\x1b[A")
        wait_for(lambda: said("rate 1.100"), 5.0, spin, "UP: rate +0.1")
        os.write(master, b"\x1b[B")
        wait_for(lambda: said("rate 1.000"), 5.0, spin, "DOWN: rate back to 1.0")
        settle(0.5)
        assert len(got) == paused_at + stepped  # a rate change does not resume
        os.write(master, b" ")
        wait_for(lambda: said("Playing") and len(got) > paused_at + stepped + 4, 5.0, spin, "resume on SPACE")
        assert got == [f"m{int(got[0][1:]) + k}" for k in range(len(got))], "in order, none skipped"
    finally:
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(15.0)
        os.close(master)
        executor.remove_node(node)
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    assert rc == 0, bytes(out).decode("utf-8", "replace")[-2000:]


def test_bag_play_clock_without_a_value_is_40_hz_as_ros2_bag_play(tmp_path: Path) -> None:
    import argparse

    from mts_bringup.cli.bag import _play_arguments

    bag = tmp_path / "bag"
    bag.mkdir()
    p = argparse.ArgumentParser()
    _play_arguments(p)
    assert p.parse_args([str(bag), "--clock"]).clock == 40.0
    assert p.parse_args([str(bag), "--clock", "100"]).clock == 100.0
    assert p.parse_args([str(bag)]).clock == 0.0  # no /clock unless asked


def _string_bag(path: Path, topics: dict[str, int], period_ns: int = 50_000_000) -> None:
    """A bag of std_msgs/String on each topic, message i at 1 s + i * period, data 'm<i>'."""
    from mts_core.bag.writer import BagWriter
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    with BagWriter(path) as w:
        for topic in topics:
            w.add_topic(topic, "std_msgs/msg/String")
        for i in range(max(topics.values())):
            t = 1_000_000_000 + i * period_ns
            for topic, n in topics.items():
                if i < n:
                    raw = store.serialize_cdr(
                        store.types["std_msgs/msg/String"](data=f"m{i}"), "std_msgs/msg/String"
                    )
                    w.write(topic, t, t, raw)


class _Probe:
    """A node of its own context that collects String messages and calls services."""

    def __init__(self, topics: list[str]) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import String

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("play_probe", context=self.ctx)
        self.got: dict[str, list[str]] = {t: [] for t in topics}
        for t in topics:
            self.node.create_subscription(String, t, lambda m, t=t: self.got[t].append(m.data), 1000)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.clients: dict[str, Any] = {}

    def spin(self) -> None:
        self.executor.spin_once(timeout_sec=0.02)

    def settle(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.spin()

    def call(self, kind: Any, name: str, **fields: Any) -> Any:
        cli = self.clients.get(name)
        if cli is None:
            cli = self.clients[name] = self.node.create_client(kind, name)
            wait_for(lambda: cli.service_is_ready(), 20.0, self.spin, f"service {name}")
        fut = cli.call_async(kind.Request(**fields))
        wait_for(fut.done, 10.0, self.spin, f"{name} answered")
        return fut.result()

    def close(self) -> None:
        import rclpy

        self.executor.remove_node(self.node)
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


def test_bag_play_is_rosbag2_player_with_rosbag2_interfaces_services(tmp_path: Path) -> None:
    """`mts bag play -p` as `ros2 bag play -p`: the node is /rosbag2_player and serves
    rosbag2_interfaces' pause, resume, toggle_paused, is_paused, get_rate, set_rate,
    play_next, burst and seek with rosbag2's semantics; a burst to the end ends playback."""
    from builtin_interfaces.msg import Time
    from rosbag2_interfaces.srv import (
        Burst,
        GetRate,
        IsPaused,
        Pause,
        PlayNext,
        Seek,
        SetRate,
        TogglePaused,
    )

    n = 60
    bag = tmp_path / "svc"
    _string_bag(bag, {"/svc/chatter": n})
    probe = _Probe(["/svc/chatter"])
    got = probe.got["/svc/chatter"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "mts_bringup.cli", "bag", "play", str(bag), "-p", "--disable-keyboard-controls"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True,
    )  # fmt: skip
    s = "/rosbag2_player/"
    try:
        assert probe.call(IsPaused, s + "is_paused").paused is True
        probe.settle(0.5)
        assert got == [], "nothing is published while started paused"
        assert probe.call(PlayNext, s + "play_next").success is True
        wait_for(lambda: got == ["m0"], 5.0, probe.spin, "the first message on play_next")
        assert probe.call(Burst, s + "burst", num_messages=3).actually_burst == 3
        wait_for(lambda: len(got) == 4, 5.0, probe.spin, "three more on burst")
        assert got == ["m0", "m1", "m2", "m3"]
        assert probe.call(GetRate, s + "get_rate").rate == pytest.approx(1.0)
        assert probe.call(SetRate, s + "set_rate", rate=2.0).success is True
        assert probe.call(GetRate, s + "get_rate").rate == pytest.approx(2.0)
        assert probe.call(SetRate, s + "set_rate", rate=0.0).success is False  # rosbag2: rate > 0
        assert probe.call(GetRate, s + "get_rate").rate == pytest.approx(2.0)
        # seek to message 30's time: the next one played is m30
        assert probe.call(Seek, s + "seek", time=Time(sec=2, nanosec=500_000_000)).success is True
        assert probe.call(PlayNext, s + "play_next").success is True
        wait_for(lambda: got[-1:] == ["m30"], 5.0, probe.spin, "m30 after the seek")
        # toggled to playing: play_next and burst refuse (rosbag2: only while paused)
        probe.call(TogglePaused, s + "toggle_paused")
        assert probe.call(IsPaused, s + "is_paused").paused is False
        assert probe.call(PlayNext, s + "play_next").success is False
        assert probe.call(Burst, s + "burst", num_messages=2).actually_burst == 0
        wait_for(lambda: len(got) >= 8, 5.0, probe.spin, "playback at rate 2")
        probe.call(Pause, s + "pause")
        assert probe.call(IsPaused, s + "is_paused").paused is True
        probe.settle(0.3)
        at = len(got)
        probe.settle(0.5)
        assert len(got) == at, "paused: nothing more"
        last = int(got[-1][1:])
        rest = probe.call(Burst, s + "burst", num_messages=0).actually_burst  # 0: to the end
        assert rest == n - 1 - last, (rest, last)
        wait_for(lambda: got[-1:] == [f"m{n - 1}"], 5.0, probe.spin, "the bag's last message")
        assert got[4:] == [f"m{k}" for k in range(30, n)], "from the seek on: in order, none skipped"
        assert proc.wait(15.0) == 0, "the player exits at the end of the bag"
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            proc.wait(15.0)
        probe.close()


def test_bag_play_selects_topics_as_rosbag2_and_stops_at_the_playback_duration(tmp_path: Path) -> None:
    """--topics, -e (whole-name match), -x, --exclude-topics and --playback-duration as
    rosbag2's reader and player apply them; -d waits before playing."""
    bag = tmp_path / "sel"
    names = ["/a/one", "/a/two", "/a/skip", "/b/one", "/c/listed"]
    _string_bag(bag, {t: 40 for t in names})
    probe = _Probe(names)
    cmd = [
        sys.executable, "-m", "mts_bringup.cli", "bag", "play", str(bag), "--disable-keyboard-controls",
        "--topics", "/c/listed", "-e", "/a/.*", "-x", ".*skip", "--exclude-topics", "/a/two",
        "--playback-duration", "0.5", "-d", "1.5", "-r", "4",
    ]  # fmt: skip
    # -d 1.5: the player's new participant must have matched the probe before it publishes
    # (volatile topics: what goes out before the match is lost). With 0.2 s the test needed
    # its rerun in 3 of 6 clean-clone CI runs on 2 loaded cores; the rerun summary keeps no
    # failure text, so this is the likely cause, not a proven one
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    probe.settle(0.5)
    probe.close()
    assert proc.returncode == 0, proc.stdout + proc.stderr
    played = {t: v for t, v in probe.got.items() if v}
    assert set(played) == {"/a/one", "/c/listed"}, played  # /b/one: no match; excluded two, skip
    # 0.5 s of bag time from the start, at 50 ms: messages 0..10 (the one at exactly 0.5 s too)
    assert played["/a/one"] == [f"m{i}" for i in range(11)]


def test_select_topics_matches_rosbag2s_mcap_reader() -> None:
    from mts_nodes.bag_player import select_topics

    names = ["/rig/a", "/rig/ab", "/x/rig/a", "/clock"]
    assert select_topics(names) == names
    assert select_topics(names, regex="/rig/a") == ["/rig/a"]  # whole name, not searched
    assert select_topics(names, regex=".*rig/a.*") == ["/rig/a", "/rig/ab", "/x/rig/a"]
    assert select_topics(names, topics=["/clock"], regex="/rig/.*") == ["/rig/a", "/rig/ab", "/clock"]
    assert select_topics(names, exclude_regex=".*a") == ["/rig/ab", "/clock"]
    assert select_topics(names, exclude_topics=["/clock"], exclude_regex="/x/.*") == ["/rig/a", "/rig/ab"]
