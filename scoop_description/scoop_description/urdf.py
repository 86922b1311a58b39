"""The cell as a URDF, generated from the workspace's one description (ur5e.yaml, cell.yaml).

``scoop_description_urdf [--out FILE]`` (or :func:`cell_urdf`) writes a robot whose chain is
the planner's and the simulator's: ``base_link`` (root) -> ``base`` (UR's DH base, turned by pi)
-> six revolute joints with the UR driver's names -> ``tool0`` (DH frame 6, the flange) ->
``scoop_tip`` (cell.yaml's tool frame), plus ``base_link`` -> ``tray`` -> the camera's optical
frame. Each revolute joint turns about its own z; joint i's fixed origin is DH link i-1's
``Tz(d) Tx(a) Rx(alpha)``, so the links ``dh_1`` .. ``dh_6`` are the DH joint frames (not
ur_description's link frames, whose orientations differ; only ``base``, ``tool0`` and the
joint names are UR's). Boxes stand for the tray and the scoop; the arm has no visuals.

Uses: a fixed frame tree for RViz / Foxglove without ur_description, and the chain links a
compliance controller needs (``robot_base_link`` base_link, ``end_effector_link`` scoop_tip).
On the real cell, attach scoop_tip to ur_description's tool0 with the fixed joint printed by
``--tool-joint`` instead. Pure Python (numpy, xml); no ROS graph.
"""

from __future__ import annotations

import argparse
import math
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from scoop_description.kinematics import T_BASELINK_BASE, dh_transform
from scoop_description.loader import CELL, UR5E, CellDescription, UR5eDescription
from scoop_description.tf_tree import CAMERA_FRAME, SCOOP_TIP, TOOL0, TRAY, UR_BASE, static_transforms
from scoop_description.transforms import matrix_from_pose, rot_z, transform

__all__ = ["cell_urdf", "link_transform", "rpy_from_matrix", "tool_joint_xml"]

WALL = 0.02  # m, the tray's walls and floor as drawn (the planner's collision model uses the same)
SCOOP_BOX = ((-0.12, -0.04, 0.0), (0.0, 0.04, 0.04))  # m, in scoop_tip (the collision model's box)


def rpy_from_matrix(T: np.ndarray) -> tuple[float, float, float]:
    """URDF roll, pitch, yaw (rad; R = Rz(yaw) Ry(pitch) Rx(roll)) of a (4, 4) or (3, 3) matrix.

    The angles of ``transforms.pose_from_matrix``, without its warning at gimbal lock, which the
    cell's own tool joint (pitch -pi/2) hits: there the whole turn about z goes into yaw."""
    R = np.asarray(T, dtype=float)[:3, :3]
    cos_pitch = math.hypot(R[0, 0], R[1, 0])
    pitch = math.atan2(-R[2, 0], cos_pitch)  # atan2, not asin: exact near pitch = +-pi/2
    if cos_pitch > 1e-12:
        roll, yaw = math.atan2(R[2, 1], R[2, 2]), math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: put the whole turn about z into yaw
        roll, yaw = 0.0, math.atan2(-R[0, 1], R[1, 1])
    return roll, pitch, yaw


def _number(v: float) -> str:
    """The shortest text that reads back as the same float (no -0)."""
    return repr(float(v) + 0.0)


def _origin(parent: ET.Element, T: np.ndarray) -> None:
    xyz = " ".join(_number(v) for v in np.asarray(T, dtype=float)[:3, 3])
    rpy = " ".join(_number(v) for v in rpy_from_matrix(T))
    ET.SubElement(parent, "origin", xyz=xyz, rpy=rpy)


def _fixed(robot: ET.Element, name: str, parent: str, child: str, T: np.ndarray) -> None:
    joint = ET.SubElement(robot, "joint", name=name, type="fixed")
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    _origin(joint, T)


def _box(link: ET.Element, lo: tuple[float, ...], hi: tuple[float, ...], rgba: str) -> None:
    visual = ET.SubElement(link, "visual")
    centre = (np.asarray(lo) + np.asarray(hi)) / 2.0
    _origin(visual, transform(np.eye(3), centre))
    geometry = ET.SubElement(visual, "geometry")
    ET.SubElement(geometry, "box", size=" ".join(f"{v:.6g}" for v in np.asarray(hi) - np.asarray(lo)))
    material = ET.SubElement(visual, "material", name=f"{link.get('name')}_{len(link)}")
    ET.SubElement(material, "color", rgba=rgba)


def _tray_boxes(link: ET.Element, size: tuple[float, ...]) -> None:
    hx, hy, h, t = size[0] / 2.0, size[1] / 2.0, size[2], WALL
    grey = "0.6 0.6 0.6 1"
    _box(link, (-hx - t, -hy - t, -t), (hx + t, hy + t, 0.0), grey)  # floor
    _box(link, (hx, -hy - t, 0.0), (hx + t, hy + t, h), grey)
    _box(link, (-hx - t, -hy - t, 0.0), (-hx, hy + t, h), grey)
    _box(link, (-hx, hy, 0.0), (hx, hy + t, h), grey)
    _box(link, (-hx, -hy - t, 0.0), (hx, -hy, h), grey)


