"""line_velocity_estimator and slip_monitor as real processes over DDS (sim backend)."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest
from mts_core.estimation import LineTable, save_lut
from mts_core.lines import generate
from mts_core.simulation import edges as syn

from tests.graph import mts, node_executable, processes, ros_args, start_node, wait_for

pytestmark = pytest.mark.graph
TRUE = LineTable.from_pattern(generate(0))


def stamp(t: float):  # noqa: ANN201
    from builtin_interfaces.msg import Time

    sec = int(t)
    return Time(sec=sec, nanosec=int(round((t - sec) * 1e9)) % 1_000_000_000)


def edge_array(stream: syn.EdgeStream, which: np.ndarray, t_k: float):  # noqa: ANN201
    """The LineEdgeArray of one plant sample at ``t_k`` (s): the edges of ``stream`` it holds."""
    from mts_interfaces.msg import LineEdge, LineEdgeArray

    msg = LineEdgeArray()
    msg.header.stamp = stamp(t_k)
    for i in np.flatnonzero(which):
        msg.edges.append(LineEdge(stamp=stamp(float(stream.t[i])), sensor=int(stream.sensor[i]),
                                  rising=bool(stream.rising[i])))  # fmt: skip
    return msg


PERIOD = 2e-3  # s, the simulated sample period


def sheet_run(tmp_path, seconds: float):  # noqa: ANN201
    """The true table written to ``tmp_path/lut.csv`` and one sheet's edges at 60 mm/s for
    ``seconds``: (lut path, stream, the sample index of each edge, the sample count)."""
    lut = tmp_path / "lut.csv"
    save_lut(TRUE, lut)
    stream = syn.edges(TRUE, syn.constant_speed(0.06, seconds), jitter=10e-6, seed=1)
    k_of = np.floor(stream.t / PERIOD).astype(int)
    return lut, stream, k_of, int(k_of.max()) + 1


def test_bad_lut_file_stops_the_node_naming_file_and_line(tmp_path) -> None:
    bad = tmp_path / "lut.csv"
    bad.write_text("line_index,position_m\n0,0.009\n1,oops\n")
    cmd = [sys.executable, str(node_executable("mts_nodes", "line_velocity_estimator")),
           *ros_args({"lut_file": str(bad)})]  # fmt: skip
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "lut.csv:3: position_m 'oops' is not a number" in r.stderr


def test_one_sheet_state_per_edge_array_and_slip(tmp_path) -> None:
    import rclpy
    from mts_nodes.framework import SAMPLE_QOS
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from mts_interfaces.msg import LineEdgeArray, RollerSpeeds, SheetState, Slip

    deep = QoSProfile(
        depth=5000, reliability=ReliabilityPolicy.RELIABLE
    )  # the test reads slower than it sends

    lut, stream, k_of, n = sheet_run(tmp_path, 1.0)
    period = PERIOD
    rclpy.init()
    node = Node("test_estimator_driver", namespace="/rig")
    states: dict[float, SheetState] = {}
    slips: list[Slip] = []
    sub_state = node.create_subscription(
        SheetState, "sheet/state",
        lambda m: states.__setitem__(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec, m), deep,
    )  # fmt: skip
    sub_slip = node.create_subscription(Slip, "sheet/slip", slips.append, deep)
    pub = node.create_publisher(LineEdgeArray, "sim/line_edges", SAMPLE_QOS)
    rpub = node.create_publisher(RollerSpeeds, "rollers/surface_speeds", SAMPLE_QOS)
    # the nodes run on sim time, /clock first as the plant publishes it (they drop stamps off
    # their clock)
    from rosgraph_msgs.msg import Clock

    cpub = node.create_publisher(Clock, "/clock", SAMPLE_QOS)
    spin = lambda: rclpy.spin_once(node, timeout_sec=0.01)  # noqa: E731
    stamp_s = lambda m: m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec  # noqa: E731
    try:
        with processes(
            start_node(
                "line_velocity_estimator",
                {"lut_file": str(lut), "use_sim_time": True},
                log=tmp_path / "est.log",
            ),
            start_node("slip_monitor", {"use_sim_time": True}),
        ):
            wait_for(lambda: pub.get_subscription_count() > 0 and rpub.get_subscription_count() > 0
                     and sub_state.get_publisher_count() > 0 and sub_slip.get_publisher_count() > 0
                     # slip_monitor listens to the estimator too (its sheet/state are otherwise lost)
                     and node.count_subscribers(sub_state.topic_name) >= 2,
                     20, spin, "the nodes")  # fmt: skip
            # warm-up samples before the run (no edges yet) until a slip answers one: the
            # estimator's writer has then matched slip_monitor's reader too (a subscriber
            # count seen from here does not prove it, least of all on a loaded machine)
            t_w = 0.0
            while not any(abs(stamp_s(m) - t_w) < 1e-9 for m in slips):
                assert t_w < 0.9 * period, "slip_monitor never answered a warm-up sample"
                t_w += 0.05 * period
                cpub.publish(Clock(clock=stamp(t_w)))
                r = RollerSpeeds(driving=0.0618, driven=0.06)
                r.header.stamp = stamp(t_w)
                rpub.publish(r)
                w = LineEdgeArray()
                w.header.stamp = stamp(t_w)
                pub.publish(w)
                end = time.monotonic() + 1.0
                while time.monotonic() < end and not any(abs(stamp_s(m) - t_w) < 1e-9 for m in slips):
                    spin()
            states.clear()
            slips.clear()
            for k in range(n):
                t_k = (k + 1) * period
                cpub.publish(Clock(clock=stamp(t_k)))
                r = RollerSpeeds(driving=0.0618, driven=0.06)
                r.header.stamp = stamp(t_k)
                rpub.publish(r)
                pub.publish(edge_array(stream, k_of == k, t_k))
                # as in lockstep: the next sample only after the answer to this one
                wait_for(
                    lambda t=t_k: any(abs(x - t) < 1e-9 for x in list(states)[-3:]), 10, spin, f"state {t_k}"
                )
            try:
                wait_for(
                    lambda: len(states) >= n and len(slips) >= n, 20, spin, f"{n} sheet states and slips"
                )
            except AssertionError:
                raise AssertionError(f"got {len(states)} of {n} sheet states, {len(slips)} slips") from None
    finally:
        node.destroy_node()
        rclpy.shutdown()
    assert len(states) == n  # exactly one per array, stamped with it
    assert sorted(states) == pytest.approx([(k + 1) * period for k in range(n)], abs=1e-9)
    with_edge = {round((k + 1) * period, 6) for k in set(k_of.tolist())}
    for t, m in states.items():
        assert m.extrapolated == (round(t, 6) not in with_edge)
    late = [m for t, m in states.items() if t > 0.5]
    assert all(m.sheet_present for m in late)
    v = np.array([m.velocity for m in late])
    assert np.sqrt(np.mean((v - 0.06) ** 2)) / 0.06 < 0.002
    valid = [s for s in slips if s.valid]
    assert len(slips) == n and valid and not slips[0].valid  # no sheet at first
    assert np.median([s.slip_percent for s in valid]) == pytest.approx(100 * 0.0018 / 0.0618, abs=0.1)


@pytest.mark.parametrize("ahead", [1e6, 1.9])
def test_one_far_future_edge_does_not_blind_a_sensor_across_sheets(tmp_path, ahead: float) -> None:
    """A far-future edge in the middle of a sheet is dropped (it would make every later edge
    of its sensor "backwards"), and so is one 1.9 s ahead of its array, inside the 2 s horizon
    (issue 26, item 8: it blinded both sensors for 1.9 s, then a 0.71 m/s spike): the sheet is declared gone after its edges stop, and the next
    sheet is estimated at full quality. (A 30-line pattern, so that the first sheet passes
    whole in the 0.5 s it runs: a sheet whose edges stop part-way may be stopped under the
    sensors, and the next one would be read as a join, test_estimator_join.py.)"""
    import rclpy
    from mts_nodes.framework import SAMPLE_QOS
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock

    from mts_interfaces.msg import LineEdge, LineEdgeArray, SheetState

    lut = tmp_path / "lut.csv"
    short = LineTable(TRUE.leading[:30], TRUE.trailing[:30])
    save_lut(short, lut)
    one = syn.edges(short, syn.constant_speed(0.06, 0.5), jitter=10e-6, seed=2)
    assert one.line.max() == 29  # the whole pattern
    period, second, far_at = 2e-3, 1.2, 0.25  # s
    items = [(float(t), int(s), bool(r)) for t, s, r in zip(one.t, one.sensor, one.rising, strict=True)]
    items += [(t + second, s, r) for t, s, r in items]
    by_k: dict[int, list[tuple[float, int, bool]]] = {}
    for it in items:
        by_k.setdefault(int(it[0] // period), []).append(it)
    by_k.setdefault(int(far_at // period), []).append((far_at + ahead, 0, True))
    n = int((second + 0.5) // period) + 1
    rclpy.init()
    node = Node("test_estimator_blind", namespace="/rig")
    states: dict[int, SheetState] = {}
    sub = node.create_subscription(
        SheetState, "sheet/state", lambda m: states.__setitem__(round((m.header.stamp.sec + 1e-9 *
                                   m.header.stamp.nanosec) / period), m), SAMPLE_QOS)  # fmt: skip
    pub = node.create_publisher(LineEdgeArray, "sim/line_edges", SAMPLE_QOS)
    cpub = node.create_publisher(Clock, "/clock", SAMPLE_QOS)
    spin = lambda: rclpy.spin_once(node, timeout_sec=0.01)  # noqa: E731
    try:
        params = {"lut_file": str(lut), "use_sim_time": True, "lost_timeout": 0.3}
        with processes(start_node("line_velocity_estimator", params, log=tmp_path / "est.log")):
            wait_for(lambda: pub.get_subscription_count() > 0 and sub.get_publisher_count() > 0, 20, spin,
                     "the estimator")  # fmt: skip
            for k in range(1, n):
                t_k = k * period
                cpub.publish(Clock(clock=stamp(t_k)))
                msg = LineEdgeArray()
                msg.header.stamp = stamp(t_k)
                for te, s, r in by_k.get(k - 1, []):
                    msg.edges.append(LineEdge(stamp=stamp(te), sensor=s, rising=r))
                pub.publish(msg)
                wait_for(lambda k=k: k in states, 10, spin, f"state {t_k}")
    finally:
        node.destroy_node()
        rclpy.shutdown()
    at = lambda t0, t1: [m for k, m in sorted(states.items()) if t0 <= k * period < t1]  # noqa: E731
    first_late = at(far_at + 0.05, 0.44)  # (its last line passes at 0.46 s)
    assert all(m.sheet_present for m in first_late)
    v = np.array([m.velocity for m in first_late])
    assert np.sqrt(np.mean((v - 0.06) ** 2)) / 0.06 < 0.01
    gone = at(0.5 + 0.3 + 0.05, second)  # lost_timeout after the last edge
    assert gone and not any(m.sheet_present for m in gone), "the sheet was never declared gone"
    late = at(second + 0.2, second + 0.44)
    v = np.array([m.velocity for m in late])
    q = np.array([m.quality for m in late])
    print(f"\nnext sheet after a far-future edge: velocity RMS error {np.sqrt(np.mean((v - 0.06) ** 2)) * 1e3:.3f} "
          f"mm/s, quality min {q.min():.2f}")  # fmt: skip
    assert all(m.sheet_present for m in late)
    assert np.sqrt(np.mean((v - 0.06) ** 2)) / 0.06 < 0.01 and q.min() > 0.5


def test_a_lifecycle_node_that_answers_edges_only_while_active(tmp_path) -> None:
    """autostart:=false: the estimator waits unconfigured (nothing opened, nothing answered);
    configure and activate (`mts lifecycle set`) make it answer each edge array; deactivate
    stops it again, and the state is what `mts lifecycle get` says."""
    import rclpy
    from mts_nodes.framework import SAMPLE_QOS
    from rclpy.node import Node

    from mts_interfaces.msg import LineEdgeArray, SheetState

    def lifecycle(*args: str) -> subprocess.CompletedProcess[str]:
        return mts("lifecycle", *args, "--spin-time", "20", timeout=90)

    name = "/rig/line_velocity_estimator"
    rclpy.init()
    node = Node("test_estimator_lifecycle", namespace="/rig")
    got: list[SheetState] = []
    node.create_subscription(SheetState, "sheet/state", got.append, SAMPLE_QOS)
    pub = node.create_publisher(LineEdgeArray, "sim/line_edges", SAMPLE_QOS)
    spin = lambda: rclpy.spin_once(node, timeout_sec=0.01)  # noqa: E731

    def answered(seconds: float) -> tuple[int, int]:
        """Edge arrays stamped now, for ``seconds``: (arrays sent, sheet/state that came back)."""
        got.clear()
        sent = 0
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            m = LineEdgeArray()
            m.header.stamp = node.get_clock().now().to_msg()
            pub.publish(m)
            sent += 1
            for _ in range(5):
                spin()
        return sent, len(got)

    try:
        with processes(start_node("line_velocity_estimator", {"autostart": False}, log=tmp_path / "est.log")):
            assert lifecycle("get", name).stdout.strip() == "unconfigured [1]"
            assert answered(1.0)[1] == 0
            for transition in ("configure", "activate"):
                r = lifecycle("set", name, transition)
                assert (r.returncode, r.stdout.strip()) == (0, "Transitioning successful"), r.stderr
            wait_for(lambda: pub.get_subscription_count() > 0, 20, spin, "the estimator's edge subscription")
            sent, back = answered(1.0)
            assert sent >= 10 and back >= sent // 2, (sent, back)
            r = lifecycle("set", name, "deactivate")
            assert r.returncode == 0, r.stderr
            assert lifecycle("get", name).stdout.strip() == "inactive [2]"
            answered(0.5)  # the last answers in flight
            assert answered(1.0)[1] == 0
    finally:
        node.destroy_node()
        rclpy.shutdown()


def test_fused_answers_each_sample_once_though_an_encoder_angle_is_not_finite(tmp_path) -> None:
    """method fused: a sample's edges wait for the encoder sample before them, and a roller
    sample newer than the last answered edges waits for its own edges (the core loop's order
    on two topics). An encoder sample whose angle is not finite still counts as read: every
    sample is answered exactly once, in order, none stalled (the review found one held sample
    and the waiting edges waiting on each other, then a sample answered twice)."""
    import rclpy
    from mts_nodes.framework import SAMPLE_QOS
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    from mts_interfaces.msg import LineEdgeArray, RollerSpeeds, SheetState

    deep = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
    lut, stream, k_of, n = sheet_run(tmp_path, 0.4)
    period = PERIOD
    bad = {60, 61, 130}  # samples whose encoder angle is NaN
    rclpy.init()
    node = Node("test_fused_driver", namespace="/rig")
    got: list[float] = []
    sub = node.create_subscription(
        SheetState,
        "sheet/state",
        lambda m: got.append(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec),
        deep,
    )
    pub = node.create_publisher(LineEdgeArray, "sim/line_edges", SAMPLE_QOS)
    rpub = node.create_publisher(RollerSpeeds, "rollers/surface_speeds", SAMPLE_QOS)
    cpub = node.create_publisher(Clock, "/clock", SAMPLE_QOS)
    spin = lambda: rclpy.spin_once(node, timeout_sec=0.01)  # noqa: E731
    try:
        with processes(
            start_node(
                "line_velocity_estimator",
                {"lut_file": str(lut), "use_sim_time": True, "method": "fused"},
                log=tmp_path / "est.log",
            ),  # fmt: skip
        ):
            wait_for(lambda: pub.get_subscription_count() > 0 and rpub.get_subscription_count() > 0
                     and sub.get_publisher_count() > 0, 20, spin, "the estimator")  # fmt: skip
            for k in range(n):
                t_k = (k + 1) * period
                cpub.publish(Clock(clock=stamp(t_k)))
                pub.publish(edge_array(stream, k_of == k, t_k))
                r = RollerSpeeds(driving=0.0618, driven=0.06)  # after the edges, as in lockstep
                r.driven_angle = float("nan") if k in bad else 6.0 * t_k
                r.header.stamp = stamp(t_k)
                rpub.publish(r)
                wait_for(lambda t=t_k: any(abs(x - t) < 1e-9 for x in got[-3:]), 10, spin, f"state {t_k}")
            end = time.monotonic() + 0.5
            while time.monotonic() < end:
                spin()
    finally:
        node.destroy_node()
        rclpy.shutdown()
    assert len(got) == n, f"{len(got)} states for {n} samples"
    assert got == pytest.approx([(k + 1) * period for k in range(n)], abs=1e-9)  # each once, in order


def test_the_nodes_level_comes_from_all_its_conditions_at_once() -> None:
    """One condition's end does not clear another's report: a table that does not match the
    sheet stays a WARN after a joined sheet has gone, and no table at all is a WARN once
    everything else is fine (line_velocity_estimator._status)."""
    import rclpy
    from mts_nodes.framework import OK, WARN
    from mts_nodes.line_velocity_estimator import LineVelocityEstimator

    rclpy.init()
    try:
        n = LineVelocityEstimator()
        n._nominal, n._joined_open, n._table_warned = False, True, True
        n._table_text = "line table t.csv does not match the sheet"
        n._status()
        assert (n.diag.level, n.diag.message) == (WARN, n._table_text)
        n._joined_open = False  # the joined sheet has gone: the mismatch is still reported
        n._status()
        assert (n.diag.level, n.diag.message) == (WARN, n._table_text)
        n._table_warned = False
        n._nominal = True
        n._status()
        assert (n.diag.level, n.diag.message) == (WARN, "no look-up table: nominal pitch")
        n._nominal = False
        n._status()
        assert n.diag.level == OK
        n.destroy_node()
    finally:
        rclpy.shutdown()
