"""Helpers for tests that start real node processes and talk DDS to them."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from mts_core.data import data_dir, package_data

WS = Path(__file__).resolve().parents[1]
# bags written by rosbag2 itself (its own test resources, Apache-2.0; README.md there), kept
# with the tests so that a clone anywhere finds them
SAMPLE_BAGS = WS / "tests" / "data" / "rosbag2-samples"
INSTALL = WS / "install"
# the data files the packages ship, found the one way their code finds them
CORE_DATA = data_dir()
NODES_DATA = package_data("mts_nodes")


def mts(
    *args: str, timeout: float = 60.0, input_: str | None = None, cwd: Path | None = None
) -> subprocess.CompletedProcess[str]:
    """One ``mts`` command line (``python -m mts_bringup.cli``) in this environment, its
    output captured as text. A command still running after ``timeout`` s is asked for its
    threads' stacks (SIGUSR1, the CLI's faulthandler) before it is killed, and the test fails
    with them: a hang names where it hung."""
    cmd = [sys.executable, "-m", "mts_bringup.cli", *args]
    with subprocess.Popen(
        cmd, stdin=subprocess.PIPE if input_ is not None else None, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, env=os.environ.copy(), cwd=cwd,
    ) as proc:  # fmt: skip
        try:
            out, err = proc.communicate(input_, timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGUSR1)
            time.sleep(1.0)
            proc.kill()
            out, err = proc.communicate()
            raise AssertionError(
                f"{' '.join(['mts', *args])} still running after {timeout:g} s; its output:\n{out}\n"
                f"its stderr, with every thread's stack:\n{err}"
            ) from None
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)


def node_executable(pkg: str, exe: str) -> Path:
    """The executable `ros2 run pkg exe` would start in this workspace."""
    return INSTALL / pkg / "lib" / pkg / exe


def ros_args(
    params: dict[str, Any] | None = None,
    ns: str = "/rig",
    name: str | None = None,
    remaps: dict[str, str] | None = None,
) -> list[str]:
    args = ["--ros-args", "-r", f"__ns:={ns}"]
    if name:
        args += ["-r", f"__node:={name}"]
    for k, v in (remaps or {}).items():
        args += ["-r", f"{k}:={v}"]
    for k, v in (params or {}).items():
        if isinstance(v, bool):
            v = "true" if v else "false"
        elif isinstance(v, (list, tuple)):
            v = "[" + ",".join(repr(x) if isinstance(x, str) else str(x) for x in v) + "]"
        args += ["-p", f"{k}:={v}"]
    return args


def thread_policy(pid: int, tid: int) -> tuple[int, int]:
    """(scheduling policy, real-time priority) of thread ``tid`` of process ``pid``: fields
    41 and 40 of /proc/<pid>/task/<tid>/stat."""
    stat = Path(f"/proc/{pid}/task/{tid}/stat").read_text()
    fields = stat[stat.rfind(")") + 2 :].split()  # from field 3 on
    return int(fields[38]), int(fields[37])


def skip_without_sched_fifo(priority: int = 1) -> None:
    """Skip the test where this process may not take SCHED_FIFO at ``priority`` (no
    CAP_SYS_NICE, or an rtprio limit below it); this process's own policy is left as it was."""
    import pytest

    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as e:
        pytest.skip(f"SCHED_FIFO {priority} not permitted here: {e}")
    os.sched_setscheduler(0, policy, param)


def start_node(
    exe: str,
    params: dict[str, Any] | None = None,
    ns: str = "/rig",
    pkg: str = "mts_nodes",
    remaps: dict[str, str] | None = None,
    name: str | None = None,
    log: Path | None = None,
    env: dict[str, str] | None = None,
) -> subprocess.Popen[bytes]:
    """Start one node as its own process (the installed executable, as ros2 run would),
    with ``env`` added to this process's environment."""
    cmd = [sys.executable, str(node_executable(pkg, exe)), *ros_args(params, ns, name, remaps)]
    out = open(log, "wb") if log else subprocess.DEVNULL
    return subprocess.Popen(
        cmd, stdout=out, stderr=subprocess.STDOUT, env={**os.environ, **(env or {})}, start_new_session=True
    )


def read_until_graph_up(proc: subprocess.Popen[bytes], lines: list[str], timeout: float) -> None:
    """Collect the output lines of an `mts launch` process into ``lines`` until it says
    "graph up" (or ``timeout`` s pass); AssertionError with its last lines when it did not."""
    assert proc.stdout is not None
    end = time.monotonic() + timeout
    for raw in iter(proc.stdout.readline, b""):
        lines.append(raw.decode("utf-8", "replace").rstrip())
        if "graph up" in lines[-1] or time.monotonic() > end:
            break
    assert any("graph up" in line for line in lines), "\n".join(lines[-40:])


def stopped_in_order(lines: list[str]) -> list[tuple[int, str]]:
    """The processes an `mts launch` says it stopped ("stopped NAME (exit N)"), in the order
    it stopped them: (index of the line in ``lines``, NAME)."""
    return [
        (i, m.group(1)) for i, line in enumerate(lines) if (m := re.search(r"stopped (\w+) \(exit", line))
    ]


def stop(proc: subprocess.Popen[bytes], sig: int = signal.SIGINT, timeout: float = 10.0) -> int:
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


@contextmanager
def processes(*procs: subprocess.Popen[bytes]) -> Iterator[tuple[subprocess.Popen[bytes], ...]]:
    try:
        yield procs
    finally:
        for p in procs:
            stop(p)


def wait_for(
    pred: Callable[[], bool], timeout: float, spin: Callable[[], None] | None = None, what: str = "condition"
) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if spin is not None:
            spin()
        else:
            time.sleep(0.01)
        if pred():
            return
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def cpu_seconds(pid: int) -> float:
    """CPU time (user + system, s) a process and its descendants have used so far (/proc);
    0 for a process that is gone."""
    total, stack = 0, [pid]
    while stack:
        p = stack.pop()
        try:
            fields = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()
            children = Path(f"/proc/{p}/task/{p}/children").read_text().split()
        except OSError:
            continue
        total += int(fields[11]) + int(fields[12])
        stack += [int(c) for c in children]
    return total / os.sysconf("SC_CLK_TCK")


@contextmanager
def probe_node(name: str, namespace: str = "/rig") -> Iterator[Any]:
    """rclpy initialised and one node for a test module to watch and drive the graph with;
    node destroyed and rclpy shut down afterwards."""
    import rclpy

    rclpy.init()
    node = rclpy.create_node(name, namespace=namespace)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.shutdown()
