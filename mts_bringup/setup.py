from glob import glob

from setuptools import find_packages, setup

package_name = "mts_bringup"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
        (
            "share/" + package_name + "/config",
            glob("config/*.yaml") + glob("config/*.csv") + glob("config/*.json") + glob("config/*.xml"),
        ),
    ],
    install_requires=["setuptools"],
    # `colcon test` runs pytest for a package that declares it (as `ros2 pkg create` writes it);
    # which tests are this package's: the [tool:pytest] section of setup.cfg
    extras_require={"test": ["pytest"]},
    zip_safe=True,
    maintainer="mts developers",
    maintainer_email="mts@example.org",
    description="Bringup, experiments and the mts command line",
    license="Apache-2.0",
    entry_points={"console_scripts": ["mts = mts_bringup.cli:main"]},
)
