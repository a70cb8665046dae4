"""ros2 launch mts_bringup rig.launch.py [NAME:=VALUE ...]

The rig graph, as defined once in mts_bringup/config/graph.yaml (the same definition
`mts launch rig` starts). Arguments: see `ros2 launch mts_bringup rig.launch.py --show-args`.
"""

from mts_bringup.launch_support import generate


def generate_launch_description():  # noqa: ANN201 (launch API)
    return generate("rig")
