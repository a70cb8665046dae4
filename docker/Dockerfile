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
# versions of requirements.lock, except pyarrow.
#
# Which numpy, scipy and matplotlib: the image keeps Ubuntu noble's (1.26.4, 1.11.4, 3.6.3), not
# requirements.lock's (2.4, 1.17, 3.11). The distribution's ROS packages (rclpy, every generated
# message module) are compiled against its numpy 1.x, which numpy 2 cannot load; replacing it
# would break ros2 itself. So the code is tested against both: `mts test` runs the core, the
# analysis and the experiment plots a third time with these versions (IMAGE_VERSIONS in
# mts_bringup/mts_bringup/cli/test.py; that pass found robust's boxplot keyword, which needs
# matplotlib 3.9, and pyarrow 26, which needs numpy 2: pinned here at 25.0.0, the newest that
# runs on numpy 1.x). The interpreter is the image's Python 3.12, the tests' 3.11.
#
# pip installs into the system interpreter (PEP 668 marks noble's as externally managed): the
# flag below for this layer, the environment variable for rosdep's pip keys (docker/rosdep.yaml).
ENV PIP_BREAK_SYSTEM_PACKAGES=1
RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-pip python3-numpy python3-scipy python3-yaml python3-matplotlib \
        python3-networkx python3-packaging python3-zstandard python3-lz4 python3-argcomplete \
        ros-jazzy-rosbag2-storage-mcap ros-jazzy-launch-ros \
    && rm -rf /var/lib/apt/lists/* \
    && pip3 install --no-cache-dir --break-system-packages \
        scikit-fuzzy==0.5.0 mcap==1.6.0 mcap-ros2-support==0.6.0 foxglove-sdk==0.30.3 \
        numba==0.68.1 llvmlite==0.50.0 gpiod==2.5.0 \
        tqdm==4.70.1 dask==2026.8.0 distributed==2026.8.0 pyarrow==25.0.0 optuna==5.0.0

WORKDIR /ws
# The package manifests first: the rosdep layer below depends on them alone, so an edit of the
# sources reuses it (docker's cache) and only the colcon build runs again.
COPY docker/rosdep.yaml ./docker/rosdep.yaml
COPY mts_interfaces/package.xml ./mts_interfaces/package.xml
COPY src/mts_core/package.xml ./src/mts_core/package.xml
COPY src/mts_nodes/package.xml ./src/mts_nodes/package.xml
COPY mts_bringup/package.xml ./mts_bringup/package.xml

# Everything the package.xml files declare, through rosdep (the keys rosdistro lacks come from
# docker/rosdep.yaml). python3-numba is skipped: numba is pip-installed above at the version
# the code is tested with (the distribution's is older), and a second copy would only conflict.
RUN echo "yaml file:///ws/docker/rosdep.yaml" > /etc/ros/rosdep/sources.list.d/50-mts.list \
    && apt-get update && rosdep update --rosdistro jazzy \
    && rosdep install --rosdistro jazzy --from-paths mts_interfaces src mts_bringup --ignore-src -y \
        --skip-keys "python3-numba" \
    && rm -rf /var/lib/apt/lists/*

COPY colcon.meta ./
COPY mts_interfaces ./mts_interfaces
COPY src ./src
COPY mts_bringup ./mts_bringup
RUN source /opt/ros/jazzy/setup.bash \
    && colcon build --base-paths mts_interfaces src mts_bringup --cmake-args -DBUILD_TESTING=OFF

COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["ros2", "launch", "mts_bringup", "sim.launch.py"]
