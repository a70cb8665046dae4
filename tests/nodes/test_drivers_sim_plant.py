"""Sim backends with sim_plant, in lockstep: 60 mm/s commanded, encoder speed within 0.5 %."""

from __future__ import annotations

import importlib.util

import pytest

rclpy = pytest.importorskip("rclpy")
if importlib.util.find_spec("mts_nodes.sim_plant") is None:  # the node is optional in a core-only checkout
    pytest.skip("mts_nodes.sim_plant does not exist yet", allow_module_level=True)

from mts_nodes.framework import SAMPLE_QOS, stamp_to_sec  # noqa: E402

from mts_interfaces.msg import RollerSpeeds, SpeedCommand  # noqa: E402
from tests.graph import CORE_DATA, processes, start_node, wait_for  # noqa: E402

pytestmark = pytest.mark.graph


def test_commanded_60_mm_per_s_reads_back_within_half_a_percent_in_steady_state(tmp_path):
    sim = {"use_sim_time": True}
    plant = start_node("sim_plant", {"lockstep": True, "use_sim_time": False}, log=tmp_path / "plant.log")
    driver = start_node("stepper_driver", {**sim, "autostart": True}, log=tmp_path / "driver.log")
    reader = start_node("encoder_reader", {**sim, "autostart": True}, log=tmp_path / "reader.log")
    rclpy.init()
    node = rclpy.create_node("controller_stub", namespace="/rig")
    speeds: list[tuple[float, float, float]] = []
    pub = node.create_publisher(SpeedCommand, "feed/speed_command", SAMPLE_QOS)

    def answer(m: RollerSpeeds) -> None:
        # the controller's role in lockstep: answer each sample with a command of its stamp
        speeds.append((stamp_to_sec(m.header.stamp), m.driving, m.driven))
        c = SpeedCommand()
        c.header.stamp = m.header.stamp
        c.speed = 0.06
        pub.publish(c)

    node.create_subscription(RollerSpeeds, "rollers/surface_speeds", answer, SAMPLE_QOS)
    try:
        with processes(plant, driver, reader):
            wait_for(lambda: speeds and speeds[-1][0] >= 1.5, 60, lambda: rclpy.spin_once(node, timeout_sec=0.01),
                     "1.5 s of simulated time")  # fmt: skip
        steady = [v for t, v, _ in speeds if t >= 1.0]
        assert len(steady) > 200
        mean = sum(steady) / len(steady)
        worst = max(abs(v / 0.06 - 1) for v in steady)
        print(f"\nsteady state (t >= 1 s, {len(steady)} samples): mean {mean * 1000:.4f} mm/s "
              f"({(mean / 0.06 - 1) * 100:+.3f} %), worst sample {worst * 100:.3f} %")  # fmt: skip
        assert mean == pytest.approx(0.06, rel=0.005)
        assert worst < 0.005
    finally:
        node.destroy_node()
        rclpy.shutdown()


