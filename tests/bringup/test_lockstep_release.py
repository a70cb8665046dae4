"""The runner releases a lockstep plant only on the nodes' evidence that their endpoints have
matched (framework.matching, reported on /diagnostics while the plant is held), and within
its timeout: a real sim_plant process held for sim/start, and beside it a node that reports
its publisher unmatched (a DDS participant of its own in the test process, reporting what
the test says)."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

pytestmark = pytest.mark.graph


class Reporter:
    """A node ``/rig/fake_node`` with a publisher on fake/x whose status (0.05 s period, as a
    lockstep node's while it changes) says the publisher has matched ``matched`` of 1."""

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from mts_nodes.framework import SAMPLE_QOS
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import String

        self.matched = 0
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node("fake_node", namespace="/rig", context=self.ctx)
        self.node.create_publisher(String, "fake/x", SAMPLE_QOS)
        self.pub = self.node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.node.create_timer(0.05, self._publish)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _publish(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        state = "all" if self.matched >= 1 else "waiting"
        values = [
            KeyValue(key="matching", value=state),
            KeyValue(key="matched.pub./rig/fake/x", value=f"{self.matched}/1"),
        ]
        self.pub.publish(DiagnosticArray(status=[DiagnosticStatus(name="/rig/fake_node", values=values)]))

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        import rclpy

        self._stop.set()
        self._thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


@contextmanager
def held_plant(tmp_path: Path, release_timeout: float) -> Iterator[tuple[Any, Reporter, Path]]:
    """A runner over a lockstep graph of the plant alone (held: start_on_request), and the
    reporter on its domain; yields before ``runner.start()``."""
    from mts_bringup.graph import load_graph
    from mts_bringup.runner import Runner

    graph = load_graph("sim", {"lockstep": "true", "compose": "false"})
    graph.processes = [p for p in graph.processes if p.name == "sim_plant"]
    assert graph.processes and graph.processes[0].holds_plant
    log_path = tmp_path / "log.txt"
    with open(log_path, "w") as log:
        runner = Runner(graph, out=log, release_timeout=release_timeout)
        reporter = Reporter(runner.choose_domain().domain_id)
        try:
            yield runner, reporter, log_path
        finally:
            runner.shutdown()
            reporter.close()


def test_the_plant_is_released_only_once_every_reporting_node_has_matched(tmp_path: Path) -> None:
    """fake_node says its publisher matched 0 of 1 for 2 s from the moment the runner starts
    waiting to release the plant (the plant is up and constructed then), then 1 of 1: the
    plant is held until then, and released soon after, without the timeout's message."""
    flip = 2.0
    with held_plant(tmp_path, release_timeout=30.0) as (runner, reporter, log_path):
        release = runner.release_plant
        timer = threading.Timer(flip, lambda: setattr(reporter, "matched", 1))

        def release_plant(*args: Any, **kwargs: Any) -> None:
            timer.start()
            release(*args, **kwargs)

        runner.release_plant = release_plant
        try:
            runner.start()
        finally:
            timer.cancel()
        assert runner.release_wait is not None, log_path.read_text()
        assert runner.release_wait >= flip, (
            f"released after {runner.release_wait:.2f} s, before fake_node matched"
        )
        assert runner.release_wait < flip + 10.0
    text = log_path.read_text()
    assert "plant released after" in text and "not settled" not in text, text


def test_a_node_that_never_matches_is_named_and_the_plant_released_at_the_timeout(tmp_path: Path) -> None:
    """fake_node never says matched: after the release timeout the runner names the node and
    the topic (what was matched of what) and releases the plant anyway, as it did when the
    graph did not settle."""
    with held_plant(tmp_path, release_timeout=3.0) as (runner, _reporter, log_path):
        t0 = time.monotonic()
        runner.start()
        took = time.monotonic() - t0
    text = log_path.read_text()
    assert "graph not settled within 3.0 s (" in text, text
    assert "unmatched: fake_node: publisher /rig/fake/x matched 0 of 1 subscriptions" in text, text
    assert "plant released after" in text, text
    assert took >= 3.0
