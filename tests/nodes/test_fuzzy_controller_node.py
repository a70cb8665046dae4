"""fuzzy_controller as a real process over DDS: real-time, lockstep, service, stale input."""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.graph

rclpy = pytest.importorskip("rclpy")

from builtin_interfaces.msg import Time  # noqa: E402
from mts_nodes.framework import SAMPLE_QOS  # noqa: E402

from mts_interfaces.msg import ControllerState, RollerSpeeds, SheetState, SpeedCommand  # noqa: E402
from mts_interfaces.srv import SetTargetSpeed  # noqa: E402
from tests.graph import processes, start_node, wait_for  # noqa: E402


@pytest.fixture
def probe():
    rclpy.init()
    node = rclpy.create_node("probe", namespace="/rig")
    got: dict[str, list] = {"cmd": [], "state": []}
    node.create_subscription(SpeedCommand, "feed/speed_command", got["cmd"].append, SAMPLE_QOS)
    node.create_subscription(ControllerState, "controller/state", got["state"].append, SAMPLE_QOS)
    sheet = node.create_publisher(SheetState, "sheet/state", SAMPLE_QOS)
    rollers = node.create_publisher(RollerSpeeds, "rollers/surface_speeds", SAMPLE_QOS)
    yield node, got, sheet, rollers
    node.destroy_node()
    rclpy.shutdown()


def _spin(node):
    return lambda: rclpy.spin_once(node, timeout_sec=0.02)


def _sheet(stamp: Time, v: float, present: bool = True) -> SheetState:
    m = SheetState()
    m.header.stamp = stamp
    m.velocity = v
    m.sheet_present = present
    m.quality = 1.0
    return m


def _rollers(stamp: Time, driving: float, driven: float) -> RollerSpeeds:
    m = RollerSpeeds()
    m.header.stamp = stamp
    m.driving = driving
    m.driven = driven
    return m


@pytest.mark.realtime  # stale within the timeout, wall clock
def test_real_time_watchdog_stale_feedforward_then_trim_and_target_service(probe) -> None:
    node, got, sheet, rollers = probe
    with processes(start_node("fuzzy_controller", {"controller": "fuzzy2", "target_speed": 0.06})):
        # no sheet at all: the watchdog keeps the stepper fed with the feedforward, flagged stale
        wait_for(lambda: len(got["state"]) >= 2, 20.0, _spin(node), "watchdog commands")
        assert got["state"][-1].stale_input and got["cmd"][-1].speed == pytest.approx(0.06)
        # a slipping sheet (58 mm/s): the integrated trim raises the command above the target
        for _ in range(200):
            now = node.get_clock().now().to_msg()
            sheet.publish(_sheet(now, 0.058))
            _spin(node)()
        wait_for(
            lambda: got["state"] and not got["state"][-1].stale_input and got["state"][-1].trim > 0.0,
            10.0,
            _spin(node),
            "positive trim",
        )
        assert got["state"][-1].input_names == ["e", "a"]
        assert got["state"][-1].error == pytest.approx(0.002, abs=1e-9)
        cli = node.create_client(SetTargetSpeed, "fuzzy_controller/set_target_speed")
        assert cli.wait_for_service(timeout_sec=10.0)
        fut = cli.call_async(SetTargetSpeed.Request(speed=0.08))
        rclpy.spin_until_future_complete(node, fut, timeout_sec=10.0)
        assert fut.result().success and fut.result().previous == pytest.approx(0.06)
        fut = cli.call_async(SetTargetSpeed.Request(speed=5.0))
        rclpy.spin_until_future_complete(node, fut, timeout_sec=10.0)
        assert not fut.result().success and "outside" in fut.result().message


def test_lockstep_computes_once_per_paired_stamp_and_stamps_the_command(probe) -> None:
    node, got, sheet, rollers = probe
    with processes(start_node("fuzzy_controller", {"controller": "fuzzy4", "use_sim_time": True})):
        wait_for(
            lambda: (
                node.count_subscribers("sheet/state") > 0
                and node.count_subscribers("rollers/surface_speeds") > 0
            ),
            20.0,
            _spin(node),
            "controller subscriptions",
        )
        for k in range(1, 6):
            st = Time(sec=100, nanosec=2_000_000 * k)
            sheet.publish(_sheet(st, 0.059))
            rollers.publish(_rollers(st, 0.06, 0.0595))
        sheet.publish(_sheet(Time(sec=100, nanosec=2_000_000 * 6), 0.059))  # no rollers: no command
        wait_for(lambda: len(got["cmd"]) >= 5, 10.0, _spin(node), "five commands")
        end = node.get_clock().now().nanoseconds + 500_000_000
        while node.get_clock().now().nanoseconds < end:
            _spin(node)()
        assert [c.header.stamp.nanosec for c in got["cmd"]] == [2_000_000 * k for k in range(1, 6)]
        assert all(not s.stale_input for s in got["state"])
