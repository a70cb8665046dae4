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
import threading
import time

import pytest

rclpy = pytest.importorskip("rclpy")

from mts_nodes.framework import LATCHED_QOS, stamp_to_sec  # noqa: E402
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from std_msgs.msg import Bool  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from mts_interfaces.msg import PlantTruth, SpeedCommand  # noqa: E402
from tests.graph import read_until_graph_up  # noqa: E402

pytestmark = [pytest.mark.graph, pytest.mark.realtime]

EARLY = 0.12  # m past the nip: with 0.294 m of sheet, 2.9 s of feeding at 60 mm/s remain


def _steal() -> float:
    """CPU time the hypervisor took from this VM's cores since boot, s (/proc/stat, steal)."""
    with open("/proc/stat") as f:
        fields = f.readline().split()
    return int(fields[8]) / os.sysconf("SC_CLK_TCK") if len(fields) > 8 else 0.0


def test_a_driver_paused_with_the_sheet_in_the_nip_leaves_no_wound_up_command() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "mts_bringup.cli", "launch", "sim", "controller:=fuzzy4"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=os.environ.copy(), start_new_session=True,
    )  # fmt: skip
    lines: list[str] = []
    rclpy.init()
    try:
        read_until_graph_up(proc, lines, 60.0)
        # and the rest, as it comes: the supervisor's own account of a late cut ("no heartbeat
        # ... for N ms": about 150 if it cut in time and the cut came late, about the pause if
        # it could not run), and a pipe nobody reads would block the graph once full
        threading.Thread(target=lambda: lines.extend(
            raw.decode("utf-8", "replace").rstrip() for raw in iter(proc.stdout.readline, b"")),  # type: ignore[union-attr]
            daemon=True).start()  # fmt: skip
        driver = next(
            int(m.group(1))
            for line in lines
            if (m := re.search(r"started stepper_driver \(pid (\d+)\)", line))
        )
        node = rclpy.create_node("paused_driver_probe", namespace="/rig")
        cmds: list[tuple[float, float]] = []  # (stamp s: the sample the command answers, speed m/s)
        truth: list[tuple[float, PlantTruth]] = []  # (stamp s, truth)
        # every sample, reliably, and judged by the plant's own stamps (the system clock in real
        # time), not by when this probe got it: on 2 cores the probe can be starved for 0.3 s
        # while the paused driver's peers retry to it (a window of arrival times then held
        # nothing, and a best-effort queue dropped what came meanwhile)
        every = QoSProfile(
            depth=5000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
        )
        node.create_subscription(SpeedCommand, "feed/speed_command",
                                 lambda m: cmds.append((stamp_to_sec(m.header.stamp), m.speed)), every)  # fmt: skip
        node.create_subscription(
            PlantTruth, "sim/truth", lambda m: truth.append((stamp_to_sec(m.header.stamp), m)), every
        )
        # what the supervisor told the plant's power stage, and when (this node's clock): a
        # failure then says whether the cut was not sent or not obeyed
        stage: list[tuple[float, bool]] = []
        node.create_subscription(Bool, "sim/power_stage", lambda m: stage.append((now(), bool(m.data))),
                                 LATCHED_QOS)  # fmt: skip
        feed = node.create_client(Trigger, "sim/feed_sheet")

        def now() -> float:
            return float(node.get_clock().now().nanoseconds) * 1e-9

        def spin(seconds: float) -> None:
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.01)

        def in_control() -> bool:
            """The sheet early in the nip (2.5 s of feeding left at least), driven near its
            target on commands: 1.5 s in control and the 1 s pause fit before its tail."""
            if not (cmds and truth):
                return False
            t = truth[-1][1]
            return bool(t.sheet_in_nip and t.sheet_velocity > 0.055 and t.sheet_position < EARLY)

        # the sheet fed at start may be too far through when this probe is up: feed until one
        # is early in the nip (refused while one is in the nip or on its way)
        assert feed.wait_for_service(timeout_sec=30.0), "no sim/feed_sheet"
        end = time.monotonic() + 60
        answers = []
        while not in_control() and time.monotonic() < end:
            if not truth or not truth[-1][1].sheet_in_nip:
                fut = feed.call_async(Trigger.Request())
                rclpy.spin_until_future_complete(node, fut, timeout_sec=10.0)
                answers.append(fut.result() if fut.done() else "unanswered")
            spin(0.2)
        last = truth[-1][1] if truth else None
        assert in_control(), (
            f"the loop never drove a sheet early in the nip: {len(cmds)} commands, {len(truth)} truth samples, "
            f"feed_sheet answers {answers[-3:]}, the last truth {last}"
        )
        spin(1.5)  # in control
        t_stop, steal0 = now(), _steal()
        os.kill(driver, signal.SIGSTOP)
        try:
            spin(1.0)
        finally:
            os.kill(driver, signal.SIGCONT)
        t_cont, stolen = now(), _steal() - steal0
        spin(2.0)
        t_end, give_up = now(), time.monotonic() + 10.0
        while (not truth or truth[-1][0] < t_end) and time.monotonic() < give_up:
            spin(0.05)  # what a starved probe has still to take, up to now
        before = [c for t, c in cmds if t_stop - 0.5 < t < t_stop]
        assert [m for t, m in truth if t_stop - 0.01 < t < t_stop][-1].sheet_in_nip, (
            "the sheet left the nip before the pause"
        )
        ref = sum(before) / len(before)
        after = [c for t, c in cmds if t > t_cont]
        paused = [m for t, m in truth if t_stop + 0.5 < t < t_cont]
        resumed = [m for t, m in truth if t > t_cont]
        jump = max(after) / ref - 1.0
        print(f"driver paused 1 s: command {ref:.5f} m/s before, at most {max(after):.5f} after ({jump * 100:+.1f} %); "
              f"sheet at most {max(m.sheet_velocity for m in resumed) * 1e3:.1f} mm/s after; "
              f"{len(paused)} samples in the last 0.5 s of the pause")  # fmt: skip
        stamps = [t for t, _ in truth if t_stop < t < t_cont]
        gap = max((b - a for a, b in zip(stamps, stamps[1:], strict=False)), default=t_cont - t_stop)
        assert len(paused) > 100, (
            f"the plant sent {len(paused)} samples in the last 0.5 s of the pause (250 at 500 Hz); "
            f"{len(stamps)} in the whole pause, the longest gap between their stamps {gap:.3f} s; "
            f"the host stole {stolen:.2f} s of CPU time during the pause"
        )
        assert max(m.driving_roller_speed for m in paused) < 0.01, (
            f"the drive was not cut while paused: the driving roller at up to "
            f"{max(m.driving_roller_speed for m in paused) * 1e3:.1f} mm/s 0.5-1 s into the pause; "
            f"sim/power_stage heard (s from the pause, on): {[(round(t - t_stop, 3), on) for t, on in stage]}; "
            f"the supervisor said {[x for x in lines if '[power_stage]' in x][-4:]}; "
            f"the host stole {stolen:.2f} s of CPU time during the pause"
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
