"""Every package.xml lists exactly what its package imports, and imports run one way.

The imports are read from the code (ast, every ``import`` and ``from ... import`` anywhere in
a file, inside functions too), and so are the packages whose nodes the code starts (a graph
entry ``{"package": NAME, ...}``): a package's modules, scripts and launch files give its
``exec_depend``s, its ``test/`` folder the ``test_depend``s (beyond the exec ones). A name
imported but not declared, or declared but never imported, fails; so does an import of a
package from a layer it may not use (DESIGN.md, Layers). ``setup.py`` is the build's
(setuptools is the build tool, not a dependency).
"""

from __future__ import annotations

import ast
import pathlib
import sys
import xml.etree.ElementTree as ET

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PYTHON_PACKAGES = sorted(p.parent.name for p in ROOT.glob("scoop_*/setup.py"))

# The one-way order (DESIGN.md, Layers): each package's non-test code may import only these.
# scoop_model reads perception's patches (its inputs); scoop_bringup starts graphs and is the
# test harness of every package's graph tests, so it may use nothing above the interfaces.
# scoop_node (the node shape: parameter specs, the main) sits at the bottom beside them.
# tf2_msgs (the tf2 interfaces, built in the workspace: no wheel exists) is an interface
# package beside scoop_msgs, and so is controller_manager_msgs (ros2_control's controller manager
# interfaces, the same way).
BOTTOM = {"tf2_msgs", "controller_manager_msgs", "scoop_msgs", "scoop_description", "scoop_node"}
LOWER = {
    "tf2_msgs": set(),
    "controller_manager_msgs": set(),
    "scoop_msgs": set(),
    "scoop_description": set(),
    "scoop_node": set(),
    "scoop_perception": BOTTOM,
    "scoop_sim": BOTTOM,
    "scoop_model": BOTTOM | {"scoop_perception"},
    "scoop_planner": BOTTOM | {"scoop_perception", "scoop_model"},
    "scoop_arm_driver": BOTTOM | {"scoop_perception", "scoop_model", "scoop_planner"},
    "scoop_bringup": BOTTOM,
}
LOWER["scoop_experiments"] = set(LOWER) - {"scoop_experiments"} | {"scoop_arm_driver", "scoop_bringup"}

# Python module -> its package.xml key (ROS packages keep their own name).
KEYS = {
    "cv2": "python3-opencv",
    "foxglove": "python3-foxglove-sdk",
    "gpytorch": "python3-gpytorch",
    "linear_operator": "python3-linear-operator",
    "matplotlib": "python3-matplotlib",
    "mcap": "python3-mcap",
    "mcap_ros2": "python3-mcap-ros2",
    "mujoco": "python3-mujoco",
    "numpy": "python3-numpy",
    "pyarrow": "python3-pyarrow",
    "pytest": "python3-pytest",
    "ray": "python3-ray",
    "ruckig": "python3-ruckig",
    "safetensors": "python3-safetensors",
    "scipy": "python3-scipy",
    "torch": "python3-torch",
    "tqdm": "python3-tqdm",
    "websockets": "python3-websockets",
    "yaml": "python3-yaml",
}
INTERFACE_PACKAGES = {
    "scoop_msgs",
    "tf2_msgs",
    "controller_manager_msgs",
}  # ament_cmake, rosidl: no Python of their own
WORKSPACE = set(PYTHON_PACKAGES) | INTERFACE_PACKAGES
ROS = {"action_msgs", "ament_index_python", "builtin_interfaces", "geometry_msgs", "launch", "launch_ros"}
ROS |= {
    "diagnostic_msgs",
    "lifecycle_msgs",
    "nav_msgs",
    "rcl_interfaces",
    "rclpy",
    "rosgraph_msgs",
    "sensor_msgs",
    "std_msgs",
    "std_srvs",
    "trajectory_msgs",
    "unique_identifier_msgs",
    "visualization_msgs",
} | set(PYTHON_PACKAGES)
ROS |= INTERFACE_PACKAGES


def _imports(files: list[pathlib.Path]) -> set[str]:
    names: set[str] = set()
    for path in files:
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
            elif isinstance(node, ast.Import):
                names.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.Dict):  # a node of another package started by a graph entry
                for key, value in zip(node.keys, node.values, strict=True):
                    started = isinstance(value, ast.Constant) and value.value in WORKSPACE
                    if isinstance(key, ast.Constant) and key.value == "package" and started:
                        names.add(str(value.value))
    return {n for n in names if n not in sys.stdlib_module_names and n != "__future__"}


def _files(package: str, test: bool) -> list[pathlib.Path]:
    root = ROOT / package
    out = []
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(root).parts
        if path.name == "setup.py" and len(parts) == 1:
            continue
        if (parts[0] == "test") == test:
            out.append(path)
    return out


def _key(package: str, module: str) -> str:
    if module in KEYS:
        return KEYS[module]
    if module in ROS:
        return module
    raise AssertionError(
        f"{package} imports {module!r}, which has no package.xml key here: add it to KEYS or ROS "
        "in tests/test_package_dependencies.py and to the package.xml"
    )


def _declared(package: str, tag: str) -> set[str]:
    tree = ET.parse(ROOT / package / "package.xml")
    return {e.text.strip() for e in tree.getroot() if e.tag in (tag, "depend") and e.text}


@pytest.mark.parametrize("package", PYTHON_PACKAGES)
def test_package_xml_lists_exactly_what_the_code_imports(package):
    code = {_key(package, m) for m in _imports(_files(package, test=False))} - {package}
    tests = {_key(package, m) for m in _imports(_files(package, test=True))} - {package} - code
    assert sorted(_declared(package, "exec_depend")) == sorted(code), f"{package}/package.xml exec_depend"
    assert sorted(_declared(package, "test_depend")) == sorted(tests), f"{package}/package.xml test_depend"


@pytest.mark.parametrize("package", PYTHON_PACKAGES)
def test_no_package_imports_a_higher_layer(package):
    used = _imports(_files(package, test=False)) & set(LOWER) - {package}
    assert used <= LOWER[package], f"{package} imports {sorted(used - LOWER[package])} from a higher layer"


def test_the_layers_cover_every_package_and_run_one_way():
    assert set(PYTHON_PACKAGES) | INTERFACE_PACKAGES == set(LOWER)
    done: set[str] = set()
    pending = dict(LOWER)
    while pending:  # peel off the packages whose allowed imports are all placed: no cycle
        ready = [p for p, lower in pending.items() if lower <= done]
        assert ready, f"the layer table has a cycle among {sorted(pending)}"
        for p in ready:
            done.add(p)
            del pending[p]


def test_the_checker_sees_imports_inside_functions(tmp_path):
    path = tmp_path / "m.py"
    path.write_text(
        "def f():\n    from scoop_sim.sim import ScoopSim\n    import torch.nn\n"
        "    return [{'package': 'scoop_model', 'executable': 'scoring_node'}]\n"
    )
    assert _imports([path]) == {"scoop_sim", "torch", "scoop_model"}
