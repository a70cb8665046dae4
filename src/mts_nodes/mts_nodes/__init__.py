"""mts_nodes: thin rclpy adapters around mts_core, one node per module."""
