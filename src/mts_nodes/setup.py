from setuptools import find_packages, setup

package_name = "mts_nodes"

# Every node executable; `ros2 run mts_nodes <exe>` finds them under lib/mts_nodes/.
NODES = {
}

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="mts developers",
    maintainer_email="mts@example.org",
    description="rclpy nodes of the mts rig",
    license="Apache-2.0",
    entry_points={"console_scripts": [f"{exe} = {target}" for exe, target in NODES.items()]},
)
