# A full ROS 2 Jazzy image with this workspace built by colcon, so that `ros2 run`,
# `ros2 launch mts_bringup sim.launch.py` and `ros2 bag play` work on it.
# Build from the repository root:  docker build -f docker/Dockerfile -t mts .
# Not built by CI (no Docker engine runs on the CI machines); tests/bringup/test_package_deps.py
# checks that it installs every Python package the nodes import.
#
# Running the rig backends (mts_bringup rig.launch.py) needs the devices inside the container:
#   docker run --rm -it --network host --device /dev/gpiochip0 \
#     -v /sys/class/pwm:/sys/class/pwm -v /sys/class/gpio:/sys/class/gpio \
#     -v /sys/bus/counter:/sys/bus/counter -v /sys/bus/iio:/sys/bus/iio \
#     mts ros2 launch mts_bringup rig.launch.py
# /dev/gpiochip0: the line sensors (GPIO character-device edge events, gpiod 2.x);
# /sys/class/pwm and /sys/class/gpio: the stepper's step pulses and direction line;
# /sys/bus/counter: the encoders; /sys/bus/iio: the HX711 load-cell ADCs. Writing sysfs
# attributes needs them writable by the container's user (root here), or --privileged where the
# host mounts sysfs read-only into containers. docs/drivers.md has the layouts and parameters.
FROM ros:jazzy-ros-base

SHELL ["/bin/bash", "-o", "pipefail", "-c"]

# The Python libraries the nodes import: distribution packages where the distribution has them,
# the rest (pip-only, and numba / gpiod at the versions the code needs) pinned from PyPI at the
# versions of requirements.lock.
RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-pip python3-numpy python3-scipy python3-yaml python3-matplotlib \
        python3-networkx python3-packaging python3-zstandard python3-lz4 python3-argcomplete \
        ros-jazzy-rosbag2-storage-mcap ros-jazzy-launch-ros \
    && rm -rf /var/lib/apt/lists/* \
    && pip3 install --no-cache-dir --break-system-packages \
        scikit-fuzzy==0.5.0 mcap==1.6.0 mcap-ros2-support==0.6.0 foxglove-sdk==0.30.3 \
        numba==0.68.1 llvmlite==0.50.0 gpiod==2.5.0 \
        tqdm==4.70.1 dask==2026.8.0 distributed==2026.8.0 pyarrow==26.0.1 optuna==5.0.0

WORKDIR /ws
COPY colcon.meta ./
COPY docker/rosdep.yaml ./docker/rosdep.yaml
COPY mts_interfaces ./mts_interfaces
COPY src ./src
COPY mts_bringup ./mts_bringup

# Everything the package.xml files declare, through rosdep (the keys rosdistro lacks come from
# docker/rosdep.yaml). python3-numba is skipped: numba is pip-installed above at the version
# the code is tested with (the distribution's is older), and a second copy would only conflict.
RUN echo "yaml file:///ws/docker/rosdep.yaml" > /etc/ros/rosdep/sources.list.d/50-mts.list \
    && apt-get update && rosdep update --rosdistro jazzy \
    && rosdep install --rosdistro jazzy --from-paths mts_interfaces src mts_bringup --ignore-src -y \
        --skip-keys "python3-numba" \
    && rm -rf /var/lib/apt/lists/*

RUN source /opt/ros/jazzy/setup.bash \
    && colcon build --base-paths mts_interfaces src mts_bringup --cmake-args -DBUILD_TESTING=OFF

COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["ros2", "launch", "mts_bringup", "sim.launch.py"]
