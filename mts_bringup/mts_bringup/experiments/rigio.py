"""Reading the live rig from an experiment (the --rig paths), through the runner's node."""

from __future__ import annotations

import time
from typing import Any

import numpy as np


def read_nip_force(runner: Any, seconds: float = 1.0, timeout: float = 10.0) -> float:
    """Median total nip normal force (N) from load_cell_reader's nip/force over ``seconds``,
    read with the runner's own node while the graph runs."""
    from geometry_msgs.msg import WrenchStamped
    from mts_nodes.framework import SAMPLE_QOS

    vals: list[float] = []
    ns = f"/{runner.graph.namespace}"
    sub = runner.node.create_subscription(
        WrenchStamped, f"{ns}/nip/force", lambda m: vals.append(m.wrench.force.z), SAMPLE_QOS
    )
    start = time.monotonic()
    first: float | None = None
    try:
        while time.monotonic() - start < timeout:
            runner.spin_once(0.05)
            if vals and first is None:
                first = time.monotonic()
            if first is not None and time.monotonic() - first >= seconds:
                break
    finally:
        runner.node.destroy_subscription(sub)
    if not vals:
        raise RuntimeError(f"no {ns}/nip/force within {timeout} s: is load_cell_reader running?")
    return float(np.median(vals))


def confirm_force(runner: Any, force: float, tolerance: float, ask: Any = input) -> float:
    """Ask the operator to set the normal force with the position adjuster until the load
    cells read it within ``tolerance`` (N); returns the force read."""
    while True:
        ask(f"Set the normal force to {force:.2f} N with the position adjuster, then press Enter: ")
        measured = read_nip_force(runner)
        if abs(measured - force) <= tolerance:
            print(f"  load cells read {measured:.3f} N: ok. Feed the sheet now.")
            return measured
        print(f"  load cells read {measured:.3f} N, not within {tolerance} N of {force} N; adjust again")
