"""ros2 launch mts_bringup replay.launch.py [NAME:=VALUE ...]

The replay graph, as defined once in mts_bringup/config/graph.yaml (the same definition
`mts launch replay` starts). Arguments: see `ros2 launch mts_bringup replay.launch.py --show-args`.
"""

from mts_bringup.launch_support import generate


def generate_launch_description():  # noqa: ANN201 (launch API)
    return generate("replay")
