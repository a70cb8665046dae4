"""A node process and its stop signal, at any moment (framework.process.run_nodes): during a
long start-up, inside an uninterruptible device step, and when the stop itself hangs. Real
processes and signals; the nodes are small scripts built on the framework."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

pytestmark = pytest.mark.graph

PRELUDE = textwrap.dedent(
    """
    import sys, time
    from rclpy.node import Node
    from mts_nodes.framework import run_nodes

    def say(text):
        print(text, flush=True)
    """
)


def start(tmp_path: Path, body: str, env: dict[str, str] | None = None) -> subprocess.Popen[str]:
    script = tmp_path / "node.py"
    script.write_text(PRELUDE + textwrap.dedent(body))
    return subprocess.Popen(
        [sys.executable, str(script), "--ros-args", "-r", "__ns:=/stopprobe"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, **(env or {})},
        start_new_session=True,
    )


def wait_line(proc: subprocess.Popen[str], text: str, timeout: float = 30.0) -> list[str]:
    assert proc.stdout is not None
    lines: list[str] = []
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line.rstrip())
        if text in line:
            return lines
    raise AssertionError(f"no line {text!r}: {lines}")


def stopped_within(proc: subprocess.Popen[str], seconds: float) -> tuple[int, float, str]:
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=seconds + 20)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    return proc.returncode, time.monotonic() - t0, out


def test_a_stop_signal_during_a_long_start_up_ends_it_at_once(tmp_path):
    """A node whose constructor takes 30 s (a controller compiling its kernels on a loaded
    machine): SIGINT ends the start-up within 2 s, exit 0. Before, the signal was only noted
    and the process went on building for the rest of the 30 s (under launch_ros: SIGINT, then
    SIGTERM 5 s later, both unanswered until the SIGKILL)."""
    proc = start(
        tmp_path,
        """
        class Slow(Node):
            def __init__(self):
                super().__init__("slow")
                say("building")
                time.sleep(30)
                say("built")

        sys.exit(run_nodes([Slow]))
        """,
    )
    wait_line(proc, "building")
    rc, took, out = stopped_within(proc, 2.0)
    assert rc == 0 and took < 2.0, (rc, took, out)
    assert "built" not in out


def test_a_stop_inside_an_uninterruptible_step_waits_for_it_then_stops_what_was_built(tmp_path):
    """A signal during a device's autostart transitions (uninterruptible) does not cut them in
    half: the step ends, the node is built, its safe stop runs, and the next node of the
    process is never built."""
    proc = start(
        tmp_path,
        """
        from mts_nodes.framework import uninterruptible

        class Device(Node):
            def __init__(self):
                super().__init__("device")
                with uninterruptible():
                    say("enabling")
                    time.sleep(1.5)
                    say("enabled")

            def safe_stop(self):
                say("safe stop")

        class Next(Node):
            def __init__(self):
                super().__init__("next")
                say("next built")

        sys.exit(run_nodes([Device, Next]))
        """,
    )
    wait_line(proc, "enabling")
    rc, took, out = stopped_within(proc, 5.0)
    assert rc == 0 and took < 5.0, (rc, took, out)
    lines = out.splitlines()
    assert "enabled" in lines and "safe stop" in lines, out
    assert lines.index("enabled") < lines.index("safe stop")
    assert "next built" not in lines


def test_a_stop_that_hangs_prints_every_stack_and_exits_1_at_the_deadline(tmp_path):
    """A safe stop that never returns: at the stop deadline (MTS_STOP_DEADLINE, here 1.5 s)
    the process prints each thread's stack, the hung call in it, and exits with status 1,
    not left for the launcher to kill without a word."""
    proc = start(
        tmp_path,
        """
        class Stuck(Node):
            def __init__(self):
                super().__init__("stuck")
                say("up")

            def safe_stop(self):
                say("stopping")
                time.sleep(600)

        sys.exit(run_nodes([Stuck]))
        """,
        env={"MTS_STOP_DEADLINE": "1.5"},
    )
    wait_line(proc, "up")
    time.sleep(0.3)  # spinning
    rc, took, out = stopped_within(proc, 1.5)
    assert rc == 1 and 1.4 < took < 6.0, (rc, took, out)
    assert "stopping" in out
    assert "Timeout (0:00:01.500000)!" in out and "in safe_stop" in out, out
