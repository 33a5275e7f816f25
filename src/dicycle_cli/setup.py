from setuptools import find_packages, setup

package_name = "dicycle_cli"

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
    maintainer="dicycle developers",
    maintainer_email="dicycle@example.invalid",
    description="The dicycle command: ros2 CLI verbs on rclpy's graph API.",
    license="Apache-2.0",
    scripts=["bin/dicycle"],
)
