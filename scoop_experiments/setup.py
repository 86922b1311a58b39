from setuptools import find_packages, setup

package_name = "scoop_experiments"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="scoop developers",
    maintainer_email="scoop@example.com",
    description="Data collection, the closed-loop protocol, the sampling-mission CLI and every benchmark: the top layer that drives the other packages.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "scoop_check_cell = scoop_experiments.check_cell:main",
            "scoop_collect = scoop_experiments.collect:main",
            "scoop_closed_loop = scoop_experiments.closed_loop:main",
            "scoop_decision_bench = scoop_experiments.decision_bench:main",
            "scoop_mission = scoop_experiments.mission_cli:main",
            "scoop_ray_bench = scoop_experiments.ray_bench:main",
            "scoop_replay = scoop_experiments.replay:main",
            "scoop_sweep = scoop_experiments.sweep:main",
        ],
    },
)
