"""Benchmark of the Foxglove live-view bridge: its CPU while a client watches a 500 Hz graph.

Six topics of mts_interfaces/SheetState at ``--rate`` Hz each are published from this
process; the bridge runs as its own process (``mts_nodes foxglove_bridge``); the Node.js
client of the tests (``tests/js_ws/client.js``, Foxglove's own npm packages) subscribes to
all six and decodes every message. Printed: the bridge's CPU with no client (the graph scan
only) and with the client, and the share of the published messages the client decoded.

    python benchmarks/bench_bridge.py [--seconds 8] [--rate 500]

Needs node and the client's packages (``npm ci`` in tests/js_ws, which the tests do).
"""

from __future__ import annotations

import argparse
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

WS = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(WS))
CLIENT = WS / "tests" / "js_ws" / "client.js"
TOPICS = [f"/rig/bench/sheet_{i}" for i in range(6)]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, default=8.0, help="measurement time of each part, s")
    p.add_argument("--rate", type=float, default=500.0, help="Hz per topic")
    ns = p.parse_args()
    if shutil.which("node") is None or not (CLIENT.parent / "node_modules").is_dir():
        print("needs node and tests/js_ws/node_modules (run the tests once, or npm ci there)")
        return 2

    import rclpy
    from mts_bringup.ament import executable
    from mts_nodes.framework import SAMPLE_QOS

    from mts_interfaces.msg import SheetState
    from tests.graph import cpu_seconds

    rclpy.init()
    node = rclpy.create_node("bench_bridge_publisher")
    pubs = [node.create_publisher(SheetState, t, SAMPLE_QOS) for t in TOPICS]
    published = [0]
    stop = threading.Event()

    def publish() -> None:
        period = 1.0 / ns.rate
        nxt = time.monotonic()
        msg = SheetState()
        while not stop.is_set():
            nxt += period
            msg.header.stamp = node.get_clock().now().to_msg()
            for pub in pubs:
                pub.publish(msg)
            published[0] += len(pubs)
            time.sleep(max(0.0, nxt - time.monotonic()))

    port = free_port()
    bridge = subprocess.Popen(
        [
            sys.executable,
            str(executable("mts_nodes", "foxglove_bridge")),
            "--ros-args",
            "-r",
            "__ns:=/rig",
            "-p",
            f"port:={port}",
            "-p",
            "topics:=bench",
        ],  # fmt: skip
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    th = threading.Thread(target=publish, daemon=True)
    th.start()
    try:
        time.sleep(3.0)  # the bridge advertises the topics
        c0, w0 = cpu_seconds(bridge.pid), time.monotonic()
        time.sleep(ns.seconds)
        idle = (cpu_seconds(bridge.pid) - c0) / (time.monotonic() - w0)
        count = int(ns.rate * ns.seconds)
        client = subprocess.Popen(
            [
                "node",
                str(CLIENT),
                "--url",
                f"ws://127.0.0.1:{port}",
                "--topics",
                ",".join(TOPICS),
                "--count",
                str(count),
                "--timeout",
                str(ns.seconds * 3 + 10),
            ],  # fmt: skip
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        time.sleep(1.5)  # connected and subscribed
        c0, w0 = cpu_seconds(bridge.pid), time.monotonic()
        decoded = 0
        assert client.stdout is not None
        for line in client.stdout:
            if '"event":"message"' in line:
                decoded += 1
        client.wait()
        wall = time.monotonic() - w0
        watched = (cpu_seconds(bridge.pid) - c0) / wall
    finally:
        stop.set()
        th.join()
        bridge.terminate()
        bridge.wait(10)
        node.destroy_node()
        rclpy.try_shutdown()
    print(f"bridge, no client: {idle * 100:.1f} % of one core")
    print(
        f"bridge, one client on {len(TOPICS)} topics at {ns.rate:g} Hz ({ns.rate * len(TOPICS):,.0f} msg/s): "
        f"{watched * 100:.1f} % of one core; the client decoded {decoded:,} messages "
        f"({count:,} per topic asked: {'all' if client.returncode == 0 else 'NOT all'} arrived, "
        f"in {wall + 1.5:.1f} s for {count / ns.rate:.1f} s of publishing)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
