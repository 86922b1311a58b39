"""The real cell's shipped configuration agrees with the one sources it must match.

scoop_bringup/config holds three files for the real cell: the FZI cartesian_compliance_controller
parameters for the UR driver's controller_manager (vendor/ur_compliance_controller.yaml), the
realsense-ros 4.x parameters (vendor/realsense.yaml) and the graph of our nodes (real_cell.yaml).
None of them can be tried here without the hardware, so this test checks, without a ROS graph,
every fact in them that has a source in this repository: the links against the cell's kinematic chain (the
simulator's MJCF, built from scoop_description, the only chain the repository holds until
scoop_description has a URDF), the joints against ur5e.yaml, the stiffness against the arm
driver's presets, the image size against cell.yaml, and the graph against scoop_launch's own
loader, the installed executables and each node's parameter spec.

It lives in tests/ (not scoop_bringup/test): it imports the arm driver, the simulator and the
nodes, which sit above scoop_bringup, and scoop_arm_driver's tests already depend on
scoop_bringup, so a test dependency the other way would make a cycle.
"""

from __future__ import annotations

import importlib
import pathlib
import re
import xml.etree.ElementTree as ET

import pytest
import yaml

from scoop_arm_driver.arm_driver_node import PARAMETERS as DRIVER_PARAMETERS
from scoop_arm_driver.stiffness import STIFFNESS_HARD, STIFFNESS_SOFT, stiffness_parameters
from scoop_bringup.graph_spec import executable_path, load_graph
from scoop_bringup.launch_cli import resolve_graph
from scoop_description import CELL, UR5E
from scoop_sim.robot import robot_body_xml
from scoop_sim.sim_node import CONTROLLER_PARAMETERS as SIM_CONTROLLER_PARAMETERS

ROOT = pathlib.Path(__file__).resolve().parents[1]
CONFIG = ROOT / "scoop_bringup" / "config"
CONTROLLER_YAML = CONFIG / "vendor" / "ur_compliance_controller.yaml"
REALSENSE_YAML = CONFIG / "vendor" / "realsense.yaml"
GRAPH_YAML = CONFIG / "real_cell.yaml"

CONTROLLER = "cartesian_compliance_controller"
# What the FZI controllers (ros2 branch) declare: cartesian_controller_base (ik_solver,
# robot_description, the links, joints, command_interfaces, solver.*), the force base
# (ft_sensor_ref_link, hand_frame_control), the compliance controller (compliance_ref_link,
# stiffness.*), the spatial PD controller (pd_gains.<axis>.p|d), plus the controller type the
# Jazzy spawner reads from the file. A name outside this set would be ignored silently.
AXES = ("trans_x", "trans_y", "trans_z", "rot_x", "rot_y", "rot_z")
FZI_NAMES = {
    "type",
    "ik_solver",
    "robot_description",
    "robot_base_link",
    "end_effector_link",
    "joints",
    "command_interfaces",
    "solver.error_scale",
    "solver.iterations",
    "solver.publish_state_feedback",
    "ft_sensor_ref_link",
    "hand_frame_control",
    "compliance_ref_link",
    *(f"stiffness.{a}" for a in AXES),
    *(f"pd_gains.{a}.{g}" for a in AXES for g in ("p", "d")),
}


def _flat(tree: dict, prefix: str = "") -> dict:
    """Nested ROS parameters as dotted names (the way a parameter file declares them)."""
    out = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        out.update(_flat(value, name + ".") if isinstance(value, dict) else {name: value})
    return out


@pytest.fixture(scope="module")
def controller() -> dict:
    doc = yaml.safe_load(CONTROLLER_YAML.read_text())
    assert list(doc) == [CONTROLLER], "the file configures the compliance controller only"
    return _flat(doc[CONTROLLER]["ros__parameters"])


@pytest.fixture(scope="module")
def realsense() -> dict:
    return yaml.safe_load(REALSENSE_YAML.read_text())


@pytest.fixture(scope="module")
def graph() -> dict:
    return {n["name"]: n for n in yaml.safe_load(GRAPH_YAML.read_text())["nodes"]}


def _inline(node: dict) -> dict:
    """A graph entry's inline parameters, merged in order."""
    out: dict = {}
    for p in node.get("parameters", []):
        if isinstance(p, dict):
            out.update(p)
    return out


