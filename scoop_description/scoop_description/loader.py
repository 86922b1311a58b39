"""The one loader of the cell's description: ``config/cell.yaml`` and ``config/ur5e.yaml``.

Both files are installed in this package's share directory; the nodes get cell.yaml as a ROS
parameter file (``package://scoop_description/config/cell.yaml``) and every pure core reads
the numbers here, so no other source file repeats one of them. Pure Python (yaml, numpy),
no ROS graph.

Poses are (x, y, z, roll, pitch, yaw) in m and rad with fixed-axis XYZ angles, as in
cell.yaml; the tray frame has its origin at the centre of the tray floor, z up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

__all__ = [
    "CELL",
    "UR5E",
    "CellDescription",
    "DescriptionError",
    "UR5eDescription",
    "config_path",
    "load_cell",
    "load_ur5e",
]

Pose6 = tuple[float, float, float, float, float, float]


class DescriptionError(Exception):
    """The one exception base of scoop_description: a description file missing or malformed."""


def config_path(name: str) -> Path:
    """Path of ``config/<name>`` in scoop_description's installed share directory."""
    try:
        share = Path(get_package_share_directory("scoop_description"))
    except PackageNotFoundError as exc:
        raise DescriptionError(
            "scoop_description is not installed: build the workspace (tools/bootstrap.sh) and "
            "source tools/env.sh"
        ) from exc
    return share / "config" / name


def _read(path: Path) -> dict:
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise DescriptionError(f"cannot read {path}: {exc}") from exc
    if not isinstance(data, dict):
        raise DescriptionError(f"{path}: expected a mapping at the top level")
    return data


def _floats(path: Path, name: str, value: object, n: int) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in value)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        out = ()
    if len(out) != n or not all(math.isfinite(v) for v in out):
        raise DescriptionError(f"{path}: {name} must be {n} finite numbers, got {value!r}")
    return out


@dataclass(frozen=True)
class CellDescription:
    """The cell's frames and sizes (cell.yaml), in the tray frame; m, rad, px.

    Attributes:
        tray_size: inner length (x), width (y), wall height (z) of the tray, m.
        T_tray_base: UR5e base_link in the tray frame (pose vector).
        T_tray_camera: the camera's optical frame in the tray frame (pose vector).
        camera_width, camera_height: px of the image the intrinsics below are for.
        camera_fx, camera_fy, camera_cx, camera_cy: pinhole intrinsics, px.
        T_flange_tip: the tool frame scoop_tip on the flange tool0 (pose vector).
        scoop_width: blade width, m.
        T_tray_measure: the measuring pose of scoop_tip in the tray frame (pose vector).
        q_observe: (6,) rad, UR5e joints of the observing pose (the arm out of the camera's view).
        default_max_force: N, force limit on a scoop whose ExecuteScoop goal gives none.
        retract_height, retract_speed: m and m/s of the straight-up pull-out after an abort.
        state_timeout: s, the largest age of current_pose and of the wrench while streaming.
    """

    tray_size: tuple[float, float, float]
    T_tray_base: Pose6
    T_tray_camera: Pose6
    camera_width: int
    camera_height: int
    camera_fx: float
    camera_fy: float
    camera_cx: float
    camera_cy: float
    T_flange_tip: Pose6
    scoop_width: float
    T_tray_measure: Pose6
    q_observe: Pose6
    default_max_force: float
    retract_height: float
    retract_speed: float
    state_timeout: float

    def intrinsics(self, width: int | None = None, height: int | None = None) -> np.ndarray:
        """3x3 camera matrix K for an image of width x height px (scaled from the cell's size)."""
        w = self.camera_width if width is None else width
        h = self.camera_height if height is None else height
        sx, sy = w / self.camera_width, h / self.camera_height
        return np.array(
            [
                [self.camera_fx * sx, 0.0, (self.camera_cx + 0.5) * sx - 0.5],
                [0.0, self.camera_fy * sy, (self.camera_cy + 0.5) * sy - 0.5],
                [0.0, 0.0, 1.0],
            ]
        )


def load_cell(path: Path | str | None = None) -> CellDescription:
    """Read cell.yaml (default: the installed one) into a :class:`CellDescription`.

    Raises DescriptionError naming the file and the parameter when one is missing or malformed.
    """
    path = Path(path) if path is not None else config_path("cell.yaml")
    try:
        p = _read(path)["/**"]["ros__parameters"]
    except (KeyError, TypeError) as exc:
        raise DescriptionError(f"{path}: expected '/**: ros__parameters:' ({exc})") from exc

    def get(name: str) -> object:
        if name not in p:
            raise DescriptionError(f"{path}: parameter {name} is missing")
        return p[name]

    def pose(name: str) -> Pose6:
        return _floats(path, name, get(name), 6)  # type: ignore[return-value]

    def number(name: str) -> float:
        return _floats(path, name, [get(name)], 1)[0]

    size = _floats(path, "tray.size", get("tray.size"), 3)
    return CellDescription(
        tray_size=size,  # type: ignore[arg-type]
        T_tray_base=pose("cell.T_tray_base"),
        T_tray_camera=pose("cell.T_tray_camera"),
        camera_width=int(number("camera.width")),
        camera_height=int(number("camera.height")),
        camera_fx=number("camera.fx"),
        camera_fy=number("camera.fy"),
        camera_cx=number("camera.cx"),
        camera_cy=number("camera.cy"),
        T_flange_tip=pose("cell.T_flange_tip"),
        scoop_width=number("scoop.width"),
        T_tray_measure=pose("cell.T_tray_measure"),
        q_observe=pose("cell.q_observe"),
        default_max_force=number("default_max_force"),
        retract_height=number("retract_height"),
        retract_speed=number("retract_speed"),
        state_timeout=number("state_timeout"),
    )


@dataclass(frozen=True)
class UR5eDescription:
    """The UR5e's kinematic model (ur5e.yaml).

    Attributes:
        dh_a, dh_d: (6,) standard DH link lengths and offsets, m.
        dh_alpha: (6,) DH link twists, rad.
        joint_names: the six joints in the UR ROS driver's order.
        joint_lower, joint_upper: (6,) position limits, rad.
    """

    dh_a: tuple[float, ...]
    dh_d: tuple[float, ...]
    dh_alpha: tuple[float, ...]
    joint_names: tuple[str, ...]
    joint_lower: tuple[float, ...]
    joint_upper: tuple[float, ...]


def load_ur5e(path: Path | str | None = None) -> UR5eDescription:
    """Read ur5e.yaml (default: the installed one) into a :class:`UR5eDescription`."""
    path = Path(path) if path is not None else config_path("ur5e.yaml")
    data = _read(path)
    try:
        dh, joints = data["dh"], data["joints"]
        names = tuple(str(n) for n in joints["names"])
        raw = (dh["a"], dh["d"], dh["alpha"], joints["lower"], joints["upper"])
    except (KeyError, TypeError) as exc:
        raise DescriptionError(
            f"{path}: expected dh.{{a, d, alpha}} and joints.{{names, lower, upper}}"
        ) from exc
    if len(names) != 6:
        raise DescriptionError(f"{path}: joints.names must name 6 joints, got {len(names)}")
    a, d, alpha, lower, upper = (
        _floats(path, key, value, 6)
        for key, value in zip(("dh.a", "dh.d", "dh.alpha", "joints.lower", "joints.upper"), raw, strict=True)
    )
    return UR5eDescription(a, d, alpha, names, lower, upper)


CELL = load_cell()
"""The installed cell.yaml."""

UR5E = load_ur5e()
"""The installed ur5e.yaml."""
