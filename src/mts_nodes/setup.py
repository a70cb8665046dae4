from setuptools import find_packages, setup

package_name = "mts_nodes"

# Every node executable; `ros2 run mts_nodes <exe>` finds them under lib/mts_nodes/.
NODES = {
    "sim_plant": "mts_nodes.sim_plant:main",
    "stepper_driver": "mts_nodes.stepper_driver:main",
    "power_stage": "mts_nodes.power_stage:main",
    "encoder_reader": "mts_nodes.encoder_reader:main",
    "load_cell_reader": "mts_nodes.load_cell_reader:main",
    "line_velocity_estimator": "mts_nodes.line_velocity_estimator:main",
    "slip_monitor": "mts_nodes.slip_monitor:main",
    "fuzzy_controller": "mts_nodes.fuzzy_controller:main",
    "bag_recorder": "mts_nodes.bag_recorder:main",
    "bag_player": "mts_nodes.bag_player:main",
    "foxglove_bridge": "mts_nodes.foxglove_bridge:main",
    "container": "mts_nodes.container:main",
}

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    # data/: the files the package reads by default (mts_core.data.package_data finds them)
    package_data={package_name: ["data/*.yaml", "data/*.csv"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    # `colcon test` runs pytest for a package that declares it (as `ros2 pkg create` writes it);
    # which tests are this package's: the [tool:pytest] section of setup.cfg
    extras_require={"test": ["pytest"]},
    zip_safe=False,
    maintainer="mts developers",
    maintainer_email="mts@example.org",
    description="rclpy nodes of the mts rig",
    license="Apache-2.0",
    entry_points={"console_scripts": [f"{exe} = {target}" for exe, target in NODES.items()]},
)
