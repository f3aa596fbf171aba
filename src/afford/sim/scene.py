"""Assemble the tea-serving MJCF: table, Panda on a (mocap) base, tea set, cameras,
marker textures, grasp welds and the visual-only tea stream."""

from __future__ import annotations

import numpy as np

from afford.sim import objects as ob
from afford.sim import panda
from afford.sim.markers import MARKERS, marker_png
from afford.sim.mjcf import vec

PHYSICS_DT = 0.002
N_DROPS = 40  # visual spheres that show the tea stream
TABLE_HALF = (0.5, 0.7, 0.02)
TABLE_CENTER_X = 0.45
GRASPABLE = ("cup", "teapot", "spoon")
CAMERAS = {
    # name: (pos, lookat, fovy)
    "front": ((1.0, 0.0, 0.6), (0.45, 0.0, 0.02), 55.0),
    "side": ((0.5, -0.95, 0.6), (0.5, 0.0, 0.05), 55.0),
}


def _camera_xml(name: str, pos, lookat, fovy: float) -> str:
    pos, lookat = np.asarray(pos, float), np.asarray(lookat, float)
    fwd = lookat - pos
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    return f'<camera name="{name}" pos="{vec(pos)}" xyaxes="{vec(right)} {vec(up)}" fovy="{fovy}"/>'


# A driven base's planar joints (x, y along the world's axes, then yaw). A mocap base is
# moved by teleporting, so the contact solver sees the arm's joints compensating the drive
# as the fingers' own motion: a pinch held still in the world dragged the cup it closed on
# round by 15-36 deg. On joints the base's velocity is part of every link's.
BASE_JOINTS = ("base_x", "base_y", "base_yaw")
# so large the arm's reactions do not move the base within a physics step (TeaPhysics sets
# its pose and velocity every step)
BASE_ARMATURE = 1e5


def _base_joints_xml() -> str:
    axes = ("slide", "1 0 0"), ("slide", "0 1 0"), ("hinge", "0 0 1")
    return ('<inertial pos="0 0 0.07" mass="20" diaginertia="0.1 0.1 0.1"/>' + "".join(
        f'<joint name="{n}" type="{t}" axis="{a}" armature="{BASE_ARMATURE:g}" damping="0"/>'
        for n, (t, a) in zip(BASE_JOINTS, axes, strict=True)))


def build_scene(cup: int = 0, teapot: int = 0, markers: bool = True,
                robot_xml: str | None = None, physics_dt: float = PHYSICS_DT,
                mobile_base: bool = False):
    """Return ``(xml, assets)`` for ``mujoco.MjModel.from_xml_string``.

    The robot's base is a mocap body, or with ``mobile_base`` a body on planar joints
    (:data:`BASE_JOINTS`) that ``TeaPhysics`` drives.

    Object bodies are created at placeholder poses; ``TeaWorld.reset`` places them
    through their free joints, so one compiled model serves every episode.
    """
    cp, tp = ob.cup_params(cup), ob.teapot_params(teapot)
    assets = {}
    mat: dict[str, dict[int, str]] = {}  # object -> marker id -> material
    tex_xml = []
    if markers:
        for name, placements in MARKERS.items():
            for mid, _ in placements:
                fname = f"aruco_{mid}.png"
                assets[fname] = marker_png(mid)
                tex_xml.append(f'<texture name="tex_aruco{mid}" type="2d" file="{fname}"/>'
                               f'<material name="mat_aruco{mid}" texture="tex_aruco{mid}"/>')
                mat.setdefault(name, {})[mid] = f"mat_aruco{mid}"
    far = [(5.0 + i, 5.0, 0.1) for i in range(5)]
    robot = robot_xml if robot_xml is not None else panda.panda_body()
    drops = "".join(
        f'<body name="drop{i}" mocap="true" pos="0 0 -1"><geom class="vis" type="sphere" '
        f'size="0.004" rgba="0.6 0.35 0.1 0.9"/></body>' for i in range(N_DROPS)
    )
    cams = "".join(_camera_xml(n, *c) for n, c in CAMERAS.items())
    base_attrs, base_joints = ('', _base_joints_xml()) if mobile_base else ('mocap="true"', '')
    welds = "".join(
        f'<weld name="grasp_{o}" body1="hand" body2="{o}" active="false" '
        f'relpose="0 0 0 1 0 0 0" solref="0.004 1"/>' for o in GRASPABLE
    )
    # the sugar holds the standing teaspoon until the gripper takes it (world._attach)
    welds += ('<weld name="sugar_holds_spoon" body1="bowl" body2="spoon" active="false" '
              'relpose="0 0 0 1 0 0 0" solref="0.004 1"/>')
    xml = f"""
<mujoco model="teaworld">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{physics_dt}" integrator="implicitfast" cone="pyramidal"
          impratio="1">
    <flag warmstart="enable"/>
  </option>
  <size memory="20M"/>
  <visual>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.5 0.5 0.5" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.78 0.7" rgb2="0.78 0.74 0.66"
             width="64" height="64"/>
    <material name="table_mat" texture="grid" texrepeat="8 8"/>
    {"".join(tex_xml)}
  </asset>
  <default>
    <site group="4" rgba="1 0 0 0.5"/>
    {panda.panda_defaults()}
    {ob.object_defaults()}
  </default>
  <worldbody>
    <light pos="0.5 0 2.0" dir="0 0 -1" directional="true" castshadow="false" diffuse="0.5 0.5 0.5"/>
    <geom name="floor" type="plane" pos="0 0 -0.75" size="3 3 0.1" rgba="0.3 0.3 0.32 1"
          contype="1" conaffinity="6"/>
    <geom name="table" type="box" pos="{TABLE_CENTER_X} 0 {-TABLE_HALF[2]}" size="{vec(TABLE_HALF)}"
          material="table_mat" contype="1" conaffinity="6" friction="0.8 0.005 0.0001"/>
    {cams}
    <body name="base" {base_attrs} pos="0 0 0">
      {base_joints}
      <geom name="base_g" class="robot" type="cylinder" size="0.09 0.07" pos="0 0 0.07"
            contype="0" conaffinity="0"/>
      <site name="base" pos="0 0 0" size="0.005"/>
      {robot}
    </body>
    <body name="place_spot" mocap="true" pos="{vec(far[0])}">
      <geom class="vis" type="cylinder" size="0.05 0.0005" rgba="0.2 0.6 0.2 0.5"/>
      <site name="teapot_place" pos="0 0 0" size="0.003"/>
    </body>
    {ob.cup_body(cp, far[2], 0.0, mat.get("cup"))}
    {ob.saucer_body(far[3], 0.0, mat.get("saucer"))}
    {ob.teapot_body(tp, far[4], 0.0, mat.get("teapot"))}
    {ob.bowl_body((6.0, 6.0, 0.0), 0.0, mat.get("bowl"))}
    {ob.spoon_body((7.0, 6.0, 0.1), 0.0)}
    {drops}
  </worldbody>
  <contact>
    <exclude body1="link1" body2="base"/>
  </contact>
  <equality>
    {panda.panda_equality()}
    {welds}
  </equality>
  <actuator>
    {panda.panda_actuators()}
  </actuator>
</mujoco>"""
    return xml, assets
