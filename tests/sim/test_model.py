"""The robot model against Franka's published kinematics and limits, the scene and
its variants, bad arguments."""

import mujoco
import numpy as np
import pytest

from afford import panda
from afford.sim import CUP_VARIANTS, TEAPOT_VARIANTS, TeaWorld
from afford.sim.objects import cup_params, teapot_params


@pytest.fixture(scope="module")
def world():
    return TeaWorld(layout="ind")


def test_mjcf_forward_kinematics_matches_dh_table(world):
    m, d = world.model, world.data
    rng = np.random.default_rng(0)
    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tcp")
    for _ in range(10):
        q = rng.uniform(panda.Q_MIN, panda.Q_MAX)
        d.qpos[:7] = q
        mujoco.mj_kinematics(m, d)
        X = panda.dh_forward_kinematics(q)
        np.testing.assert_allclose(d.site_xpos[sid], X[:3, 3], atol=1e-9)
        np.testing.assert_allclose(d.site_xmat[sid].reshape(3, 3), X[:3, :3], atol=1e-8)


def test_joint_limits_and_gripper_stroke(world):
    m = world.model
    for i in range(7):
        j = m.joint(f"joint{i + 1}")
        np.testing.assert_allclose(j.range, [panda.Q_MIN[i], panda.Q_MAX[i]], atol=1e-5)
    travel = [m.joint(n).range[1] for n in ("finger_left", "finger_right")]
    assert sum(travel) == pytest.approx(0.08)  # 80 mm stroke


def test_home_pose_points_the_gripper_down():
    X = panda.dh_forward_kinematics(panda.Q_HOME)
    np.testing.assert_allclose(X[:3, 2], [0, 0, -1], atol=1e-9)
    assert 0.25 < X[0, 3] < 0.35 and X[2, 3] > 0.4


def test_variants_differ_in_geometry():
    cups = [cup_params(k) for k in range(CUP_VARIANTS)]
    pots = [teapot_params(j) for j in range(TEAPOT_VARIANTS)]
    assert CUP_VARIANTS >= 10 and TEAPOT_VARIANTS >= 3
    assert len({(c.radius, c.height, c.handle_z) for c in cups}) == CUP_VARIANTS
    assert len({(t.radius, t.spout_angle, t.handle_offset) for t in pots}) == TEAPOT_VARIANTS
    w = TeaWorld(cup=7, teapot=2)
    obs = w.reset(seed=1)
    # the handle site sits where the variant's geometry says
    X_WC = w.body_pose("cup")
    p = np.linalg.inv(X_WC) @ obs.affordances["cup_handle"]
    c = cup_params(7)
    np.testing.assert_allclose(p[:3, 3], [c.radius + c.handle_offset, 0, c.handle_z], atol=1e-6)


@pytest.mark.parametrize("teapot", range(TEAPOT_VARIANTS))
def test_every_teapot_starts_to_pour_as_its_spout_frame_turns_horizontal(teapot):
    """The spout frame's x is the pour axis (from the full pot's tea surface to the tip), so
    a pour that follows the demonstrated tool path tilts every pot as far past the tilt
    where its tea reaches the tip, whatever its spout's own angle (35-48 deg). (That the
    stream, which leaves along the spout, lands in the cup: tests/sim/test_tasks.py.)"""
    w = TeaWorld(teapot=teapot)
    w.reset(seed=0)
    m, d = w.physics.model, w.physics.data
    adr = m.jnt_qposadr[m.joint("teapot_free").id]
    flows = {}
    for below_deg in (-1.0, 2.0):  # the pour axis 1 deg above, 2 deg below the horizontal
        X_TS = np.linalg.inv(w.body_pose("teapot")) @ w.site_pose("teapot_spout")
        tilt = np.arctan2(X_TS[2, 0], X_TS[0, 0]) + np.radians(below_deg)  # about the pot's y
        half = tilt / 2  # the pot at the origin's yaw 0, tilted toward its spout
        d.qpos[adr:adr + 7] = [0.4, 0.0, 0.3, np.cos(half), 0.0, np.sin(half), 0.0]
        mujoco.mj_forward(m, d)
        w.physics._tea_tick()
        flows[below_deg] = w.tea_flow_ml_s
        X_S = w.site_pose("teapot_spout")
        assert abs(X_S[2, 0] + np.sin(np.radians(below_deg))) < 1e-6  # x where it was put
    assert flows[-1.0] == 0.0 < flows[2.0]


@pytest.mark.parametrize(
    "kwargs, field",
    [({"layout": "moon"}, "layout"), ({"cup": 99}, "cup"), ({"teapot": -1}, "teapot")],
)
def test_bad_constructor_arguments(kwargs, field):
    with pytest.raises(ValueError, match=field):
        TeaWorld(**kwargs)


def test_bad_reset_and_step_arguments(world):
    with pytest.raises(ValueError, match="T9"):
        world.reset(seed=0, tasks=("T9",))
    with pytest.raises(ValueError, match="consecutive"):
        world.reset(seed=0, tasks=("T1", "T3"))
    with pytest.raises(ValueError, match="seed"):
        world.reset(seed=-3)
    obs = world.reset(seed=0)
    X = obs.X_WE.copy()
    X[0, 3] = np.nan
    with pytest.raises(ValueError, match="X_WE_target"):
        world.step(X, 0.0)
    with pytest.raises(ValueError, match="X_WE_target"):
        world.step(np.eye(3), 0.0)
    with pytest.raises(ValueError, match="gripper_cmd"):
        world.step(obs.X_WE, 1.5)
    with pytest.raises(ValueError, match="gripper_cmd"):
        world.step(obs.X_WE, float("nan"))
    with pytest.raises(ValueError, match="sub-task"):
        world.subtask_success("T0")
    with pytest.raises(ValueError, match="mobile_base"):
        world.move_base(0.1, 0.0, 0.0)
