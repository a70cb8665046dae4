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


@pytest.mark.realtime  # the keepalives' cadence is a wall-clock budget: run alone
def test_a_paused_estimators_backlog_never_stamps_a_command_before_the_last_one(probe) -> None:
    """Issue 26, item 12: an estimator paused (SIGSTOP) for 0.3-1 s delivers its backlog of
    sheet/states late; meanwhile the controller's keepalives, stamped now, fed the driver.
    Answering the backlog with commands stamped with its old stamps made the driver drop them
    as "backwards" (116 of 196) and its watchdog stop the motor with the sheet in the nip.
    Here the probe is the estimator: 0.4 s of samples held back and then delivered at once,
    then fresh ones. The commands' stamps never go backwards, the pause is bridged by
    keepalives, and control resumes on the fresh samples."""
    import time

    node, got, sheet, rollers = probe
    sec = lambda t: t.sec + t.nanosec * 1e-9  # noqa: E731

    def run_for(seconds: float, deliver: bool, held: list[Time]) -> None:
        """The estimator's 500 Hz, paced, and the probe drained between samples. (Unpaced, the
        probe published at its loop rate, several kHz, and took one message a loop while the
        controller answered each sample with two: its queue overflowed, and commands it lost
        looked like gaps in the controller's cadence, which is what failed on a loaded CI.)"""
        tick = time.monotonic()
        end = tick + seconds
        while tick < end:
            now = node.get_clock().now().to_msg()
            rollers.publish(_rollers(now, 0.06, 0.058))
            if deliver:
                sheet.publish(_sheet(now, 0.058))
            else:
                held.append(now)
            tick += 0.002
            while (left := tick - time.monotonic()) > 0:
                rclpy.spin_once(node, timeout_sec=left)

    with processes(start_node("fuzzy_controller", {"controller": "fuzzy2", "target_speed": 0.06})):
        wait_for(lambda: len(got["cmd"]) >= 2, 20.0, _spin(node), "keepalive commands")
        run_for(0.5, True, [])
        wait_for(lambda: any(not s.stale_input for s in got["state"]), 10.0, _spin(node), "control")
        held: list[Time] = []
        run_for(0.4, False, held)  # paused: sampled, not delivered
        for st in held:  # resumed: the backlog at once
            sheet.publish(_sheet(st, 0.058))
        n_resume = len(got["cmd"])
        run_for(0.5, True, [])
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.01)
    stamps = [sec(c.header.stamp) for c in got["cmd"]]
    dropped, newest = 0, float("-inf")
    for t in stamps:  # what the driver's InputGate drops as "backwards"
        if t < newest:
            dropped += 1
        newest = max(newest, t)
    assert dropped == 0, f"{dropped} of {len(stamps)} commands stamped before one already sent"
    # the pause bridged: no gap between the commands' stamps the driver's 100 ms watchdog trips on
    during = [t for t in stamps if sec(held[0]) - 0.05 < t < sec(held[-1]) + 0.05]
    gaps = [b - a for a, b in zip(during, during[1:], strict=False)]
    worst = max(range(len(gaps)), key=gaps.__getitem__, default=0)
    assert len(during) > 5 and max(gaps) < 0.1, (
        f"{len(during)} commands, largest gap {max(gaps, default=0):.3f} s, from "
        f"{during[worst] - sec(held[0]):+.3f} s after the pause began (it lasted "
        f"{sec(held[-1]) - sec(held[0]):.3f} s)"
    )
    fresh = [s for s in got["state"][n_resume:] if not s.stale_input]
    assert fresh, "control never resumed on the fresh samples"


