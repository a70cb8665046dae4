"""A stepper driver paused (SIGSTOP) for 1 s with the sheet in the nip, under `mts launch sim`
(issue 26, item 12): the power-stage supervisor cuts the drive within 200 ms, the sheet
coasts to a stop, and the controller, seeing the driving roller far from its command, learns
nothing from the growing error: on SIGCONT the command is what it was. Before, it had wound
up and the command jumped +22 % (0.0615 -> 0.0752 m/s; the sheet then ran at 72.7 mm/s)."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from mts_interfaces.msg import PlantTruth, SpeedCommand  # noqa: E402
from tests.graph import read_until_graph_up  # noqa: E402

pytestmark = [pytest.mark.graph, pytest.mark.realtime]


def test_a_driver_paused_with_the_sheet_in_the_nip_leaves_no_wound_up_command() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "mts_bringup.cli", "launch", "sim", "controller:=fuzzy4"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=os.environ.copy(), start_new_session=True,
    )  # fmt: skip
    lines: list[str] = []
    rclpy.init()
    try:
        read_until_graph_up(proc, lines, 60.0)
        driver = next(
            int(m.group(1))
            for line in lines
            if (m := re.search(r"started stepper_driver \(pid (\d+)\)", line))
        )
        node = rclpy.create_node("paused_driver_probe", namespace="/rig")
        cmds: list[tuple[float, float]] = []
        truth: list[tuple[float, PlantTruth]] = []
        # best effort, a short queue: the probe samples the newest messages (with the graph's
        # reliable 2000-deep queues it could fall seconds behind the two 500 Hz topics)
        fresh = QoSProfile(
            depth=10, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST
        )
        node.create_subscription(SpeedCommand, "feed/speed_command", lambda m: cmds.append((time.monotonic(), m.speed)),
                                 fresh)  # fmt: skip
        node.create_subscription(
            PlantTruth, "sim/truth", lambda m: truth.append((time.monotonic(), m)), fresh
        )
        feed = node.create_client(Trigger, "sim/feed_sheet")

        def spin(seconds: float) -> None:
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.01)

        def in_control() -> bool:  # the sheet in the nip, driven near its target on commands
            return bool(cmds and truth and truth[-1][1].sheet_in_nip and truth[-1][1].sheet_velocity > 0.055)

        # the sheet fed at start may be through before this probe is up on a loaded machine:
        # feed one now (refused while one is in the nip or on its way: then that one)
        assert feed.wait_for_service(timeout_sec=30.0), "no sim/feed_sheet"
        fut = feed.call_async(Trigger.Request())
        rclpy.spin_until_future_complete(node, fut, timeout_sec=10.0)
        end = time.monotonic() + 60
        while not in_control() and time.monotonic() < end:
            spin(0.05)
        last = truth[-1][1] if truth else None
        assert in_control(), (
            f"the loop never drove the sheet in the nip: {len(cmds)} commands, {len(truth)} truth samples, "
            f"feed_sheet {fut.result() if fut.done() else 'unanswered'}, the last truth {last}"
        )
        spin(1.5)  # in control
        assert truth[-1][1].sheet_in_nip, "the sheet left the nip before the pause"
        before = [c for _, c in cmds[-250:]]
        ref = sum(before) / len(before)
        t_stop = time.monotonic()
        os.kill(driver, signal.SIGSTOP)
        try:
            spin(1.0)
        finally:
            os.kill(driver, signal.SIGCONT)
        t_cont = time.monotonic()
        spin(2.0)
        after = [c for t, c in cmds if t > t_cont]
        paused = [m for t, m in truth if t_stop + 0.5 < t < t_cont]
        resumed = [m for t, m in truth if t > t_cont]
        jump = max(after) / ref - 1.0
        print(f"driver paused 1 s: command {ref:.5f} m/s before, at most {max(after):.5f} after ({jump * 100:+.1f} %); "
              f"sheet at most {max(m.sheet_velocity for m in resumed) * 1e3:.1f} mm/s after")  # fmt: skip
        assert paused and max(m.driving_roller_speed for m in paused) < 0.01, (
            "the drive was not cut while paused"
        )
        assert jump < 0.05, f"the command jumped {jump * 100:+.1f} % after the pause"
        assert max(m.sheet_velocity for m in resumed) < 0.063
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