def _cell_chain() -> tuple[list[str], list[str]]:
    """The frames from base_link to scoop_tip and the joints between them, in the simulator's MJCF."""
    root = ET.fromstring(f"<root>{robot_body_xml()}</root>")
    parents = {child: parent for parent in root.iter() for child in parent}
    tip = next(e for e in root.iter("site") if e.get("name") == "scoop_tip")
    frames, joints, node = ["scoop_tip"], [], parents[tip]
    while node is not root:
        frames.append(node.get("name"))
        joints += [j.get("name") for j in node.findall("joint")]
        node = parents[node]
    return frames[::-1], joints[::-1]


# -- the controller -----------------------------------------------------------------------------
def test_the_controller_names_only_parameters_fzi_declares(controller):
    assert set(controller) <= FZI_NAMES, f"not declared by FZI: {sorted(set(controller) - FZI_NAMES)}"
    assert controller["type"] == "cartesian_compliance_controller/CartesianComplianceController"


def test_the_controllers_links_are_on_the_cells_chain_in_order(controller):
    frames, _ = _cell_chain()
    assert frames[0] == "base_link" and frames[-1] == "scoop_tip"
    sim = {p.name: p.default for p in SIM_CONTROLLER_PARAMETERS}
    driver = {p.name: p.default for p in DRIVER_PARAMETERS}
    # the frames our nodes stamp and read: targets and current_pose in base_link, poses of scoop_tip
    assert controller["robot_base_link"] == sim["robot_base_link"] == driver["base_frame"] == frames[0]
    assert controller["end_effector_link"] == sim["end_effector_link"] == frames[-1]
    assert controller["compliance_ref_link"] == "scoop_tip"  # where the simulator's impedance acts
    # FZI refuses a sensor or compliance link off the chain between base and end effector
    base, tip = frames.index(controller["robot_base_link"]), frames.index(controller["end_effector_link"])
    for key in ("ft_sensor_ref_link", "compliance_ref_link"):
        assert controller[key] in frames[base : tip + 1], f"{key} {controller[key]!r} is not on {frames}"
    # the wrench frame: the UR broadcaster's tool0_controller, the flange with the pendant's TCP at zero
    assert controller["ft_sensor_ref_link"] == "tool0" and frames[frames.index("tool0") + 1 :] == [
        "scoop",
        "scoop_tip",
    ], "scoop_tip must be fixed on tool0 (cell.T_flange_tip), with no joint between"


def test_the_controllers_joints_are_the_ur5e_joints_in_chain_order(controller):
    _, chain_joints = _cell_chain()
    assert controller["joints"] == list(UR5E.joint_names) == chain_joints
    assert controller["command_interfaces"] == ["position"]


def test_the_controller_publishes_its_state(controller):
    # ~/current_pose exists only with this flag (FZI's default is false); the driver needs it
    assert controller["solver.publish_state_feedback"] is True
    assert controller["solver.iterations"] >= 1 and 0.0 < controller["solver.error_scale"] <= 1.0


def test_the_controllers_stiffness_is_the_drivers_hard_preset(controller):
    stiffness = {k: v for k, v in controller.items() if k.startswith("stiffness.")}
    assert stiffness == stiffness_parameters(STIFFNESS_HARD)
    assert all(isinstance(v, float) for v in stiffness.values()), "FZI declares them as doubles"
    # the level the driver sets first (free space) and the simulator's start-up value
    assert {p.name: p.default for p in DRIVER_PARAMETERS}["transfer_stiffness"] == STIFFNESS_HARD
    sim = {p.name: p.default for p in SIM_CONTROLLER_PARAMETERS if p.name.startswith("stiffness.")}
    assert sim == stiffness
    # the soft preset the driver switches to lies in what the same names take
    assert set(stiffness_parameters(STIFFNESS_SOFT)) == set(stiffness)


def test_the_controllers_gains_are_positive(controller):
    gains = {k: v for k, v in controller.items() if k.startswith("pd_gains.")}
    assert {k.rsplit(".", 1)[0] for k in gains} == {f"pd_gains.{a}" for a in AXES}
    assert all(isinstance(v, float) and v >= 0.0 for v in gains.values())


# -- the camera ---------------------------------------------------------------------------------
def _profile(text: str) -> tuple[int, int, int]:
    """realsense-ros's <width>x<height>x<fps> (x, X or ',' between; spaces ignored)."""
    parts = re.split(r"[xX,]", text.replace(" ", ""))
    assert len(parts) == 3, f"{text!r} is not <width>x<height>x<fps>"
    w, h, fps = (int(p) for p in parts)
    return w, h, fps