def test_a_parameter_change_keeps_the_target_in_force(probe) -> None:
    """A scenario's target change (target_step: 60 -> 90 mm/s at 2.5 s) sets the target in
    force; a later change of another parameter (kp) reconfigures the law and keeps that
    target, not the target_speed parameter's start-up value (it put the target back before)."""
    import time

    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    node, got, sheet, rollers = probe
    with processes(start_node("fuzzy_controller", {"controller": "pi", "target_speed": 0.06,
                                                   "scenario": "target_step"})):  # fmt: skip
        wait_for(lambda: len(got["state"]) >= 2, 20.0, _spin(node), "watchdog commands")
        end = time.monotonic() + 2.8  # the timeline counts from the first sample (real time)
        while time.monotonic() < end:
            sheet.publish(_sheet(node.get_clock().now().to_msg(), 0.06))
            _spin(node)()
        wait_for(
            lambda: got["state"][-1].target_speed == pytest.approx(0.09), 10.0, _spin(node), "target 0.09"
        )
        params = node.create_client(SetParameters, "fuzzy_controller/set_parameters")
        assert params.wait_for_service(timeout_sec=10.0)
        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=0.7)
        fut = params.call_async(SetParameters.Request(parameters=[Parameter(name="kp", value=value)]))
        rclpy.spin_until_future_complete(node, fut, timeout_sec=10.0)
        assert fut.result().results[0].successful, fut.result().results[0].reason
        n = len(got["state"])
        wait_for(lambda: len(got["state"]) >= n + 5, 10.0, _spin(node), "states after the change")
        assert got["state"][-1].target_speed == pytest.approx(0.09)


def test_lockstep_reads_the_nip_force_of_the_step_before_and_says_when_there_is_none(probe) -> None:
    """force_feedforward: a nip/force reading reaches the law only from a step after the one it
    came with (a conversion within a sample's own period may arrive before or after its sheet
    state: here it arrives first, and is still not read), and while no reading is fresh the
    slip map is read at slip_map_force and /diagnostics says so (a rig's load cells down must
    not pass unseen)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped
    from mts_core.control.slipmap import SlipMap
    from mts_core.data import data_file

    node, got, sheet, rollers = probe
    force = node.create_publisher(WrenchStamped, "nip/force", SAMPLE_QOS)
    diags: list = []
    node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 10)
    params = {"controller": "fuzzy4", "use_sim_time": True, "slip_feedforward": True, "force_feedforward": True,
              "slip_map_force": 0.2, "target_speed": 0.12}  # fmt: skip

    def settle() -> None:  # everything published so far delivered and handled
        end = node.get_clock().now().nanoseconds + 300_000_000
        while node.get_clock().now().nanoseconds < end:
            _spin(node)()

    def reading(nanosec: int, newtons: float) -> None:
        m = WrenchStamped()
        m.header.stamp = Time(sec=100, nanosec=nanosec)
        m.wrench.force.z = newtons
        force.publish(m)
        settle()

    def step(nanosec: int, n: int) -> None:
        st = Time(sec=100, nanosec=nanosec)
        sheet.publish(_sheet(st, 0.12))
        rollers.publish(_rollers(st, 0.13, 0.118))
        wait_for(lambda: len(got["state"]) >= n, 10.0, _spin(node), f"command {n}")

    with processes(start_node("fuzzy_controller", params)):
        wait_for(lambda: node.count_subscribers("nip/force") > 0 and node.count_subscribers("sheet/state") > 0,
                 20.0, _spin(node), "controller subscriptions")  # fmt: skip
        m = SlipMap.load(data_file("slip_map.csv"))
        step(2_000_000, 1)
        reading(1_000_000, 0.16)  # within step 1's period
        reading(3_000_000, 0.24)  # within step 2's: in before step 2's sheet state, not read by it
        step(4_000_000, 2)
        step(6_000_000, 3)
        feedforward = [s.feedforward for s in got["state"]]
        assert feedforward[0] == pytest.approx(m.roller_speed(0.2, 0.12), rel=1e-12)
        assert feedforward[1] == pytest.approx(m.roller_speed_at_force(0.2, 0.16, 0.12), rel=1e-12)
        assert feedforward[2] == pytest.approx(m.roller_speed_at_force(0.2, 0.24, 0.12), rel=1e-12)
        # 0.4 s on with no new reading (force_timeout 0.25 s): the setting again, and a warning
        step(400_000_000, 4)
        assert got["state"][3].feedforward == pytest.approx(m.roller_speed(0.2, 0.12), rel=1e-12)

        def warned() -> bool:  # the first step (no step before it) and the stale one, counted
            return any(
                "no nip/force reading" in s.message
                and {kv.key: kv.value for kv in s.values}.get("force_missing_steps") == "2"
                for a in diags
                for s in a.status
            )

        wait_for(warned, 10.0, _spin(node), "the force's warning on /diagnostics")
