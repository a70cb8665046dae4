"""encoder_reader as a real process: sim backend answers each sample, counter_sysfs polls."""

from __future__ import annotations

import math
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from builtin_interfaces.msg import Time  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from mts_nodes.framework import SAMPLE_QOS  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from mts_interfaces.msg import EncoderCounts, RollerSpeeds  # noqa: E402
from tests.graph import probe_node, start_node, stop, wait_for  # noqa: E402

pytestmark = pytest.mark.graph
CPR, R = 10_000, 0.010


@pytest.fixture(scope="module")
def probe():
    with probe_node("encoder_probe") as node:
        yield node


class Listen:
    def __init__(self, node) -> None:
        self.node = node
        self.joints: list[JointState] = []
        self.speeds: list[RollerSpeeds] = []
        self.diag: list[DiagnosticArray] = []
        self.subs = [
            node.create_subscription(JointState, "rollers/joint_states", self.joints.append, SAMPLE_QOS),
            node.create_subscription(RollerSpeeds, "rollers/surface_speeds", self.speeds.append, SAMPLE_QOS),
            node.create_subscription(DiagnosticArray, "/diagnostics", self.diag.append, 10),
        ]

    def spin(self, dt: float = 0.005) -> None:
        rclpy.spin_once(self.node, timeout_sec=dt)

    def close(self) -> None:
        for s in self.subs:
            self.node.destroy_subscription(s)


def counts(v: float, t: float, c0: float) -> int:
    return int(math.floor(c0 + v / R / (2 * math.pi) * CPR * t)) % 2**32


@pytest.fixture(scope="module")
def sim_reader(probe):
    # on sim time with no /clock (the clock reads 0): the synthetic stamps below are not
    # checked against a clock, as in lockstep before the plant starts
    proc = start_node("encoder_reader", {"autostart": True, "use_sim_time": True})
    yield proc
    stop(proc)


def stream(probe, ls: Listen, pub, samples: list[tuple[float, int, int]]) -> None:
    """Publish (t, driving, driven) samples one by one, each answered before the next
    (lockstep style), and wait for the answers."""
    for t, a, b in samples:
        m = EncoderCounts()
        m.header.stamp = Time(sec=int(t), nanosec=int(round((t - int(t)) * 1e9)))
        m.name = ["driving", "driven"]
        m.count = [a, b]
        n, nj = len(ls.speeds), len(ls.joints)
        pub.publish(m)
        # both answers: the speeds go first, the joint states right after
        wait_for(lambda n=n, nj=nj: len(ls.speeds) > n and len(ls.joints) > nj, 5, ls.spin,
                 f"answer to the sample at {t}")  # fmt: skip


def test_sim_answers_every_sample_with_its_stamp_and_60_mm_per_s_within_0_25_percent(probe, sim_reader):
    ls = Listen(probe)
    pub = probe.create_publisher(EncoderCounts, "sim/encoders", SAMPLE_QOS)
    try:
        wait_for(lambda: pub.get_subscription_count() > 0, 15, ls.spin, "encoder_reader subscribed")
        time.sleep(0.5)
        # driving at 60 mm/s across the 2^32 wrap, driven a little slower
        c0 = 2**32 - 1500.0
        samples = [
            (100.0 + 0.002 * k, counts(0.06, 0.002 * k, c0), counts(0.0594, 0.002 * k, 0.3))
            for k in range(150)
        ]
        stream(probe, ls, pub, samples)
        js, sp = ls.joints[-100:], ls.speeds[-100:]
        assert [m.header.stamp for m in sp] == [
            Time(sec=int(t), nanosec=int(round((t - int(t)) * 1e9))) for t, _, _ in samples[-100:]
        ]
        assert js[-1].name == ["driving_roller", "driven_roller"]
        for m in sp:
            assert m.driving == pytest.approx(0.06, rel=0.0025)
            assert m.driven == pytest.approx(0.0594, rel=0.0025)
        assert js[-1].velocity[0] == pytest.approx(0.06 / R, rel=0.0025)
        # position unwrapped: the counter passed 2^32 - 1 -> 0 without a jump
        # (the first register value 2^32 - 1500 reads as -1500 counts)
        expected = -1500 + math.floor(0.06 / R / (2 * math.pi) * CPR * 0.298)
        assert expected > 0
        assert js[-1].position[0] == pytest.approx(expected * 2 * math.pi / CPR, abs=1e-9)
    finally:
        ls.close()
        probe.destroy_publisher(pub)


def test_time_going_backwards_is_dropped_counted_and_warned(probe, sim_reader):
    ls = Listen(probe)
    pub = probe.create_publisher(EncoderCounts, "sim/encoders", SAMPLE_QOS)
    try:
        wait_for(lambda: pub.get_subscription_count() > 0, 15, ls.spin, "encoder_reader subscribed")
        stream(probe, ls, pub, [(200.0, 0, 0), (200.002, 19, 19)])
        n = len(ls.speeds)
        m = EncoderCounts(name=["driving", "driven"], count=[38, 38])
        m.header.stamp = Time(sec=199, nanosec=0)
        pub.publish(m)
        wait_for(lambda: any(s.level == b"\x01" and "time_backwards" in s.message for d in ls.diag for s in d.status),
                 5, ls.spin, "WARN naming time_backwards")  # fmt: skip
        assert len(ls.speeds) == n  # not answered
        values = {kv.key: kv.value for d in ls.diag for s in d.status for kv in s.values}
        assert int(values["dropped.driving.time_backwards"]) >= 1
    finally:
        ls.close()
        probe.destroy_publisher(pub)


def test_counter_sysfs_polls_the_count_files(probe, tmp_path: Path):
    dirs = []
    for dev in (0, 1):
        d = tmp_path / f"counter{dev}" / "count0"
        d.mkdir(parents=True)
        (d / "count").write_text("0\n")
        (d / "function").write_text("quadrature x4\n")
        dirs.append(d)
    ls = Listen(probe)
    proc = start_node("encoder_reader", {"autostart": True, "backend": "counter_sysfs",
                                         "counter_root": str(tmp_path), "rate": 200.0})  # fmt: skip
    try:
        wait_for(lambda: len(ls.joints) > 5, 20, ls.spin, "polled joint states")
        (dirs[0] / "count").write_text(f"{2**32 - 2500}\n")  # a quarter turn back, through the wrap
        (dirs[1] / "count").write_text("5000\n")
        wait_for(
            lambda: ls.joints[-1].position[1] != 0.0 and ls.joints[-1].position[0] != 0.0,
            5,
            ls.spin,
            "new count",
        )
        # at rest again once the velocity window (velocity_max_window 0.1 s) has passed the
        # step; waited for on the samples themselves (a loaded probe reads them late)
        wait_for(lambda: tuple(ls.joints[-1].velocity) == (0.0, 0.0), 5, ls.spin, "both shafts at rest")
        pos = ls.joints[-1].position
        assert pos[0] == pytest.approx(-math.pi / 2, abs=1e-9)
        assert pos[1] == pytest.approx(math.pi, abs=1e-9)
    finally:
        stop(proc)
        ls.close()


def test_bad_direction_and_unknown_backend_exit_with_a_reason(tmp_path: Path):
    log = tmp_path / "log.txt"
    proc = start_node("encoder_reader", {"driven_direction": 0}, log=log)
    assert proc.wait(20) == 2
    assert "direction must be 1 or -1, got 0" in log.read_text()
    proc = start_node("encoder_reader", {"backend": "quantum"}, log=log)
    assert proc.wait(20) == 2
    assert "backend = 'quantum' is not one of sim, counter_sysfs" in log.read_text()
