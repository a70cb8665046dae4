from setuptools import find_packages, setup

package_name = "mts_core"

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
    description="ROS-free core of mts",
    license="Apache-2.0",
)
