"""framework.matching and Diagnostics' matching report: what a lockstep node says of its
endpoints' DDS matching while the plant is held, in-process with real rclpy nodes (two
contexts: two DDS participants, as two node processes are)."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from types import SimpleNamespace
from typing import Any

import pytest

pytest.importorskip("rclpy")

import rclpy  # noqa: E402
from mts_bringup.runner.graph_runner import Runner  # noqa: E402
from mts_nodes.framework import LATCHED_QOS, SAMPLE_QOS, Diagnostics, matching  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from std_msgs.msg import String  # noqa: E402

TOPIC = "/rig/fake/x"
KEY = (matching.PUB, TOPIC)


class Participant:
    """A context of its own (a DDS participant) and an executor spinning its nodes."""

    def __init__(self) -> None:
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.nodes: list[Any] = []

    def node(self, name: str, sim_time: bool = False) -> Any:
        overrides = [Parameter("use_sim_time", value=True)] if sim_time else []
        node = rclpy.create_node(name, namespace="/rig", context=self.ctx, parameter_overrides=overrides)
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def close(self) -> None:
        self.executor.shutdown()
        for node in self.nodes:  # else its endpoints outlive the context (the next test sees them)
            node.destroy_node()
        rclpy.shutdown(context=self.ctx)


@pytest.fixture
def two() -> Iterator[tuple[Participant, Participant]]:
    a, b = Participant(), Participant()
    try:
        yield a, b
    finally:
        a.close()
        b.close()


def spin_until(parts: tuple[Participant, ...], pred: Callable[[], bool], timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        for p in parts:
            p.executor.spin_once(timeout_sec=0.01)
        if pred():
            return
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def values(diag: Diagnostics) -> dict[str, str]:
    """The values of the status the node would publish now (its matching looked at now)."""
    diag._look()
    return {kv.key: kv.value for kv in diag.status().values}


def shows(view_node: Any, name: str) -> bool:
    """``view_node``'s graph view shows ``name``'s publisher on TOPIC by its node's name (an
    endpoint is discovered before its participant's node names)."""
    return any(i.node_name == name for i in view_node.get_publishers_info_by_topic(TOPIC))


def runner_unmatched(view_node: Any, reports: dict[str, tuple[float, str, Any]]) -> list[str]:
    """Runner._unmatched over ``view_node``'s graph view (the runner's own, here another
    participant's), with these reports received long after every change."""
    view = {
        t: (view_node.get_publishers_info_by_topic(t), view_node.get_subscriptions_info_by_topic(t))
        for t, _types in view_node.get_topic_names_and_types()
        if matching.in_graph(t, "/rig")
    }
    fake = SimpleNamespace(matching=reports, REPORT_MARGIN=Runner.REPORT_MARGIN)
    return Runner._unmatched(fake, view, {})  # type: ignore[arg-type]


def test_a_publisher_reports_a_subscriber_matched_only_once_dds_has_matched_it(
    two: tuple[Participant, Participant],
) -> None:
    """The talker (sim time, not started: it reports) says 0 of 0 before any subscriber;
    once the listener (another participant) subscribes, it says 1 of 1 when its writer
    has matched the reader, and the runner's check, run over the listener's graph view,
    names the talker's publisher as unmatched for as long as the talker's report is the
    old one (its graph view showed no subscriber: no evidence), and nothing once it is
    the new one."""
    a, b = two
    talker = a.node("talker", sim_time=True)
    diag = Diagnostics(talker)
    pub = talker.create_publisher(String, "fake/x", SAMPLE_QOS)
    assert diag.reports_matching
    before = matching.report(talker)
    assert before[KEY] == (0, 0, 0)
    assert values(diag)[matching.STATE_KEY] == "all"
    assert values(diag)[f"{matching.KEY_PREFIX}pub.{TOPIC}"] == "0/0"
    # rclpy's own topics are not the graph's: /parameter_events, /rosout, /diagnostics
    assert all(matching.in_graph(t, "/rig") for _k, t in before)
    assert not any(t in matching.NOT_GRAPH for _k, t in before)

    listener = b.node("listener")
    listener.create_subscription(String, "fake/x", lambda _m: None, SAMPLE_QOS)
    # the listener's view shows the talker's publisher (discovered), the old report is no evidence
    spin_until((a, b), lambda: shows(listener, "talker"), 10.0, "discovery")
    old = {"talker": (time.monotonic(), "/rig", {k: v[:2] for k, v in before.items()})}
    assert "talker: publisher /rig/fake/x matched 0 of 1 subscriptions" in runner_unmatched(listener, old)

    spin_until((a, b), lambda: matching.report(talker).get(KEY) == (1, 1, 1), 10.0, "the match")
    assert pub.get_subscription_count() == 1
    status = values(diag)
    assert status[matching.STATE_KEY] == "all" and status[f"{matching.KEY_PREFIX}pub.{TOPIC}"] == "1/1"
    new = {"talker": (time.monotonic(), "/rig", matching.from_values(status))}
    assert runner_unmatched(listener, new) == []
    # the listener's side is reported too when it reports (here it does not: wall clock)
    assert not Diagnostics(listener).reports_matching


