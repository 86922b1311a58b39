"""The MJCF scene: tray, terrain height field, overhead RGB-D camera, lights and the UR5e.

The terrain is a MuJoCo height field (rendering only: it has no collisions, the soil model
computes the scoop-terrain interaction) with a 2D texture painted from the materials. The tray
floor and walls are boxes the scoop collides with.
"""

from __future__ import annotations

import math

import mujoco

from scoop_description import CELL
from scoop_description.transforms import matrix_from_pose
from scoop_sim.robot import robot_body_xml, robot_defaults_xml
from scoop_sim.terrain import MAX_ELEVATION

TIMESTEP = 0.004  # s, physics step
TEXEL = 0.002  # m, terrain texture resolution


def camera_fovy(height: int) -> float:
    """Vertical field of view (deg) of the overhead camera at an image height (cell intrinsics)."""
    fy = CELL.camera_fy * height / CELL.camera_height
    return math.degrees(2.0 * math.atan(0.5 * height / fy))


def scene_xml(nx: int, ny: int, width: int = 640, height: int = 480, timestep: float = TIMESTEP) -> str:
    """Scene MJCF for a terrain grid of nx x ny vertices and a camera image of width x height."""
    sx, sy, sz = CELL.tray_size
    T_cam = matrix_from_pose(CELL.T_tray_camera)
    # MuJoCo cameras look along their -z with y up; the optical frame looks along +z with y down
    x_axis, y_axis = T_cam[:3, 0], -T_cam[:3, 1]
    cam_pos = T_cam[:3, 3]
    wall = 0.01
    tex_w, tex_h = round(sx / TEXEL), round(sy / TEXEL)
    walls = "".join(
        f'<geom name="tray_wall_{n}" class="tray" type="box" size="{hx:.4g} {hy:.4g} {sz / 2:.4g}" '
        f'pos="{px:.4g} {py:.4g} {sz / 2:.4g}"/>'
        for n, hx, hy, px, py in (
            ("px", wall / 2, sy / 2 + wall, sx / 2 + wall / 2, 0.0),
            ("nx", wall / 2, sy / 2 + wall, -sx / 2 - wall / 2, 0.0),
            ("py", sx / 2 + wall, wall / 2, 0.0, sy / 2 + wall / 2),
            ("ny", sx / 2 + wall, wall / 2, 0.0, -sy / 2 - wall / 2),
        )
    )
    return f"""
<mujoco model="scoop_cell">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{timestep}" integrator="implicitfast" cone="elliptic"/>
  <visual>
    <global offwidth="{max(width, 640)}" offheight="{max(height, 480)}"/>
    <quality shadowsize="0"/>
    <map znear="0.01" zfar="5"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.45 0.45 0.45" specular="0.05 0.05 0.05"/>
  </visual>
  <default>
    <default class="tray"><geom contype="2" conaffinity="1" rgba="0.35 0.33 0.30 1" group="1"/></default>
    {robot_defaults_xml()}
  </default>
  <asset>
    <hfield name="terrain" nrow="{ny}" ncol="{nx}" size="{sx / 2:.6g} {sy / 2:.6g} {MAX_ELEVATION:.6g} 0.005"/>
    <texture name="terrain_tex" type="2d" width="{tex_w}" height="{tex_h}" builtin="flat" rgb1="0.8 0.7 0.5"/>
    <material name="terrain_mat" texture="terrain_tex" texrepeat="1 1" texuniform="false" specular="0.05"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0.3 -0.3 2.0" dir="-0.15 0.15 -1" directional="true" castshadow="false"
           diffuse="0.5 0.5 0.5"/>
    <geom name="ground" type="plane" size="2 2 0.1" pos="0 0 -0.02" rgba="0.5 0.5 0.52 1" contype="0"
          conaffinity="0"/>
    <geom name="tray_floor" class="tray" type="box" size="{sx / 2 + wall:.4g} {sy / 2 + wall:.4g} 0.01"
          pos="0 0 -0.01"/>
    {walls}
    <geom name="terrain" type="hfield" hfield="terrain" material="terrain_mat" contype="0" conaffinity="0"
          group="0"/>
    <camera name="overhead" pos="{cam_pos[0]:.6g} {cam_pos[1]:.6g} {cam_pos[2]:.6g}"
            xyaxes="{x_axis[0]:.6g} {x_axis[1]:.6g} {x_axis[2]:.6g} {y_axis[0]:.6g} {y_axis[1]:.6g} {y_axis[2]:.6g}"
            fovy="{camera_fovy(height):.8g}"/>
    {robot_body_xml()}
  </worldbody>
</mujoco>
"""


def build_model(
    nx: int, ny: int, width: int = 640, height: int = 480, timestep: float = TIMESTEP
) -> mujoco.MjModel:
    """Compile the scene."""
    return mujoco.MjModel.from_xml_string(scene_xml(nx, ny, width, height, timestep))