def test_the_camera_aligns_and_syncs_depth_at_the_cells_image_size(realsense):
    assert realsense["align_depth.enable"] is True  # no aligned_depth_to_color topic without it
    assert realsense["enable_sync"] is True
    assert realsense["pointcloud.enable"] is False
    assert realsense["enable_color"] is True and realsense["enable_depth"] is True
    color = _profile(realsense["rgb_camera.color_profile"])
    depth = _profile(realsense["depth_module.depth_profile"])
    assert color[:2] == (CELL.camera_width, CELL.camera_height)
    assert depth == color, "depth at the colour's size and rate: every colour frame has its depth"
    assert realsense["rgb_camera.color_format"] == "RGB8" and realsense["depth_module.depth_format"] == "Z16"


def test_the_camera_keeps_the_default_names_capture_reads(realsense, graph):
    # rs_launch.py's camera_namespace and camera_name (both `camera`) give /camera/camera/...
    assert not {"camera_name", "camera_namespace"} & set(realsense)
    capture = _inline(graph["scoop_capture"])
    assert capture["color_topic"] == "/camera/camera/color/image_raw"
    assert capture["depth_topic"] == "/camera/camera/aligned_depth_to_color/image_raw"
    assert capture["camera_info_topic"] == "/camera/camera/color/camera_info"


# -- the graph ----------------------------------------------------------------------------------
def test_scoop_launch_loads_the_graph():
    specs = load_graph(GRAPH_YAML)
    installed = load_graph(resolve_graph("real_cell"))  # the name an operator gives scoop_launch
    assert [(s.package, s.executable, s.name) for s in installed] == [
        (s.package, s.executable, s.name) for s in specs
    ]
    share = pathlib.Path(resolve_graph("real_cell")).parent  # the vendor files installed beside it
    for path in (CONTROLLER_YAML, REALSENSE_YAML):
        assert (share / "vendor" / path.name).read_text() == path.read_text()
    for spec in specs:  # resolved as scoop_launch does: <prefix>/lib/<package>/<executable>
        assert executable_path(spec.package, spec.executable).is_file()
        setup = (ROOT / spec.package / "setup.py").read_text()
        assert f'"{spec.executable} = {spec.package}.{spec.executable}:main"' in setup


def test_the_graph_is_the_sim_graph_without_the_simulator(graph):
    sim = {n["name"]: n for n in yaml.safe_load((CONFIG / "sim_mission.yaml").read_text())["nodes"]}
    # the sim graph's one-shot controller switch is the operator's step on the real cell (README)
    steps = {name for name, node in sim.items() if node.get("one_shot")}
    assert steps == {"scoop_switch_controllers"}
    assert set(graph) == set(sim) - {"scoop_sim"} - steps, "the mission finds its servers by these names"
    for name, node in graph.items():
        assert (node["package"], node["executable"]) == (sim[name]["package"], sim[name]["executable"])


def test_every_tf_frame_has_one_parent_on_the_real_cell(graph, realsense):
    # the UR driver's robot_state_publisher owns the arm's links and (from the cell's URDF)
    # scoop_tip, its tcp_pose_broadcaster tool0_controller; realsense-ros's own tree would be a second parent of the optical frame
    tf = _inline(graph["scoop_tf"])
    assert tf["arm"] is False and tf["tool"] is False and tf["tool0_controller"] is False
    assert tf["calibration"] == "cell" and tf["camera_frame"] == "camera_color_optical_frame"
    assert realsense["publish_tf"] is False


def test_every_inline_parameter_is_one_the_node_declares(graph):
    for name, node in graph.items():
        module = importlib.import_module(f"{node['package']}.{node['executable']}")
        declared = {p.name for p in module.PARAMETERS} | {"use_sim_time"}
        unknown = set(_inline(node)) - declared
        assert not unknown, f"{name}: {sorted(unknown)} are not parameters of {module.__name__}"


def test_the_arm_driver_talks_to_the_ur_driver_and_fzi(graph, controller):
    driver = _inline(graph["scoop_arm_driver"])
    assert driver["use_sim_time"] is False
    assert driver["controller"] == f"/{CONTROLLER}"
    assert driver["base_frame"] == controller["robot_base_link"]
    # the UR driver's force_torque_sensor_broadcaster and io_and_status_controller (GPIO controller)
    assert driver["wrench_topic"] == "/force_torque_sensor_broadcaster/wrench"
    assert driver["zero_ft_service"] == "/io_and_status_controller/zero_ftsensor"
    for name in ("scoop_trajectory", "scoop_mission"):
        assert _inline(graph[name])["joint_states_topic"] == "/joint_states"  # joint_state_broadcaster
    assert not any(_inline(n).get("use_sim_time") for n in graph.values()), "no /clock on the real cell"