def test_a_subscriber_that_can_never_match_is_not_waited_for(two: tuple[Participant, Participant]) -> None:
    """A TRANSIENT_LOCAL subscription to the talker's VOLATILE topic is seen in the graph and
    never matched (QoS-incompatible): the talker counts it as seen, not as matchable, says
    all matched, and the runner's check (its own QoS comparison) waits for nothing."""
    a, b = two
    talker = a.node("talker", sim_time=True)
    diag = Diagnostics(talker)
    talker.create_publisher(String, "fake/x", SAMPLE_QOS)
    listener = b.node("latched_listener")
    listener.create_subscription(String, "fake/x", lambda _m: None, LATCHED_QOS)
    spin_until((a, b), lambda: matching.report(talker).get(KEY, (0, 0, 0))[2] == 1, 10.0, "discovery")
    spin_until((a, b), lambda: shows(listener, "talker"), 10.0, "discovery")
    time.sleep(0.2)  # time enough to match, had it been matchable
    assert matching.report(talker)[KEY] == (0, 0, 1)
    status = values(diag)
    assert status[matching.STATE_KEY] == "all"
    assert (
        runner_unmatched(listener, {"talker": (time.monotonic(), "/rig", matching.from_values(status))}) == []
    )


def test_the_report_goes_out_promptly_while_it_changes_and_ends_with_the_first_clock(
    two: tuple[Participant, Participant],
) -> None:
    """Statuses carry the report at once when it changes (not at the 1 s period): a
    subscriber matched shows within a few tenths of a second. The first /clock with t > 0
    (the plant was released) ends the report for good: its timer is gone and the statuses
    are the plain ones again."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rosgraph_msgs.msg import Clock

    a, b = two
    talker = a.node("talker", sim_time=True)
    diag = Diagnostics(talker, period=5.0)  # the period's statuses would come too late
    talker.create_publisher(String, "fake/x", SAMPLE_QOS)
    got: list[tuple[float, dict[str, str]]] = []
    watcher = b.node("watcher")
    watcher.create_subscription(
        DiagnosticArray,
        "/diagnostics",
        lambda m: got.extend((time.monotonic(), {kv.key: kv.value for kv in s.values}) for s in m.status),
        50,
    )
    spin_until((a, b), lambda: bool(got), 10.0, "the first status")
    watcher.create_subscription(String, "fake/x", lambda _m: None, SAMPLE_QOS)
    t0 = time.monotonic()
    key = f"{matching.KEY_PREFIX}pub.{TOPIC}"
    spin_until((a, b), lambda: any(v.get(key) == "1/1" for _t, v in got), 10.0, "a status saying 1/1")
    assert next(t for t, v in got if v.get(key) == "1/1") - t0 < 2.0  # well before the 5 s period

    clock = b.node("clock_source").create_publisher(Clock, "/clock", SAMPLE_QOS)
    msg = Clock()
    msg.clock.sec = 1

    def moved() -> bool:
        clock.publish(msg)
        return talker.get_clock().now().nanoseconds > 0

    spin_until((a, b), moved, 10.0, "the talker's clock to move")
    spin_until((a, b), lambda: diag._match_timer is None, 5.0, "the matching timer to go")
    assert not diag.reports_matching
    assert matching.STATE_KEY not in values(diag) and not any(
        k.startswith(matching.KEY_PREFIX) for k in values(diag)
    )


def test_a_report_reads_back_from_its_status_values() -> None:
    rep: matching.Report = {
        (matching.PUB, "/rig/a"): (1, 2, 2),
        (matching.SUB, "/clock"): (matching.UNKNOWN, 1, 1),
    }
    vals = matching.to_values(rep)
    assert vals[matching.STATE_KEY] == "waiting"
    assert vals["matched.sub./clock"] == "?/1"
    assert matching.from_values(vals) == {(matching.PUB, "/rig/a"): (1, 2), (matching.SUB, "/clock"): (-1, 1)}
    assert matching.from_values({"sim_time": "0.0"}) is None
    assert matching.all_matched({(matching.PUB, "/rig/b"): (matching.UNKNOWN, 3, 3)})
    assert matching.in_graph("/clock", "/rig") and matching.in_graph("/rig/sim/truth", "/rig/")
    assert not matching.in_graph("/rigx/a", "/rig") and not matching.in_graph("/diagnostics", "/")
