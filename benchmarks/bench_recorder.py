"""Sustained loss-free record rate of bag_recorder for small messages, and its CPU.

For each offered rate, a publisher process sends std_msgs/Float64 on /bench (RELIABLE,
KEEP_LAST 1000) for DURATION seconds; bag_recorder (its own process, as deployed) records
it; after a clean stop the bag is counted. Printed per rate: offered, published, recorded,
recorded/published, the recorder's CPU (user+system seconds per wall second over the
publishing window, 1.0 = one full core) and the core writer's own cost for comparison.

    python benchmarks/bench_recorder.py [--rates 5000 10000 20000 30000] [--duration 5]

Goal: at least 20,000 messages/s recorded without loss on one core.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

WS = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(WS))

PUBLISHER = textwrap.dedent(
    """
    import sys, time
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
    from std_msgs.msg import Float64
    rate, duration = float(sys.argv[1]), float(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node("bench_pub")
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(Float64, "/bench", qos)
    t0 = time.monotonic()
    while pub.get_subscription_count() == 0 and time.monotonic() - t0 < 20:
        time.sleep(0.05)
    time.sleep(0.5)
    print("start", flush=True)
    msg = Float64()
    n = 0
    start = time.monotonic()
    batch = max(1, int(rate / 1000))
    while True:
        now = time.monotonic() - start
        if now >= duration:
            break
        due = int(now * rate) + batch
        while n < due:
            msg.data = float(n)
            pub.publish(msg)
            n += 1
        time.sleep(0.0005)
    elapsed = time.monotonic() - start
    time.sleep(1.0)
    print(f"published {n} {elapsed:.3f}", flush=True)
    node.destroy_node()
    rclpy.shutdown()
    """
)


def run_rate(rate: float, duration: float, tmp: Path) -> tuple[int, int, float, float]:
    from mts_core.bag.reader import open_bag

    from tests.graph import cpu_seconds, start_node, stop

    out = tmp / f"bag_{int(rate)}"
    rec = start_node(
        "bag_recorder", {"output": str(out), "topics": ["/bench"], "discovery_period": 0.1}, ns="/"
    )
    pub = subprocess.Popen(
        [sys.executable, "-c", PUBLISHER, str(rate), str(duration)],
        stdout=subprocess.PIPE,
        text=True,
        env=os.environ.copy(),
    )
    assert pub.stdout is not None
    line = pub.stdout.readline()
    if not line.startswith("start"):
        stop(rec)
        raise RuntimeError(f"publisher did not start: {line!r}")
    c0, w0 = cpu_seconds(rec.pid), time.monotonic()
    line = pub.stdout.readline()
    c1, w1 = cpu_seconds(rec.pid), time.monotonic()
    pub.wait(30)
    published, elapsed = int(line.split()[1]), float(line.split()[2])
    stop(rec, signal.SIGINT, timeout=60)
    recorded = open_bag(out).info().message_count
    return published, recorded, elapsed, (c1 - c0) / (w1 - w0)


def writer_cost(n: int = 200_000) -> float:
    """Core BagWriter alone: seconds of CPU per message for 8-byte payloads."""
    from mts_core.bag.writer import BagWriter

    with tempfile.TemporaryDirectory() as d:
        w = BagWriter(Path(d) / "w")
        w.add_topic("/bench", "std_msgs/msg/Float64")
        data = b"\x00\x01\x00\x00" + bytes(8)
        t0 = time.process_time()
        for i in range(n):
            w.write("/bench", i, i, data)
        w.close()
        return (time.process_time() - t0) / n


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--rates",
        type=float,
        nargs="+",
        default=[5000, 10000, 20000, 30000],
        help="offered rates, messages/s",
    )
    ap.add_argument("--duration", type=float, default=5.0, help="publishing time per rate, s")
    a = ap.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(150, 230)))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    per_msg = writer_cost()
    print(f"core BagWriter alone: {per_msg * 1e6:.2f} us CPU per message = {1 / per_msg:,.0f} msg/s per core")
    print(
        f"{'offered/s':>10} {'published':>10} {'pub rate/s':>11} {'recorded':>9} {'rec/pub':>8} {'recorder CPU':>13}"
    )
    best = 0.0
    with tempfile.TemporaryDirectory() as d:
        for rate in a.rates:
            published, recorded, elapsed, cpu = run_rate(rate, a.duration, Path(d))
            ratio = recorded / published if published else 0.0
            if recorded == published:
                best = max(best, published / elapsed)
            print(
                f"{rate:>10,.0f} {published:>10,} {published / elapsed:>11,.0f} {recorded:>9,} {ratio:>8.4f} "
                f"{cpu:>12.2f}c"
            )
    print(f"sustained loss-free record rate: {best:,.0f} msg/s (goal 20,000 msg/s, ratio {best / 20000:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
