from glob import glob

from setuptools import find_packages, setup

package_name = "scoop_model"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*")),
        (
            "share/" + package_name + "/models",
            glob("models/*.json") + glob("models/*.safetensors") + glob("models/*.md"),
        ),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="scoop developers",
    maintainer_email="scoop@example.com",
    description="Deep GP with CoDeGa meta-training, baselines, datasets, training, evaluation and the scoring service.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "scoring_node = scoop_model.scoring_node:main",
            "scoop_train = scoop_model.train:main",
            "scoop_evaluate = scoop_model.evaluate:main",
            "scoop_diagnose = scoop_model.diagnose:main",
        ],
    },
)
