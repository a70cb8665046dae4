"""QoS profiles of the rig's topics, and a profile that every current publisher can serve."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# --- QoS -----------------------------------------------------------------------------------
# Device samples, state and commands are all RELIABLE on this rig: on loopback and a lab LAN
# the cost is small, and lockstep simulation must never lose a sample (a lost sample would
# stall the plant). KEEP_LAST deep enough to ride out a scheduling hiccup at 1 kHz.
SAMPLE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=2000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
COMMAND_QOS = SAMPLE_QOS
STATE_QOS = SAMPLE_QOS
# Latched configuration-like topics (e.g. the last state after a node stops).
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def adapted_qos(offered: list[QoSProfile], depth: int = 10000) -> QoSProfile:
    """Subscription QoS compatible with every offer (rosbag2's adapt_request_to_offers):
    RELIABLE only if every publisher is, TRANSIENT_LOCAL only if every publisher keeps one."""
    reliable = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    latched = bool(offered) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )
