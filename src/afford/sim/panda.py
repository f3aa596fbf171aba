"""The project's own Franka Panda MJCF, built from the numbers in :mod:`afford.panda`.

Kinematics, joint limits, the hand's offset and finger travel are :mod:`afford.panda`'s
(Franka's DH table and datasheet values). Collision geometry is primitives only
(capsules, cylinders and boxes); masses are rounded published link masses. The Franka
Hand is a parallel-jaw gripper with 2 x 40 mm finger travel (80 mm stroke) and its TCP
103.4 mm beyond the flange.

Site names other modules rely on (a user MJCF must expose the same): ``tcp`` (tool
centre point between the fingertips), ``base`` (robot base), finger geoms named
``left_pad``/``right_pad``, joints ``joint1..7`` and ``finger_left``/``finger_right``.
"""

from __future__ import annotations

import numpy as np

from afford.panda import DH, FINGER_TRAVEL, FLANGE_D, HAND_YAW, Q_MAX, Q_MIN, TAU_MAX, TCP_OFFSET
from afford.sim.mjcf import vec

LINK_MASS = (4.97, 0.65, 3.23, 3.59, 1.23, 1.67, 0.74)
HAND_MASS = 0.73

ROBOT_CONTYPE = 4  # collision bits: 1 static world, 2 objects, 4 robot
ROBOT_CONAFFINITY = 1 | 2


def _quat_rx(alpha: float) -> np.ndarray:
    return np.array([np.cos(alpha / 2), np.sin(alpha / 2), 0.0, 0.0])


def _link_child_offsets() -> list[np.ndarray]:
    """Origin of link i+1 in the frame of link i (the next DH row), i = 1..7."""
    out = []
    rows = list(DH[1:]) + [(0.0, FLANGE_D, 0.0)]
    for a, d, alpha in rows:
        out.append(np.array([a, -np.sin(alpha) * d, np.cos(alpha) * d]))
    return out


def _capsule(p0, p1, radius: float, name: str = "", mass: float | None = None) -> str:
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    if np.linalg.norm(p1 - p0) < 1e-6:
        return _sphere(p0, radius, name, mass)
    m = f' mass="{mass:.4g}"' if mass is not None else ""
    n = f' name="{name}"' if name else ""
    return (
        f'<geom{n} class="robot" type="capsule" fromto="{vec(p0, 10)} {vec(p1, 10)}" '
        f'size="{radius:.4g}"{m}/>'
    )


def _sphere(p, radius: float, name: str = "", mass: float | None = None) -> str:
    m = f' mass="{mass:.4g}"' if mass is not None else ""
    n = f' name="{name}"' if name else ""
    return f'<geom{n} class="robot" type="sphere" pos="{vec(p, 10)}" size="{radius:.4g}"{m}/>'


def panda_defaults() -> str:
    """``<default>`` classes used by :func:`panda_body`."""
    return f"""
    <default class="robot">
      <geom contype="{ROBOT_CONTYPE}" conaffinity="{ROBOT_CONAFFINITY}" rgba="0.92 0.92 0.95 1"
            friction="1 0.005 0.0001" condim="3" density="0"/>
      <joint damping="0.5" armature="0.1"/>
    </default>
    <default class="finger">
      <geom contype="{ROBOT_CONTYPE}" conaffinity="{ROBOT_CONAFFINITY}" rgba="0.2 0.2 0.2 1"
            friction="1.5 0.01 0.001" condim="4" solref="0.004 1" solimp="0.95 0.99 0.001"/>
      <joint damping="5" armature="0.01"/>
    </default>"""


