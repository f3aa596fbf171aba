"""The Panda joint-limit check behind SimRobot.check_target (issue 15: the filter refuses
joint-limit-violating targets)."""

import numpy as np

from afford import panda
from afford.frames import rotation_z
from afford.robots.panda_limits import joint_limit_problem


def test_kinematics_match_the_dh_table():
    q = panda.Q_HOME + 0.1
    np.testing.assert_allclose(panda.joint_frames(q)[2], panda.dh_forward_kinematics(q), atol=1e-12)


def test_a_small_move_in_the_middle_of_the_range_is_fine():
    X = panda.dh_forward_kinematics(panda.Q_HOME)
    X[:3, 3] += [0.03, 0.02, -0.02]
    assert joint_limit_problem(panda.Q_HOME, X) is None


def test_a_roll_that_needs_the_last_joint_past_its_stop_is_refused():
    q = panda.Q_HOME.copy()
    q[6] = panda.Q_MAX[6] - 0.02
    X = panda.dh_forward_kinematics(q)
    rolled = X.copy()
    rolled[:3, :3] = X[:3, :3] @ rotation_z(0.3)  # further toward the stop
    assert "joint 7" in joint_limit_problem(q, rolled) and "above its limit" in joint_limit_problem(q, rolled)
    back = X.copy()
    back[:3, :3] = X[:3, :3] @ rotation_z(-0.3)  # away from it
    assert joint_limit_problem(q, back) is None


def test_the_runner_refuses_what_the_robot_reports_unreachable():
    from afford.compose import TaskRunner, spec_from_dict
    from afford.frames import make_pose

    from .fakes import FakeRobot, ScriptedPolicy

    class Stiff(FakeRobot):
        def check_target(self, X_BE):
            return "target drives joint 4 past its limit"

    robot = Stiff({"obj": make_pose(np.eye(3), [0.6, 0.1, 0.05])})
    s = spec_from_dict({"name": "t", "safety": {"max_refusals": 3}, "subtask": [
        {"name": "S1", "policy": "p", "affordance": "obj", "tool": "ee", "threshold": 0.9}]})
    result = TaskRunner(s, {"S1": ScriptedPolicy([0.0])}).run(robot)
    assert "stopped: 3 consecutive refused actions (last: target drives joint 4" in result.stop_reason
