# A full ROS 2 Jazzy image with this workspace built by colcon, so that `ros2 run`,
# `ros2 launch mts_bringup sim.launch.py` and `ros2 bag play` work on it.
# Build from the repository root:  docker build -f docker/Dockerfile -t mts .
# Not built by CI (no Docker engine runs on the CI machines).
FROM ros:jazzy-ros-base

SHELL ["/bin/bash", "-o", "pipefail", "-c"]

# The Python libraries the core uses. Debian/Ubuntu packages where they exist, the rest
# pinned from PyPI at the versions of requirements.lock.
RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-pip python3-numpy python3-scipy python3-yaml python3-matplotlib \
        python3-networkx python3-packaging \
        ros-jazzy-rosbag2-storage-mcap ros-jazzy-launch-ros \
    && rm -rf /var/lib/apt/lists/* \
    && pip3 install --no-cache-dir --break-system-packages \
        scikit-fuzzy==0.5.0 mcap==1.6.0 mcap-ros2-support==0.6.0 foxglove-sdk==0.30.3 \
        zstandard==0.26.0 lz4==4.4.5

WORKDIR /ws
COPY colcon.meta ./
COPY mts_interfaces ./mts_interfaces
COPY src ./src
COPY mts_bringup ./mts_bringup
RUN source /opt/ros/jazzy/setup.bash \
    && colcon build --base-paths mts_interfaces src mts_bringup --cmake-args -DBUILD_TESTING=OFF

COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["ros2", "launch", "mts_bringup", "sim.launch.py"]