def cell_urdf(cell: CellDescription = CELL, robot: UR5eDescription = UR5E, name: str = "scoop_cell") -> str:
    """The cell's URDF text (see the module docstring for its tree)."""
    static = {edge.child: edge for edge in static_transforms(cell)}
    root = ET.Element("robot", name=name)
    for link in (
        "base_link",
        UR_BASE,
        TRAY,
        CAMERA_FRAME,
        TOOL0,
        SCOOP_TIP,
        *(f"dh_{i}" for i in range(1, 7)),
    ):
        ET.SubElement(root, "link", name=link)
    links = {e.get("name"): e for e in root.findall("link")}
    _tray_boxes(links[TRAY], tuple(cell.tray_size))
    _box(links[SCOOP_TIP], *SCOOP_BOX, "0.8 0.5 0.2 1")
    _fixed(root, "base_link-base_fixed_joint", "base_link", UR_BASE, T_BASELINK_BASE)
    _fixed(root, "base_link-tray_fixed_joint", "base_link", TRAY, static[TRAY].matrix)
    _fixed(root, "tray-camera_fixed_joint", TRAY, CAMERA_FRAME, static[CAMERA_FRAME].matrix)
    parent = UR_BASE
    for i in range(6):
        joint = ET.SubElement(root, "joint", name=robot.joint_names[i], type="revolute")
        ET.SubElement(joint, "parent", link=parent)
        ET.SubElement(joint, "child", link=f"dh_{i + 1}")
        offset = (
            np.eye(4) if i == 0 else dh_transform(robot.dh_a[i - 1], robot.dh_d[i - 1], robot.dh_alpha[i - 1])
        )
        _origin(joint, offset)
        ET.SubElement(joint, "axis", xyz="0 0 1")
        ET.SubElement(
            joint,
            "limit",
            lower=f"{robot.joint_lower[i]:.10g}",
            upper=f"{robot.joint_upper[i]:.10g}",
            effort="150" if i < 3 else "28",  # N m, UR5e's rated joint torques (size 3 and 1 joints)
            velocity="3.14159",  # rad/s, UR5e's joint speed limit
        )
        parent = f"dh_{i + 1}"
    _fixed(
        root,
        "flange-tool0_fixed_joint",
        parent,
        TOOL0,
        dh_transform(robot.dh_a[5], robot.dh_d[5], robot.dh_alpha[5]),
    )
    _fixed(root, "tool0-scoop_tip_fixed_joint", TOOL0, SCOOP_TIP, static[SCOOP_TIP].matrix)
    ET.indent(root)
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def link_transform(
    urdf: str, q: np.ndarray, link: str, joint_names: tuple[str, ...] = UR5E.joint_names
) -> np.ndarray:
    """``T_root_link`` (4, 4) of a URDF's ``link`` for joints ``q`` (rad, in ``joint_names``
    order), walking its joints: each fixed origin, then the revolute turn about the axis z.

    Raises:
        ValueError: a revolute joint about another axis, or a joint of the chain not in joint_names.
    """
    root = ET.fromstring(urdf)
    by_child = {j.find("child").get("link"): j for j in root.findall("joint")}
    angles = dict(zip(joint_names, np.asarray(q, dtype=float), strict=True))
    chain = []
    while link in by_child:
        chain.append(by_child[link])
        link = by_child[link].find("parent").get("link")
    T = np.eye(4)
    for joint in reversed(chain):
        o = joint.find("origin")
        T = T @ matrix_from_pose([float(v) for v in (*o.get("xyz").split(), *o.get("rpy").split())])
        if joint.get("type") == "revolute":
            if joint.find("axis").get("xyz") != "0 0 1" or joint.get("name") not in angles:
                raise ValueError(f"joint {joint.get('name')}: expected one of {joint_names} about 0 0 1")
            T = T @ transform(rot_z(angles[joint.get("name")]), np.zeros(3))
    return T


def tool_joint_xml(cell: CellDescription = CELL) -> str:
    """The fixed joint ``tool0 -> scoop_tip`` to add to ur_description's UR5e on the real cell."""
    joint = ET.Element("joint", name="tool0-scoop_tip_fixed_joint", type="fixed")
    ET.SubElement(joint, "parent", link=TOOL0)
    ET.SubElement(joint, "child", link=SCOOP_TIP)
    _origin(joint, {e.child: e for e in static_transforms(cell)}[SCOOP_TIP].matrix)
    ET.indent(joint)
    return f'<link name="{SCOOP_TIP}"/>\n' + ET.tostring(joint, encoding="unicode") + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scoop_description_urdf", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=None, help="write the URDF here (default: standard output)")
    ap.add_argument(
        "--tool-joint", action="store_true", help="print only the tool0 -> scoop_tip link and joint"
    )
    args = ap.parse_args(argv)
    text = tool_joint_xml() if args.tool_joint else cell_urdf()
    if args.out is None:
        sys.stdout.write(text)
        return 0
    try:
        args.out.write_text(text)
    except OSError as err:
        print(f"scoop_description_urdf: cannot write {args.out}: {err.strerror}", file=sys.stderr)
        return 2
    print(f"scoop_description_urdf: wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
