from glob import glob

from setuptools import find_packages, setup

package_name = "dicycle_foxglove"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml") + glob("config/*.json")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="dicycle developers",
    maintainer_email="dicycle@example.invalid",
    description="Live view of the dicycle graph in Foxglove, and a human rider's torque from it",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "foxglove_bridge = dicycle_foxglove.bridge_node:main",
        ],
    },
)
