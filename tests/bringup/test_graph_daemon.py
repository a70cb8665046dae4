"""The graph daemon (rostools/daemon.py, `mts daemon`): listings answer from one background
process per ROS domain, the same answer on an unchanged graph, a new node seen, and a daemon
that died, hangs or runs other code replaced, never trusted. Real processes over DDS."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.graph import mts, processes, start_node, wait_for

pytestmark = pytest.mark.graph


def _pid() -> int | None:
    from mts_bringup.rostools import daemon

    return daemon._pid_of(daemon.Paths())


def _alive(pid: int) -> bool:
    from mts_bringup.rostools import daemon

    return daemon._is_daemon(pid)


@pytest.fixture
def no_daemon() -> Iterator[None]:
    """This session's domain without a daemon before and after the test."""
    from mts_bringup.rostools import daemon

    daemon.stop()
    yield
    daemon.stop()


def _names(*verb: str) -> list[str]:
    r = mts(*verb, "--spin-time", "20")
    assert r.returncode == 0, r.stderr
    return r.stdout.splitlines()


def test_daemon_verbs_say_what_ros2_daemon_says(no_daemon: None) -> None:
    said = lambda *a: (lambda r: (r.returncode, r.stdout.strip()))(mts("daemon", *a))  # noqa: E731
    assert said("status") == (0, "The daemon is not running")
    assert said("stop") == (0, "The daemon is not running")
    assert said("start") == (0, "The daemon has been started")
    assert said("start") == (0, "The daemon is already running")
    assert said("status") == (0, "The daemon is running")
    pid = _pid()
    assert pid is not None and _alive(pid)
    assert said("stop") == (0, "The daemon has been stopped")
    assert not _alive(pid)
    assert said("status") == (0, "The daemon is not running")


def test_listings_answer_the_same_from_the_daemon_and_see_a_node_that_joins(no_daemon: None) -> None:
    with processes(start_node("slip_monitor"), start_node("fuzzy_controller")):
        first = _names("node", "list")
        assert {"/rig/slip_monitor", "/rig/fuzzy_controller"} <= set(first), first
        pid = _pid()
        assert pid is not None and _alive(pid), "the first listing started the daemon"
        wait_for(lambda: len(_names("topic", "list")) > 2, 30.0, lambda: None, "the nodes' topics")
        topics = [_names("topic", "list") for _ in range(5)]
        assert all(t == topics[0] for t in topics), topics  # an unchanged graph: one answer
        assert "/rig/controller/state" in topics[0]
        assert _pid() == pid, "each answered by the same daemon"
        r = mts("topic", "list", "--no-daemon", "--spin-time", "20")
        assert r.returncode == 0 and r.stdout.splitlines() == topics[0], "the daemon's graph is the graph"
        # a node that joins is in the next listing once the graph settles (never a stale graph)
        with processes(start_node("encoder_reader")):
            wait_for(
                lambda: "/rig/encoder_reader" in _names("node", "list"),
                20.0,
                lambda: None,
                "the new node listed",
            )
        wait_for(lambda: "/rig/encoder_reader" not in _names("node", "list"), 20.0, lambda: None, "it left")
        assert "/_mts_daemon" not in " ".join(first), "the daemon's node is hidden"
        assert any(n.startswith(f"/_mts_daemon_{os.environ.get('ROS_DOMAIN_ID', '0')}_") for n in _names(
            "node", "list", "-a"))  # fmt: skip


@pytest.mark.parametrize("fault", ["SIGKILL", "SIGSTOP"])
def test_a_daemon_that_died_or_hangs_is_replaced_and_the_listing_still_answers(
    no_daemon: None, fault: str
) -> None:
    with processes(start_node("slip_monitor")):
        before = _names("node", "list")
        assert "/rig/slip_monitor" in before
        pid = _pid()
        assert pid is not None
        os.kill(pid, getattr(signal, fault))
        try:
            t0 = time.monotonic()
            after = _names("node", "list")
            took = time.monotonic() - t0
        finally:
            if fault == "SIGSTOP" and _alive(pid):
                os.kill(pid, signal.SIGKILL)
        assert after == before, (before, after)
        new = _pid()
        assert new is not None and new != pid and _alive(new), "a new daemon answered"
        assert not _alive(pid), f"the {fault} daemon is gone, not trusted"
        assert took < 20.0


def test_no_daemon_discovers_in_the_call_and_starts_none(no_daemon: None) -> None:
    with processes(start_node("slip_monitor")):
        r = mts("node", "list", "--no-daemon", "--spin-time", "20")
        assert r.returncode == 0 and "/rig/slip_monitor" in r.stdout.splitlines(), r.stderr
        assert mts("daemon", "status").stdout.strip() == "The daemon is not running"


def test_an_answer_of_other_code_or_a_stopped_loop_is_not_trusted() -> None:
    from mts_bringup.rostools import daemon

    good = {"version": daemon.VERSION, "loop_age": 0.1}
    assert daemon.healthy(good) is None
    assert "other code" in str(daemon.healthy({**good, "version": "0123"}))
    assert "last read" in str(daemon.healthy({**good, "loop_age": daemon.HUNG + 0.5}))
    # one daemon per domain and discovery set-up; unset is domain 0
    assert daemon.key({}) == daemon.key({"ROS_DOMAIN_ID": "0"})
    assert daemon.key({"ROS_DOMAIN_ID": "5"}) != daemon.key({"ROS_DOMAIN_ID": "6"})
    assert daemon.key({"ROS_DOMAIN_ID": "5"}) != daemon.key(
        {"ROS_DOMAIN_ID": "5", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    )
    assert daemon.key({"ROS_DOMAIN_ID": "5", "HOME": "/x"}) == daemon.key({"ROS_DOMAIN_ID": "5"})


def test_mts_launch_starts_its_graphs_daemon_and_stops_it_with_the_graph(
    no_daemon: None, tmp_path: Path
) -> None:
    log = tmp_path / "launch.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "mts_bringup.cli", "launch", "sim"],
            stdout=out, stderr=subprocess.STDOUT, env=os.environ.copy(), start_new_session=True,
        )  # fmt: skip
    try:
        wait_for(lambda: b"graph up" in log.read_bytes(), 90.0, lambda: time.sleep(0.1), "the graph up")
        pid = _pid()
        assert pid is not None and _alive(pid), log.read_text()[-2000:]
        assert "/rig/stepper_driver" in _names("node", "list")
        proc.send_signal(signal.SIGINT)
        assert proc.wait(60) == 0, log.read_text()[-2000:]
        assert not _alive(pid), "stopped with the graph"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def test_a_daemon_started_beside_a_graph_ends_with_a_killed_launcher(no_daemon: None) -> None:
    """Bound to the launcher (PR_SET_PDEATHSIG): a SIGKILLed `mts launch` leaves no daemon."""
    script = (
        "import os, time\n"
        "from mts_bringup.rostools.daemon import LaunchedGraphDaemon\n"
        "d = LaunchedGraphDaemon(dict(os.environ))\n"
        "print(d.started, flush=True)\n"
        "time.sleep(120)\n"
    )
    launcher = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        assert launcher.stdout is not None and launcher.stdout.readline().strip() == "True"
        pid = _pid()
        assert pid is not None and _alive(pid)
        launcher.kill()
        launcher.wait(10)
        wait_for(
            lambda: not _alive(pid), 10.0, lambda: time.sleep(0.05), "the daemon ended with its launcher"
        )
    finally:
        if launcher.poll() is None:
            launcher.kill()
