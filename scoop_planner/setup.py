from glob import glob

from setuptools import find_packages, setup

package_name = "scoop_planner"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="scoop developers",
    maintainer_email="scoop@example.com",
    description="Action grid, Bayesian-optimisation decision maker, scoop trajectory generation and the CollectSample mission server.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "trajectory_node = scoop_planner.trajectory_node:main",
            "mission_node = scoop_planner.mission_node:main",
        ],
    },
)