def test_an_impossible_step_rate_is_clamped_counted_and_sigint_still_stops_the_plant(tmp_path):
    """1e12 microsteps/s (finite, absurd) once cost the plant minutes per sample: 100 % CPU, no
    samples, SIGINT ignored. It is clamped to max_full_step_rate and counted."""
    import signal
    import time

    from diagnostic_msgs.msg import DiagnosticArray

    from mts_interfaces.msg import PlantTruth, StepperOutput

    plant = start_node("sim_plant", {"autofeed": True}, log=tmp_path / "plant.log")
    rclpy.init()
    node = rclpy.create_node("stepper_stub", namespace="/rig")
    truth: list[PlantTruth] = []
    diag: dict[str, str] = {}

    def on_diag(msg: DiagnosticArray) -> None:
        for s in msg.status:
            if s.name == "/rig/sim_plant":
                diag.update({v.key: v.value for v in s.values})

    node.create_subscription(PlantTruth, "sim/truth", truth.append, SAMPLE_QOS)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    pub = node.create_publisher(StepperOutput, "sim/stepper", SAMPLE_QOS)
    spin = lambda: rclpy.spin_once(node, timeout_sec=0.002)  # noqa: E731
    try:
        with processes(plant):
            wait_for(lambda: len(truth) > 10, 30, spin, "plant samples")
            end = time.monotonic() + 0.6
            while time.monotonic() < end:
                m = StepperOutput()
                m.header.stamp = m.command_stamp = node.get_clock().now().to_msg()
                m.step_rate, m.microsteps, m.enabled = 1e12, 16, True
                pub.publish(m)
                spin()
            n = len(truth)
            wait_for(lambda: len(truth) > n + 50, 5, spin, "samples while driven at 1e12 steps/s")
            wait_for(
                lambda: int(diag.get("dropped.step_rate_clamped", "0")) > 10, 5, spin, "the clamp counted"
            )
            fastest = max(abs(t.driving_roller_speed) for t in truth)
            limit = 7500.0 / 200 * 2 * 3.141592653589793 * 0.010  # m/s at max_full_step_rate
            print(f"\n1e12 steps/s: roller surface speed at most {fastest:.3f} m/s (limit {limit:.3f} m/s)")
            assert fastest <= 1.05 * limit
            t0 = time.monotonic()
            plant.send_signal(signal.SIGINT)
            assert plant.wait(5) == 0
            print(f"SIGINT answered in {(time.monotonic() - t0) * 1000:.0f} ms")
    finally:
        node.destroy_node()
        rclpy.shutdown()


def test_plant_yaml_values_hold_unless_a_parameter_is_set_explicitly(tmp_path):
    """Precedence: -p > plant.yaml > code defaults. The node's parameter defaults once
    overrode the file (grammage 0.120 kg/m^2 in the file, 0.080 used)."""
    import re

    from diagnostic_msgs.msg import DiagnosticArray
    from rcl_interfaces.srv import GetParameters

    src = (CORE_DATA / "plant.yaml").read_text()
    text = re.sub(r"grammage: 0\.080", "grammage: 0.120", src)
    text = re.sub(r"mu_driving: 0\.44", "mu_driving: 0.50", text)
    assert text != src
    cfg = tmp_path / "plant.yaml"
    cfg.write_text(text)
    rclpy.init()
    node = rclpy.create_node("config_probe", namespace="/cfg")
    seen: dict[str, dict[str, str]] = {}

    def on_diag(msg: DiagnosticArray) -> None:
        for s in msg.status:
            seen[s.name] = {v.key: v.value for v in s.values}

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    spin = lambda: rclpy.spin_once(node, timeout_sec=0.02)  # noqa: E731
    base = {"realtime": False, "config_file": str(cfg)}
    try:
        with processes(start_node("sim_plant", base, ns="/cfg", name="from_file"),
                       start_node("sim_plant", {**base, "grammage": 100.0}, ns="/cfg", name="explicit")):  # fmt: skip
            wait_for(lambda: "/cfg/from_file" in seen and "/cfg/explicit" in seen, 30, spin, "both plants")
            assert float(seen["/cfg/from_file"]["grammage"]) == pytest.approx(0.120)
            assert float(seen["/cfg/from_file"]["mu_driving"]) == pytest.approx(0.50)
            assert float(seen["/cfg/explicit"]["grammage"]) == pytest.approx(0.100)
            assert float(seen["/cfg/explicit"]["mu_driving"]) == pytest.approx(0.50)
            cli = node.create_client(GetParameters, "/cfg/from_file/get_parameters")
            assert cli.wait_for_service(timeout_sec=20)
            fut = cli.call_async(GetParameters.Request(names=["grammage", "mu_roller"]))
            rclpy.spin_until_future_complete(node, fut, timeout_sec=10)
            assert [v.double_value for v in fut.result().values] == pytest.approx([120.0, 0.50])
    finally:
        node.destroy_node()
        rclpy.shutdown()


