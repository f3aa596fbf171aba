"""Would a Panda drive a joint past its limit on the way to this target?

The runner asks a robot adapter's optional ``check_target(X_BE)`` before sending each
target. For a Franka Panda this module answers it from the arm's own kinematics
(Franka's DH table in :mod:`afford.panda`): the joint motion that a Cartesian
controller makes toward a near target is, to first order, the damped least-squares
step ``dq = J^T (J J^T + l^2 I)^-1 e`` from the current joint angles. A target whose step
ends with a joint past its limit (less a margin), moving further into it, is refused,
so the arm holds instead of driving the joint into its stop. One Jacobian per target:
well under a millisecond. The same check serves the simulator and a real Panda.
"""

from __future__ import annotations

import numpy as np

from afford import panda

MARGIN = panda.JOINT_LIMIT_MARGIN  # as the simulator's joint-limit monitor
DAMPING = 0.01


def joint_step(q_now, X_BE_target) -> np.ndarray:
    """The damped least-squares joint step from ``q_now`` toward ``X_BE_target``."""
    q_now = np.asarray(q_now, dtype=np.float64)
    axes, origins, X = panda.joint_frames(q_now)
    dp = X_BE_target[:3, 3] - X[:3, 3]
    dR = X_BE_target[:3, :3] @ X[:3, :3].T
    dr = 0.5 * np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]])  # small-angle log
    J = panda.geometric_jacobian(axes, origins, X[:3, 3])  # 6 x 7
    return J.T @ np.linalg.solve(J @ J.T + DAMPING**2 * np.eye(6), np.r_[dp, dr])


def joint_limit_problem(q_now, X_BE_target, margin: float = MARGIN) -> str | None:
    """``None`` unless the step toward ``X_BE_target`` takes a joint past its limit (less
    ``margin``) and further into it; then which joint, and by how much."""
    q_now = np.asarray(q_now, dtype=np.float64)
    dq = joint_step(q_now, X_BE_target)
    q = q_now + dq
    lo, hi = panda.Q_MIN + margin, panda.Q_MAX - margin
    for i in range(7):
        if q[i] < lo[i] and dq[i] < 0:
            return f"target drives joint {i + 1} to {q[i]:.3f} rad, below its limit {lo[i]:.3f} rad"
        if q[i] > hi[i] and dq[i] > 0:
            return f"target drives joint {i + 1} to {q[i]:.3f} rad, above its limit {hi[i]:.3f} rad"
    return None
