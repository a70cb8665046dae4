"""Small helpers that read the live rig over DDS (used by the --rig experiment paths)."""

from __future__ import annotations

import time

import numpy as np


def read_nip_force(namespace: str = "rig", seconds: float = 1.0, timeout: float = 10.0) -> float:
    """Median total nip normal force (N) from load_cell_reader's nip/force over ``seconds``."""
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from mts_nodes.common import SAMPLE_QOS

    own = not rclpy.ok()
    if own:
        rclpy.init()
    node = rclpy.create_node("mts_force_probe")
    vals: list[float] = []
    node.create_subscription(
        WrenchStamped, f"/{namespace}/nip/force", lambda m: vals.append(m.wrench.force.z), SAMPLE_QOS
    )
    start = time.monotonic()
    first: float | None = None
    try:
        while time.monotonic() - start < timeout:
            rclpy.spin_once(node, timeout_sec=0.05)
            if vals and first is None:
                first = time.monotonic()
            if first is not None and time.monotonic() - first >= seconds:
                break
    finally:
        node.destroy_node()
        if own:
            rclpy.try_shutdown()
    if not vals:
        raise RuntimeError(f"no /{namespace}/nip/force within {timeout} s: is load_cell_reader running?")
    return float(np.median(vals))
