"""mts_core: the ROS-free core of the mts rig (no rclpy imports anywhere below)."""

from mts_core import compiled as _compiled

_compiled.install()  # the core loop's modules from their mypyc build, when one matches the source
