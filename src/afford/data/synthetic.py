"""Synthetic episodes (random rigid motions) for tests and examples, no simulator.

The end effector moves smoothly from a random start toward a random affordance
frame that itself drifts slightly; the commanded target is the next step's pose
plus a small offset, so targets and observed poses differ as in a real log.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from afford.data.episode import EpisodeBuilder
from afford.frames import make_pose

SYNTHETIC_SUBTASKS = {
    "T1": {"affordance": "mug_handle", "tool": "ee"},
    "T2": {"affordance": "cup_rim", "tool": "spout"},
}


def _random_pose(rng, scale=0.3, center=(0.5, 0.0, 0.3)):
    R = Rotation.random(random_state=int(rng.integers(2**31))).as_matrix()
    return make_pose(R, np.asarray(center) + rng.uniform(-scale, scale, 3))


def _approach(rng, X_start, X_goal, T):
    """T poses interpolating X_start -> X_goal (slerp + smoothstep) with a little wobble."""
    s = np.linspace(0.0, 1.0, T)
    s = s * s * (3 - 2 * s)
    rots = Rotation.from_matrix(np.stack([X_start[:3, :3], X_goal[:3, :3]]))
    R = Slerp([0.0, 1.0], rots)(s).as_matrix()
    p = (1 - s)[:, None] * X_start[:3, 3] + s[:, None] * X_goal[:3, 3]
    p += 0.003 * np.sin(np.linspace(0, 3 * np.pi, T))[:, None] * rng.normal(size=3)
    return make_pose(R, p)


def make_synthetic_episode(
    rng: np.random.Generator | int = 0,
    tasks=("T1",),
    steps_per_task: int | tuple[int, int] = 40,
    fps: float = 10.0,
    seed: int | None = None,
):
    """A validated ``Episode`` running the given synthetic sub-tasks in order.

    ``steps_per_task`` is a length or a ``(low, high)`` range drawn per sub-task.
    """
    if not isinstance(rng, np.random.Generator):
        seed = int(rng) if seed is None else seed
        rng = np.random.default_rng(rng)
    for t in tasks:
        if t not in SYNTHETIC_SUBTASKS:
            raise ValueError(f"unknown synthetic sub-task {t!r}; choose from {sorted(SYNTHETIC_SUBTASKS)}")
    X_WA0 = {"mug_handle": _random_pose(rng), "cup_rim": _random_pose(rng)}
    drift = {k: rng.normal(0, 0.0005, 3) for k in X_WA0}
    X_ES = make_pose(Rotation.from_rotvec([0.3, 0.0, 0.1]).as_matrix(), [0.0, 0.05, 0.12])
    X_WB = make_pose(np.eye(3), [0.0, 0.0, 0.0])
    b = EpisodeBuilder(fps=fps, subtasks={t: SYNTHETIC_SUBTASKS[t] for t in tasks})
    X_WE_now = _random_pose(rng, scale=0.2, center=(0.4, 0.0, 0.5))
    step = 0
    gripper = 0.0
    for task in tasks:
        n = steps_per_task if np.isscalar(steps_per_task) else int(rng.integers(*steps_per_task))
        aff = SYNTHETIC_SUBTASKS[task]["affordance"]
        # Goal: 5 cm off the affordance origin, along a random direction of A.
        X_AG = make_pose(Rotation.random(random_state=int(rng.integers(2**31))).as_matrix(),
                         rng.normal(size=3) * 0.02 + [0.05, 0.0, 0.0])
        traj = _approach(rng, X_WE_now, X_WA0[aff] @ X_AG, n + 1)
        for k in range(n):
            X_WA = {}
            for name, X0 in X_WA0.items():
                X = X0.copy()
                X[:3, 3] += drift[name] * step
                X_WA[name] = X
            X_WE = traj[k]
            target = traj[k + 1].copy()
            target[:3, 3] += rng.normal(0, 0.001, 3)
            cmd = 1.0 if k > 0.7 * n else 0.0
            b.add_step(
                timestamp=step / fps, X_WE=X_WE, X_WE_target=target, gripper=gripper,
                gripper_cmd=cmd, tools={"ee": X_WE, "spout": X_WE @ X_ES}, affordances=X_WA,
                subtask=task, q=np.sin(0.1 * step + np.arange(7)), X_WB=X_WB,
            )
            gripper += 0.5 * (cmd - gripper)
            step += 1
        X_WE_now = traj[n]
    return b.finish(tasks=list(tasks), layout="synthetic", seed=seed, outcome="success", success=True)
