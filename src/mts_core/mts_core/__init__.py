"""mts_core: the ROS-free core of the mts rig (no rclpy imports anywhere below)."""
