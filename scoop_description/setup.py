from glob import glob

from setuptools import find_packages, setup

package_name = "scoop_description"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*")),
        ("share/" + package_name + "/urdf", glob("urdf/*")),
    ],
    entry_points={"console_scripts": ["scoop_description_urdf = scoop_description.urdf:main"]},
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="scoop developers",
    maintainer_email="scoop@example.com",
    description="The work cell's geometry (tray, camera, UR5e base, scoop tool) and the UR5e model, with their loader.",
    license="Apache-2.0",
)