def test_feed_sheet_is_refused_while_a_sheet_is_on_its_way_through_the_nip(tmp_path):
    from std_srvs.srv import Trigger

    rclpy.init()
    node = rclpy.create_node("feed_probe", namespace="/feed")
    try:
        with processes(start_node("sim_plant", {"realtime": False}, ns="/feed", log=tmp_path / "plant.log")):
            cli = node.create_client(Trigger, "/feed/sim/feed_sheet")
            assert cli.wait_for_service(timeout_sec=20)
            answers = []
            for _ in range(2):
                fut = cli.call_async(Trigger.Request())
                rclpy.spin_until_future_complete(node, fut, timeout_sec=10)
                answers.append(fut.result())
            assert answers[0].success, answers[0].message
            assert not answers[1].success and "sheet 1 is on its way to the nip" in answers[1].message
    finally:
        node.destroy_node()
        rclpy.shutdown()


@pytest.mark.realtime  # the plant's time against the wall clock across a pause
def test_a_descheduled_real_time_plant_catches_up_without_losing_time(tmp_path):
    """SIGSTOP the real-time plant for 0.3 s while it feeds a sheet at 60 mm/s: the next tick
    integrates the whole pause, so the sheet's position over the stamps keeps its speed across
    it (the step was once clamped to five periods: the stamps then jumped 0.3 s while the
    sheet moved 10 ms worth, a stop the estimator saw and the sheet never had)."""
    import signal
    import time

    from diagnostic_msgs.msg import DiagnosticArray

    from mts_interfaces.msg import PlantTruth, StepperOutput

    plant = start_node("sim_plant", {"autofeed": True}, ns="/pause", log=tmp_path / "plant.log")
    rclpy.init()
    node = rclpy.create_node("drive_stub", namespace="/pause")
    truth: list[tuple[float, float, float]] = []
    diag: dict[str, str] = {}

    def on_diag(msg: DiagnosticArray) -> None:
        for s in msg.status:
            if s.name == "/pause/sim_plant":
                diag.update({v.key: v.value for v in s.values})

    node.create_subscription(
        PlantTruth, "sim/truth",
        lambda m: truth.append((stamp_to_sec(m.header.stamp), m.sheet_position, m.sheet_velocity)), SAMPLE_QOS,
    )  # fmt: skip
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    pub = node.create_publisher(StepperOutput, "sim/stepper", SAMPLE_QOS)
    rate = 0.06 / (2 * 3.141592653589793 * 0.010) * 3200  # microsteps/s for 60 mm/s

    def drive() -> None:
        m = StepperOutput()
        m.header.stamp = m.command_stamp = node.get_clock().now().to_msg()
        m.step_rate, m.microsteps, m.enabled = rate, 16, True
        pub.publish(m)
        rclpy.spin_once(node, timeout_sec=0.002)

    try:
        with processes(plant):
            wait_for(lambda: bool(truth) and truth[-1][1] > 0.02 and truth[-1][2] > 0.05, 30, drive,
                     "the sheet in the nip at speed")  # fmt: skip
            plant.send_signal(signal.SIGSTOP)
            time.sleep(0.3)
            n = len(truth)
            plant.send_signal(signal.SIGCONT)
            wait_for(lambda: len(truth) > n + 50, 10, drive, "samples after the pause")
            wait_for(lambda: int(diag.get("late_ticks", "0")) >= 1, 5, drive, "the late tick reported")
        gaps = [(b[0] - a[0], a, b) for a, b in zip(truth, truth[1:], strict=False)]
        dt, a, b = max(gaps, key=lambda g: g[0])
        speed = (b[1] - a[1]) / dt
        print(f"\npause of {dt * 1000:.0f} ms between samples: the sheet moved at {speed * 1e3:.2f} mm/s "
              f"over it (truth {a[2] * 1e3:.2f} mm/s)")  # fmt: skip
        assert dt > 0.25
        assert speed == pytest.approx(a[2], rel=0.05)
    finally:
        node.destroy_node()
        rclpy.shutdown()
