"""afford.panda: the Panda's numbers exist once, and its kinematics agree with themselves."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np

import afford
from afford import panda

ROOT = Path(afford.__file__).resolve().parent
CONSTANTS = {"DH", "FLANGE_D", "HAND_YAW", "TCP_OFFSET", "Q_MIN", "Q_MAX", "QD_MAX", "TAU_MAX",
             "JOINT_LIMIT_MARGIN", "FINGER_TRAVEL", "Q_HOME"}


def test_no_other_module_defines_the_pandas_constants():
    found = []
    for path in ROOT.rglob("*.py"):
        if path == ROOT / "panda.py":
            continue
        for node in ast.parse(path.read_text()).body:
            targets = node.targets if isinstance(node, ast.Assign) else \
                [node.target] if isinstance(node, ast.AnnAssign) else []
            found += [f"{path.relative_to(ROOT)}: {t.id}" for t in targets
                      if isinstance(t, ast.Name) and (t.id in CONSTANTS or "TCP" in t.id or "Q_HOME" in t.id)]
    assert not found, found


def test_the_frames_pass_ends_where_the_dh_table_does():
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(panda.Q_MIN, panda.Q_MAX)
        axes, origins, X = panda.joint_frames(q)
        np.testing.assert_allclose(X, panda.dh_forward_kinematics(q), atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(axes, axis=1), 1.0)
        # joint 1 turns about the base's z axis (a point on each axis is all the Jacobian needs)
        np.testing.assert_allclose(axes[0], [0, 0, 1], atol=1e-12)
        np.testing.assert_allclose(origins[0][:2], [0, 0], atol=1e-12)


def test_the_jacobian_is_the_derivative_of_the_tcp_position():
    q = panda.Q_HOME + 0.1
    axes, origins, X = panda.joint_frames(q)
    J = panda.geometric_jacobian(axes, origins, X[:3, 3])
    eps = 1e-6
    for i in range(7):
        dq = np.zeros(7)
        dq[i] = eps
        dp = (panda.dh_forward_kinematics(q + dq)[:3, 3] - panda.dh_forward_kinematics(q - dq)[:3, 3]) / (2 * eps)
        np.testing.assert_allclose(J[:3, i], dp, atol=1e-7)


def test_the_tcp_sits_on_the_flange_axis_beyond_it():
    X_FE = panda.flange_to_tcp()
    np.testing.assert_allclose(X_FE[:3, 3], [0, 0, panda.TCP_OFFSET])
    np.testing.assert_allclose(X_FE[:3, :3] @ [1, 0, 0], [np.cos(panda.HAND_YAW), np.sin(panda.HAND_YAW), 0])


def test_home_is_inside_the_limits_by_more_than_the_margin():
    assert np.all(panda.Q_HOME > panda.Q_MIN + panda.JOINT_LIMIT_MARGIN)
    assert np.all(panda.Q_HOME < panda.Q_MAX - panda.JOINT_LIMIT_MARGIN)
