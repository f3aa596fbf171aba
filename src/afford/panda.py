"""The Franka Panda as numbers: kinematics, limits, home pose and tool centre (numpy only).

The one home of what a Panda is, on the ground floor of the package: the simulator
builds its MJCF from it (:mod:`afford.sim.panda`), its physics checks the joint limits
and its controller homes with it (:mod:`afford.sim.world`, :mod:`afford.sim.controller`),
and the real-robot side reads the same numbers (:mod:`afford.robots.franka`'s default
flange-to-TCP offset, :mod:`afford.robots.panda_limits`' joint-limit check). It imports
nothing of afford, so every package may import it.

Kinematics: Franka's modified (Craig) Denavit-Hartenberg table; each row gives the
transform from link i-1 to link i as ``RotX(alpha) TransX(a) RotZ(theta) TransZ(d)``.
Joint position, velocity and torque limits are Franka's datasheet values. The Franka
Hand sits on the flange turned -45 deg about z; its tool centre point (TCP, between
the fingertips) is 103.4 mm beyond the flange, and each finger travels 40 mm (80 mm
stroke).
"""

from __future__ import annotations

import numpy as np

# (a, d, alpha) per joint, metres / radians (Franka's documented DH table).
DH = (
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -np.pi / 2),
    (0.0, 0.316, np.pi / 2),
    (0.0825, 0.0, np.pi / 2),
    (-0.0825, 0.384, -np.pi / 2),
    (0.0, 0.0, np.pi / 2),
    (0.088, 0.0, np.pi / 2),
)
FLANGE_D = 0.107  # link 7 to the flange, along z
HAND_YAW = -np.pi / 4  # the Franka Hand's turn about the flange's z axis
TCP_OFFSET = 0.1034  # flange to the point between the fingertips
Q_MIN = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
Q_MAX = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
QD_MAX = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
TAU_MAX = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
# How near a joint limit counts as at it: the simulator's joint-limit monitor and the
# runner's joint-limit check (``afford.robots.panda_limits``) both stop this short of it.
JOINT_LIMIT_MARGIN = np.radians(0.5)
FINGER_TRAVEL = 0.04  # per finger; 80 mm stroke in total
Q_HOME = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _tx(a):
    X = np.eye(4)
    X[0, 3] = a
    return X


def _tz(d):
    X = np.eye(4)
    X[2, 3] = d
    return X


def flange_to_tcp() -> np.ndarray:
    """``X_FE``: the Franka Hand's tool centre in the flange frame (libfranka's default
    ``F_T_NE``), a turn of :data:`HAND_YAW` about z and :data:`TCP_OFFSET` along it."""
    return _rz(HAND_YAW) @ _tz(TCP_OFFSET)


def dh_forward_kinematics(q) -> np.ndarray:
    """X_BE (TCP in base frame) straight from the DH table; used to check the MJCF."""
    q = np.asarray(q, dtype=np.float64)
    X = np.eye(4)
    for (a, d, alpha), theta in zip(DH, q, strict=True):
        X = X @ _rx(alpha) @ _tx(a) @ _rz(theta) @ _tz(d)
    X = X @ _tz(FLANGE_D) @ _rz(HAND_YAW) @ _tz(TCP_OFFSET)
    return X


# The constant parts of each DH row (RotX(alpha) TransX(a), and TransZ(d)) and of the hand.
_BEFORE = [_rx(alpha) @ _tx(a) for a, _, alpha in DH]
_AFTER = [_tz(d) for _, d, _ in DH]
_HAND = _tz(FLANGE_D) @ _rz(HAND_YAW) @ _tz(TCP_OFFSET)


def joint_frames(q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joint axes (7, 3) and origins (7, 3) of joints 1..7 in the base frame, and the
    TCP pose X_BE: what a geometric Jacobian needs, one pass down the chain."""
    X = np.eye(4)
    axes, origins = np.empty((7, 3)), np.empty((7, 3))
    Rz = np.eye(4)
    for i, theta in enumerate(q):
        X = X @ _BEFORE[i]
        axes[i], origins[i] = X[:3, 2], X[:3, 3]  # joint i turns about this z
        c, s = np.cos(theta), np.sin(theta)
        Rz[0, 0], Rz[0, 1], Rz[1, 0], Rz[1, 1] = c, -s, s, c
        X = X @ Rz @ _AFTER[i]
    return axes, origins, X @ _HAND


def geometric_jacobian(axes: np.ndarray, origins: np.ndarray, p_BE: np.ndarray) -> np.ndarray:
    """The 6 x 7 Jacobian (linear rows first) of the TCP at ``p_BE`` for revolute joints
    with these axes and origins (:func:`joint_frames`)."""
    return np.vstack([np.cross(axes, p_BE - origins).T, axes.T])
