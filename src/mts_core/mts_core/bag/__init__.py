"""rosbag2-compatible MCAP bags without ROS: writer, reader, info, recover, CSV export.

What is written matches ``ros2 bag record -s mcap`` on Jazzy (metadata.yaml version 9,
rosbag2_storage_mcap's file layout); see docs/bags.md. Public entry points:
``writer.BagWriter``, ``reader.read_messages`` / ``reader.decode_messages`` /
``reader.open_bag``, ``schema.ros2msg_definition`` / ``schema.type_description_hash``,
``info.bag_info``, ``recover.recover``, ``export.export_csv``.
"""

from mts_core.bag.reader import BagError, decode_messages, open_bag, read_messages
from mts_core.bag.schema import ros2msg_definition, type_description_hash
from mts_core.bag.writer import BagWriter

__all__ = [
    "BagError",
    "BagWriter",
    "decode_messages",
    "open_bag",
    "read_messages",
    "ros2msg_definition",
    "type_description_hash",
]
