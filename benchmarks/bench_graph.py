"""Benchmark of the whole simulated graph (issue 8), every node its own process.

1. Real time, 500 Hz control, recorder running: the latency from a plant device sample
   (its header stamp, taken when the plant publishes it) to the stepper output that answers
   it (``command_stamp`` carries the sample's stamp through estimator, controller and
   driver), measured where the plant sees it: p50, p99, max. Goal: p99 <= 3 ms.
2. Lockstep at 200 Hz control: simulated seconds per wall second (real-time factor) of the
   full graph. Goal: >= 5x.

    ./mts run-bench  (or)  python benchmarks/bench_graph.py [--seconds 20]
"""

from __future__ import annotations

import argparse
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from mts_bringup.graph import load_graph
from mts_bringup.runner import Runner


def latency(seconds: float, record: bool) -> np.ndarray:
    from mts_nodes.common import SAMPLE_QOS

    from mts_interfaces.msg import StepperOutput

    with tempfile.TemporaryDirectory() as tmp:
        args = {
            "lockstep": "false",
            "sample_period": "0.002",
            "record": "true" if record else "false",
            "bag": str(Path(tmp) / "bag"),
            "controller": "fuzzy4",
        }
        graph = load_graph("sim", args)
        lat: list[float] = []
        seen: set[int] = set()
        lock = threading.Lock()
        log = open(Path(tmp) / "log.txt", "w")  # noqa: SIM115
        runner = Runner(graph, out=log)
        try:
            runner.start()
            clock = runner.node.get_clock()

            def on_out(msg: StepperOutput) -> None:
                now = clock.now().nanoseconds
                cs = msg.command_stamp.sec * 1_000_000_000 + msg.command_stamp.nanosec
                with lock:
                    # the driver repeats its output on its own timer: count the first answer only
                    if cs > 0 and cs not in seen:
                        seen.add(cs)
                        lat.append((now - cs) * 1e-9)

            runner.node.create_subscription(StepperOutput, "/rig/sim/stepper", on_out, SAMPLE_QOS)
            time.sleep(2.0)  # let discovery settle and the sheet get under the sensors
            with lock:
                lat.clear()
            end = time.monotonic() + seconds
            runner.run(lambda: time.monotonic() > end)
        finally:
            runner.shutdown()
            log.close()
    return np.array(lat)


def lockstep_rtf(seconds: float, period: float) -> float:
    from mts_nodes.common import SAMPLE_QOS
    from rosgraph_msgs.msg import Clock

    with tempfile.TemporaryDirectory() as tmp:
        args = {"lockstep": "true", "sample_period": str(period), "controller": "fuzzy4"}
        graph = load_graph("sim", args)
        log = open(Path(tmp) / "log.txt", "w")  # noqa: SIM115
        runner = Runner(graph, out=log)
        sim = [0.0]
        try:
            runner.start()

            def on_clock(msg: Clock) -> None:
                sim[0] = msg.clock.sec + 1e-9 * msg.clock.nanosec

            runner.node.create_subscription(Clock, "/clock", on_clock, SAMPLE_QOS)
            end = time.monotonic() + 3.0
            runner.run(lambda: time.monotonic() > end or sim[0] > 0.05)
            s0, w0 = sim[0], time.monotonic()
            end = w0 + seconds
            runner.run(lambda: time.monotonic() > end)
            s1, w1 = sim[0], time.monotonic()
        finally:
            runner.shutdown()
            log.close()
    return (s1 - s0) / (w1 - w0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, default=10.0, help="measurement time of each part, s")
    ns = p.parse_args()
    lat = latency(ns.seconds, record=True)
    if lat.size:
        p50, p99 = np.percentile(lat, [50, 99]) * 1e3
        print(
            f"real time 500 Hz, recorder on: sample->stepper latency over {lat.size} samples: "
            f"p50 {p50:.2f} ms, p99 {p99:.2f} ms, max {lat.max() * 1e3:.2f} ms "
            f"(goal p99 <= 3 ms: {p99 / 3.0:.2f} of the budget)"
        )
    else:
        print("real time: no answered samples seen")
    rtf = lockstep_rtf(ns.seconds, 0.005)
    print(f"lockstep 200 Hz: real-time factor {rtf:.2f}x (goal >= 5x: {rtf / 5.0:.2f} of the goal)")


if __name__ == "__main__":
    main()
