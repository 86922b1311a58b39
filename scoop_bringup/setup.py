import os
from glob import glob

from setuptools import find_packages, setup

package_name = "scoop_bringup"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        # graph files (and the DDS profile) in config/, the vendor stacks' parameters in config/vendor/
        ("share/" + package_name + "/config", [f for f in glob("config/*") if os.path.isfile(f)]),
        ("share/" + package_name + "/config/vendor", glob("config/vendor/*")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="scoop developers",
    maintainer_email="scoop@example.com",
    description="Graph files, the scoop_launch process supervisor, launch files and test harness for the scoop graph.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "scoop_launch = scoop_bringup.launch_cli:main",
            "scoop_dds_profile = scoop_bringup.dds_profile:main",
            "scoop_run = scoop_bringup.run_cli:main",
            "echo_node = scoop_bringup.echo_node:main",
            "foxglove_bridge_node = scoop_bringup.foxglove_bridge_node:main",
            "tf_node = scoop_bringup.tf_node:main",
            "lifecycle_node = scoop_bringup.lifecycle_node:main",
            "scoop_lifecycle = scoop_bringup.lifecycle_node:cli_main",
            "scoop_switch_controllers = scoop_bringup.switch_controllers_cli:main",
        ],
    },
)
