"""Repository-wide pytest configuration.

- Loads the graph-test plugin of scoop_bringup (fixtures ``graph``, ``ros_node``, ...).
- Puts every test marked both ``graph`` and ``slow`` (those that start the simulator or
  a whole process graph) into one xdist group: ``tools/test.sh`` runs pytest with
  ``--dist loadgroup``, so two such graphs never compete for the 2 CPU cores at once
  while the other worker runs the light tests.
- Imports every workspace package before collection. With ``--import-mode=importlib``
  pytest names ``scoop_x/test/test_y.py`` ``scoop_x.test.test_y`` and, when no module
  ``scoop_x`` is loaded yet, registers the source folder ``scoop_x/`` (no ``__init__.py``)
  as an empty stand-in for it; ``from scoop_x import core`` would then fail in the tests.
  Importing the real (colcon-installed) packages first makes pytest attach to them.
"""

import importlib

import pytest

pytest_plugins = ["scoop_bringup.testing"]

for _name in (
    "scoop_description",
    "scoop_node",
    "scoop_perception",
    "scoop_model",
    "scoop_planner",
    "scoop_arm_driver",
    "scoop_sim",
    "scoop_bringup",
    "scoop_experiments",
):
    importlib.import_module(_name)


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.get_closest_marker("graph") and item.get_closest_marker("slow"):
            item.add_marker(pytest.mark.xdist_group("heavy_graph"))
