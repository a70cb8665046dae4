"""Does a subscriber that was SIGKILLed and started again hear the publisher again?

The fault tests kill a node with SIGKILL and let the runner start it again; the new process
must hear the rest of the graph. Fast DDS's shared-memory transport has open reports of a
restarted subscriber that matches but receives nothing after a kill -9, more often under
load. This measures it on this machine, with the rig's QoS (RELIABLE, KEEP_LAST 2000,
VOLATILE) and message type (SheetState at 500 Hz), for each transport setting side by side:

* one publisher process at ``--rate`` Hz, for the whole run;
* ``--kills`` times: a subscriber process starts, the time to its first message is taken
  (or it counts as deaf after ``--deaf-after`` s), it receives for a random 0.2-1 s, and
  is SIGKILLed;
* ``--hogs`` busy processes load the cores, as a loaded CI machine does.

Printed per setting: restarts that heard nothing, and the median and worst time to the
first message.

    mts bench dds_respawn [--kills 30] [--hogs 2] [--transports DEFAULT,UDPv4]
"""

from __future__ import annotations

import argparse
import os
import random
import select
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

WS = Path(__file__).resolve().parents[1]

PUBLISHER = r"""
import sys, rclpy
from rclpy.node import Node
from mts_interfaces.msg import SheetState
from mts_nodes.framework import SAMPLE_QOS
rclpy.init()
n = Node("respawn_pub")
pub = n.create_publisher(SheetState, "respawn/state", SAMPLE_QOS)
msg = SheetState()
def tick():
    msg.velocity += 1e-6
    msg.header.stamp = n.get_clock().now().to_msg()
    pub.publish(msg)
n.create_timer(1.0 / float(sys.argv[1]), tick)
print("ready", flush=True)
try:
    rclpy.spin(n)
except KeyboardInterrupt:
    pass
"""

SUBSCRIBER = r"""
import rclpy
from rclpy.node import Node
from mts_interfaces.msg import SheetState
from mts_nodes.framework import SAMPLE_QOS
rclpy.init()
n = Node("respawn_sub")
got = []
def on(m):
    if not got:
        print("first", flush=True)
    got.append(1)
n.create_subscription(SheetState, "respawn/state", on, SAMPLE_QOS)
rclpy.spin(n)
"""


def first_message(proc: subprocess.Popen[bytes], limit: float) -> float | None:
    """Seconds from start to the subscriber's first message, None when deaf for ``limit``."""
    assert proc.stdout is not None
    t0 = time.monotonic()
    buf = b""
    while (left := limit - (time.monotonic() - t0)) > 0:
        ready, _, _ = select.select([proc.stdout], [], [], min(left, 0.05))
        if ready:
            chunk = os.read(proc.stdout.fileno(), 4096)
            if not chunk:
                return None  # it died
            buf += chunk
            if b"first" in buf:
                return time.monotonic() - t0
    return None


def run(transport: str, kills: int, rate: float, deaf_after: float, rng: random.Random) -> list[float | None]:
    env = dict(os.environ)
    if transport != "DEFAULT":
        env["FASTDDS_BUILTIN_TRANSPORTS"] = transport
    else:
        env.pop("FASTDDS_BUILTIN_TRANSPORTS", None)
    pub = subprocess.Popen(
        [sys.executable, "-c", PUBLISHER, str(rate)], env=env, stdout=subprocess.PIPE, text=True
    )
    try:
        assert pub.stdout is not None and pub.stdout.readline().strip() == "ready"
        out: list[float | None] = []
        for _ in range(kills):
            sub = subprocess.Popen(
                [sys.executable, "-c", SUBSCRIBER], env=env, stdout=subprocess.PIPE, text=True
            )
            out.append(first_message(sub, deaf_after))
            time.sleep(rng.uniform(0.2, 1.0))
            sub.send_signal(signal.SIGKILL)
            sub.wait()
        return out
    finally:
        pub.send_signal(signal.SIGINT)
        try:
            pub.wait(timeout=5)
        except subprocess.TimeoutExpired:
            pub.kill()


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--kills", type=int, default=30, help="subscriber restarts per setting")
    p.add_argument("--hogs", type=int, default=2, help="busy processes loading the cores")
    p.add_argument("--rate", type=float, default=500.0, help="Hz, the publisher's rate")
    p.add_argument("--deaf-after", type=float, default=10.0, help="s without a message = deaf")
    p.add_argument("--transports", default="DEFAULT,UDPv4", help="FASTDDS_BUILTIN_TRANSPORTS settings")
    a = p.parse_args()
    sys.path.insert(0, str(WS / "mts_bringup"))
    from mts_bringup.isolation import claim

    domain = claim()
    domain.apply()
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(a.hogs)]
    rng = random.Random(0)
    try:
        print(
            f"{domain.describe()}; {a.hogs} hogs; {a.kills} SIGKILLed subscribers per setting; {a.rate:g} Hz"
        )
        print(f"{'transports':<12} {'deaf':>6} {'median first msg':>18} {'worst':>8}")
        for transport in a.transports.split(","):
            times = run(transport, a.kills, a.rate, a.deaf_after, rng)
            heard = [t for t in times if t is not None]
            deaf = len(times) - len(heard)
            med = f"{statistics.median(heard):.3f} s" if heard else "-"
            worst = f"{max(heard):.3f} s" if heard else "-"
            print(f"{transport:<12} {deaf:>3}/{len(times):<2} {med:>18} {worst:>8}", flush=True)
    finally:
        for h in hogs:
            h.kill()
        domain.release()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
