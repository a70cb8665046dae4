"""A recorder that dies under `mts launch sim record:=true` ends the run, motor first (issue 26,
item 9). Before, the death was one log line and the graph ran on unrecorded for minutes."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from tests.graph import read_until_graph_up, stopped_in_order  # noqa: E402

pytestmark = pytest.mark.graph
WS = Path(__file__).resolve().parents[2]


def test_a_recorder_killed_under_mts_launch_ends_the_run_motor_first_with_exit_1(tmp_path: Path) -> None:
    cmd = [str(WS / "mts"), "launch", "sim", "record:=true", f"bag:={tmp_path / 'bag'}", "lockstep:=false"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    lines: list[str] = []
    try:
        read_until_graph_up(proc, lines, 60.0)
        pids = [
            int(m.group(1)) for line in lines if (m := re.search(r"started bag_recorder \(pid (\d+)\)", line))
        ]
        assert pids, "\n".join(lines[-40:])
        recorder = pids[-1]
        time.sleep(2.0)  # the loop running, the recorder writing
        t_kill = time.monotonic()
        os.kill(recorder, signal.SIGKILL)
        out, _ = proc.communicate(timeout=60)
        took = time.monotonic() - t_kill
        lines += out.decode("utf-8", "replace").splitlines()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    text = "\n".join(lines)
    print(f"recorder SIGKILL -> mts launch exited {proc.returncode} after {took:.1f} s")
    assert proc.returncode == 1, text[-3000:]
    assert "bag_recorder exited with -9" in text and "the run ended (motor first)" in text, text[-3000:]
    stops = [name for _, name in stopped_in_order(lines)]
    assert stops and stops[0] == "stepper_driver", f"the motor did not stop first: {stops}"
    # (13.6 s on a quiet machine: each node is stopped in turn, the motor first; the bound is
    # for a loaded one)
    assert took < 45.0, f"the run ended {took:.1f} s after the recorder died"