def panda_body(name: str = "panda") -> str:
    """The arm + hand as a nested ``<body>`` chain (without the base body itself).

    Geometry per link: a capsule along the link to the next joint origin plus a
    housing capsule along the joint axis, radii close to the real arm's.
    """
    offsets = _link_child_offsets()
    radii = (0.065, 0.06, 0.06, 0.055, 0.055, 0.05, 0.045)
    parts = []
    parents_offset = np.array([0.0, 0.0, DH[0][1]])  # link1 origin in base frame
    pos, quat = parents_offset, _quat_rx(DH[0][2])
    for i in range(7):
        r = radii[i]
        off = offsets[i]
        geoms = [
            _capsule([0, 0, -0.06], [0, 0, 0.06], r, mass=LINK_MASS[i]),
            _capsule([0, 0, 0], off, r * 0.9),
        ]
        if i == 0:
            # shoulder column down to the base
            geoms.append(_capsule([0, 0, -0.2], [0, 0, 0], r))
        if i == 4:
            # the forearm has a long offset column toward the wrist
            geoms.append(_capsule([0, 0, -0.22], [0, 0, 0], 0.045))
        q_lo, q_hi = Q_MIN[i], Q_MAX[i]
        parts.append(
            f'<body name="link{i + 1}" pos="{vec(pos, 10)}" quat="{vec(quat, 10)}">'
            f'<joint name="joint{i + 1}" class="robot" axis="0 0 1" '
            f'range="{q_lo:.5f} {q_hi:.5f}" limited="true"/>' + "".join(geoms)
        )
        if i + 1 < 7:
            pos, quat = off, _quat_rx(DH[i + 1][2])
    # Flange -> hand, rotated -45 deg about z like the real Franka Hand.
    half = HAND_YAW / 2
    hand_quat = np.array([np.cos(half), 0.0, 0.0, np.sin(half)])
    hand = f"""
      <body name="hand" pos="0 0 {FLANGE_D}" quat="{vec(hand_quat, 10)}">
        <inertial pos="0 0 0.03" mass="{HAND_MASS}" diaginertia="0.002 0.0005 0.002"/>
        <geom name="palm" class="robot" type="box" pos="0 0 0.03" size="0.025 0.1 0.028"
              rgba="0.95 0.95 0.95 1" mass="0"/>
        <geom class="robot" type="cylinder" pos="0 0 0.003" size="0.04 0.004" mass="0"/>
        <site name="tcp" pos="0 0 {TCP_OFFSET}" size="0.004" rgba="1 0 0 1"/>
        <camera name="wrist" pos="0.07 0 0.02" xyaxes="0 -1 0 -0.866 0 -0.5" fovy="75"/>
        <body name="finger_left" pos="0 0 0.0584">
          <inertial pos="0 0.01 0.027" mass="0.015" diaginertia="2e-5 2e-5 5e-6"/>
          <joint name="finger_left" class="finger" type="slide" axis="0 1 0"
                 range="0 {FINGER_TRAVEL}" limited="true"/>
          <geom name="left_pad" class="finger" type="box" pos="0 0.006 0.0275"
                size="0.01 0.006 0.0275"/>
        </body>
        <body name="finger_right" pos="0 0 0.0584">
          <inertial pos="0 -0.01 0.027" mass="0.015" diaginertia="2e-5 2e-5 5e-6"/>
          <joint name="finger_right" class="finger" type="slide" axis="0 -1 0"
                 range="0 {FINGER_TRAVEL}" limited="true"/>
          <geom name="right_pad" class="finger" type="box" pos="0 -0.006 0.0275"
                size="0.01 0.006 0.0275"/>
        </body>
      </body>"""
    return "".join(parts) + hand + "</body>" * 7


def panda_actuators() -> str:
    """Torque motors on the arm joints (the controller computes torques), a position
    servo on the coupled fingers (force-limited like the Franka Hand's 70 N)."""
    motors = "".join(
        f'<motor name="motor{i + 1}" joint="joint{i + 1}" ctrlrange="{-TAU_MAX[i]} {TAU_MAX[i]}" '
        f'ctrllimited="true"/>'
        for i in range(7)
    )
    grip = (
        f'<position name="gripper" joint="finger_left" kp="2000" kv="40" '
        f'ctrlrange="0 {FINGER_TRAVEL}" forcerange="-70 70" forcelimited="true"/>'
    )
    return motors + grip


def panda_equality() -> str:
    return '<joint joint1="finger_left" joint2="finger_right" polycoef="0 1 0 0 0"/>'
