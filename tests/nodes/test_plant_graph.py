"""sim_plant as a real process in lockstep, driven by an in-test stepper stub over DDS:
the sheet is fed, and two runs with the same seed publish identical truth."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from mts_nodes.framework import SAMPLE_QOS, stamp_to_sec  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from mts_interfaces.msg import EncoderCounts, LineEdgeArray, PlantTruth, StepperOutput  # noqa: E402
from tests.graph import processes, start_node, wait_for  # noqa: E402

pytestmark = pytest.mark.graph

SPEED = 0.06  # m/s
STEP_RATE = SPEED / (2 * math.pi * 0.010) * 200 * 16  # microsteps/s
SIM_TIME = 0.8  # s of simulated time per run


def run_lockstep(tmp_path: Path, tag: str, seed: int) -> dict[str, list]:
    """Start sim_plant (lockstep, autofeed), answer every sample with 60 mm/s, record."""
    plant = start_node(
        "sim_plant",
        {"lockstep": True, "autofeed": True, "seed": seed, "normal_force": 0.7},
        log=tmp_path / f"plant_{tag}.log",
    )
    node = rclpy.create_node(f"stepper_stub_{tag}", namespace="/rig")
    got: dict[str, list] = {"truth": [], "clock": [], "encoders": [], "edges": []}
    pub = node.create_publisher(StepperOutput, "sim/stepper", SAMPLE_QOS)

    def answer(stamp) -> None:  # noqa: ANN001
        out = StepperOutput()
        out.header.stamp = stamp
        out.command_stamp = stamp
        out.step_rate = STEP_RATE
        out.microsteps = 16
        out.enabled = True
        pub.publish(out)

    def on_truth(m: PlantTruth) -> None:
        t = stamp_to_sec(m.header.stamp)
        got["truth"].append((t, m.sheet_id, m.sheet_in_nip, m.sheet_position, m.sheet_velocity,
                             m.driving_roller_speed, m.driven_roller_speed, m.slip, m.friction_driving))  # fmt: skip
        answer(m.header.stamp)

    node.create_subscription(PlantTruth, "sim/truth", on_truth, SAMPLE_QOS)
    node.create_subscription(
        Clock, "/clock", lambda m: got["clock"].append(stamp_to_sec(m.clock)), SAMPLE_QOS
    )
    node.create_subscription(
        EncoderCounts, "sim/encoders", lambda m: got["encoders"].append(tuple(m.count)), SAMPLE_QOS
    )
    node.create_subscription(
        LineEdgeArray, "sim/line_edges", lambda m: got["edges"].append(len(m.edges)), SAMPLE_QOS
    )
    try:
        with processes(plant):
            # the plant waits for the first StepperOutput: offer one until it starts
            def spin() -> None:
                if not got["truth"]:
                    answer(node.get_clock().now().to_msg().__class__())
                rclpy.spin_once(node, timeout_sec=0.02)

            n = int(round(SIM_TIME / 0.002))
            wait_for(lambda: min(len(got[k]) for k in got) >= n, 60, spin,
                     f"{SIM_TIME} s of simulated time on every topic")  # fmt: skip
    finally:
        node.destroy_node()
    return got


def test_lockstep_feeds_the_sheet_and_is_deterministic(tmp_path: Path) -> None:
    rclpy.init()
    try:
        a = run_lockstep(tmp_path, "a", seed=3)
        b = run_lockstep(tmp_path, "b", seed=3)
    finally:
        rclpy.try_shutdown()
    n = int(round(SIM_TIME / 0.002))
    ta, tb = a["truth"][:n], b["truth"][:n]
    assert len(ta) == len(tb) == n
    # one sample per period, no gaps: stamps are k * 2 ms
    assert [round(t[0] / 0.002) for t in ta] == list(range(1, n + 1))
    last = ta[-1]
    assert last[1] == 1 and last[2]  # sheet 1 fed and in the nip
    assert last[3] > 0.03  # m, leading edge well past the nip after 0.8 s at ~60 mm/s
    assert last[4] == pytest.approx(SPEED, rel=0.06)  # sheet speed: roller speed minus a few % slip
    assert 0.0 < last[7] < 0.06 * SPEED  # slip: positive, a few percent
    assert ta == tb  # same seed, same truth, bit for bit
    assert a["encoders"][:n] == b["encoders"][:n]
    assert a["clock"][:n] == [t[0] for t in ta]  # /clock = t_k, before each sample
    assert len(a["edges"]) >= n  # sim/line_edges every sample, even empty
