"""Sim backends with sim_plant, in lockstep: 60 mm/s commanded, encoder speed within 0.5 %."""

from __future__ import annotations

import importlib.util

import pytest

rclpy = pytest.importorskip("rclpy")
if importlib.util.find_spec("mts_nodes.sim_plant") is None:  # written in parallel (issue 3)
    pytest.skip("mts_nodes.sim_plant does not exist yet", allow_module_level=True)

from mts_nodes.common import SAMPLE_QOS, stamp_to_sec  # noqa: E402

from mts_interfaces.msg import RollerSpeeds, SpeedCommand  # noqa: E402
from tests.graph import processes, start_node, wait_for  # noqa: E402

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
