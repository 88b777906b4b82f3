"""ament_python / setuptools packaging for flexride_ros."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "flexride_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(
        exclude=["tests", "tests.*", "bench", "bench.*"]
    ),  # bench/: measurement, not installed
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.xml")),
    ],
    package_data={PACKAGE: ["presets/*.yaml"]},
    install_requires=["setuptools", "numpy", "scipy", "PyYAML"],
    zip_safe=True,
    maintainer="flexride developers",
    maintainer_email="flexride@example.com",
    description="Real-time flexible half-car ride model (Euler-Bernoulli beam chassis) for ROS 2",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "flexride = flexride_ros.cli.commands:main",
            "sim = flexride_ros.ros.sim_node:main",
            "road = flexride_ros.ros.road_node:main",
            "skyhook = flexride_ros.ros.skyhook_node:main",
        ],
    },
)
