"""ros2 launch mts_bringup sim.launch.py [NAME:=VALUE ...]

The sim graph, as defined once in mts_bringup/config/graph.yaml (the same definition
`mts launch sim` starts). Arguments: see `ros2 launch mts_bringup sim.launch.py --show-args`.
"""

from mts_bringup.launch_support import generate


def generate_launch_description():  # noqa: ANN201 (launch API)
    return generate("sim")
