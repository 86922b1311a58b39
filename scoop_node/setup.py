from setuptools import find_packages, setup

package_name = "scoop_node"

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
    description="Declarative node parameters and the Jazzy node main shared by every node of the graph.",
    license="Apache-2.0",
)
