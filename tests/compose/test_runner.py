from dataclasses import replace

import numpy as np
import pytest

from afford.compose import SafetyLimits, TaskRunner, spec_from_dict
from afford.frames import make_pose, make_representation, matrix_from_rot6d, rotation_z

from .fakes import FakeRobot, ScriptedPolicy

STATE = make_representation("oriented").state_dim  # the oriented state's dimensions


def spec(n=2, threshold=0.5, time_limit=10.0, **extra):
    """A spec whose scripted progress switches by the plain threshold (no rise limit), unless
    ``safety`` says otherwise."""
    data = {
        "name": "test",
        "representation": "oriented",
        "safety": {"progress_rise": 1.0},
        "subtask": [
            {"name": f"S{i + 1}", "policy": f"runs/s{i + 1}", "affordance": "obj", "tool": "ee",
             "threshold": threshold, "time_limit": time_limit}
            for i in range(n)
        ],
    }
    data.update(extra)
    return spec_from_dict(data)


def obj_pose():
    return {"obj": make_pose(np.eye(3), [0.6, 0.1, 0.05])}


def test_switches_exactly_when_progress_crosses_the_threshold():
    progress = [0.05 * k for k in range(40)]  # crosses 0.5 at executed step 10
    p1, p2 = ScriptedPolicy(progress), ScriptedPolicy([0.0] * 8 + [1.0] * 8)
    robot = FakeRobot(obj_pose())
    result = TaskRunner(spec(), {"S1": p1, "S2": p2}).run(robot)
    first, second = result.subtasks
    assert first.switched and first.reason == "progress"
    assert first.end_time == pytest.approx(1.1)  # 11 executed steps at 10 Hz
    assert first.max_progress == pytest.approx(0.5)
    s1_steps = [s for s in result.steps if s.subtask == "S1"]
    assert [s.progress for s in s1_steps] == pytest.approx(progress[:11])
    assert second.start_time == pytest.approx(1.1) and second.switched
    assert second.end_time == pytest.approx(1.1 + 0.9)
    assert result.completed and result.stop_reason == "completed"
    assert p1.calls == 2 and p2.calls == 2


def test_the_robot_hears_when_each_subtask_begins():
    class Announced(FakeRobot):
        def begin_subtask(self, name):
            self.begun = [*getattr(self, "begun", []), (name, self.t)]

    robot = Announced(obj_pose())
    p1, p2 = ScriptedPolicy([0.05 * k for k in range(40)]), ScriptedPolicy([0.0] * 8 + [1.0] * 8)
    TaskRunner(spec(), {"S1": p1, "S2": p2}).run(robot)
    assert robot.begun == [("S1", 0.0), ("S2", pytest.approx(1.1))]


def test_a_home_first_subtask_begins_where_the_robot_homed_the_arm():
    home = make_pose(np.eye(3), [0.2, -0.3, 0.5])

    class Homing(FakeRobot):
        def home(self, name):
            self.homed = [*getattr(self, "homed", []), (name, self.t)]
            self.X_WE, self.t = home.copy(), self.t + 2.0  # its own joint motion takes 2 s

    robot = Homing(obj_pose())
    p1, p2 = ScriptedPolicy([0.05 * k for k in range(40)]), ScriptedPolicy([0.0] * 8 + [1.0] * 8)
    steps = spec().subtasks
    homed = replace(spec(), subtasks=(steps[0], replace(steps[1], home_first=True)))
    result = TaskRunner(homed, {"S1": p1, "S2": p2}).run(robot)
    assert robot.homed == [("S2", pytest.approx(1.1))]
    first_s2 = next(c for c in robot.commands if c[0] >= 3.1 - 1e-9)
    assert np.allclose(first_s2[1], home)  # the hold of S2's first step: the homed pose
    assert [e["event"] for e in result.events if e["subtask"] == "S2"] == ["home"]
    assert result.subtasks[1].start_time == pytest.approx(3.1)  # its time limit starts homed
    assert result.completed


def test_a_home_first_spec_refuses_a_robot_that_cannot_home():
    steps = spec().subtasks
    homed = replace(spec(), subtasks=(steps[0], replace(steps[1], home_first=True)))
    runner = TaskRunner(homed, {"S1": ScriptedPolicy([1.0] * 8), "S2": ScriptedPolicy([1.0] * 8)})
    with pytest.raises(ValueError, match=r"before \['S2'\].*FakeRobot has no home"):
        runner.run(FakeRobot(obj_pose()))


class Homing(FakeRobot):
    """Homes the arm in 2 s of its own joint motion."""

    HOME = make_pose(np.eye(3), [0.2, -0.3, 0.5])

    def home(self, name):
        self.homed = [*getattr(self, "homed", []), (name, self.t)]
        self.X_WE, self.t = self.HOME.copy(), self.t + 2.0


def restarting(drop=0.25, time_limit=10.0):
    s = spec(n=1, time_limit=time_limit, threshold=0.9)
    return replace(s, subtasks=(replace(s.subtasks[0], restart_drop=drop),))


def test_a_subtask_whose_progress_says_it_was_undone_begins_again_from_the_homed_arm():
    # rises to 0.35, falls to 0.05 (a person undid it), then the second attempt finishes
    progress = [0.05 * k for k in range(8)] + [0.05] * 8 + [0.1 * k for k in range(11)]
    robot = Homing(obj_pose())
    result = TaskRunner(restarting(time_limit=1.5), {"S1": ScriptedPolicy(progress)}).run(robot)
    (sub,) = result.subtasks
    assert robot.homed == [("S1", pytest.approx(0.9 + 0.8))]  # after the drop's step and the rise
    assert [e["event"] for e in result.events] == ["restart", "home"]
    assert "progress 0.05 fell 0.25 or more below its peak 0.35" in result.events[0]["reason"]
    rise = [s for s in result.steps if s.status == "restart: rise"]
    assert len(rise) == 8 and all(s.gripper_cmd == 0.0 for s in rise)
    assert np.diff([s.ee[2] for s in rise]) == pytest.approx([0.01] * 7)  # straight up, 1 cm a tick
    assert sub.switched and sub.restarts == 1 and sub.start_time == 0.0
    assert sub.end_time > 1.5  # the attempt after the restart has the time limit again
    assert sub.max_progress == pytest.approx(0.9)


def test_restarts_end_after_max_restarts_and_a_zero_drop_never_restarts():
    from afford.compose.runner import MAX_RESTARTS

    undone_again = ([0.5] * 8 + [0.0] * 8) * 10  # every attempt is undone
    robot = Homing(obj_pose())
    result = TaskRunner(restarting(time_limit=3.0), {"S1": ScriptedPolicy(undone_again)}).run(robot)
    assert len(robot.homed) == MAX_RESTARTS and result.subtasks[0].restarts == MAX_RESTARTS
    assert result.subtasks[0].reason == "time_limit"
    never = TaskRunner(restarting(drop=0.0, time_limit=3.0), {"S1": ScriptedPolicy(undone_again)}).run(Homing(obj_pose()))
    assert never.subtasks[0].restarts == 0 and not never.events


def test_a_restarting_spec_refuses_a_robot_that_cannot_home():
    runner = TaskRunner(restarting(), {"S1": ScriptedPolicy([1.0] * 8)})
    with pytest.raises(ValueError, match=r"before \['S1'\].*restart_drop.*FakeRobot has no home"):
        runner.run(FakeRobot(obj_pose()))


def test_debounce_needs_consecutive_steps_above_threshold():
    progress = [0.0, 0.6, 0.0, 0.0, 0.6, 0.6, 0.6, 0.0] + [0.0] * 30
    s = spec(n=1)
    s = replace(s, subtasks=(replace(s.subtasks[0], debounce=3),))
    result = TaskRunner(s, {"S1": ScriptedPolicy(progress)}).run(FakeRobot(obj_pose()))
    assert result.subtasks[0].end_time == pytest.approx(0.7)


def test_one_chunk_that_jumps_to_done_does_not_switch_but_a_lasting_lead_does():
    """The switching progress rises at most ``safety.progress_rise`` a step (default 0.05):
    one chunk sampled as "done" in an ambiguous state (T4's pour about to start looks
    like one about to end) is outlived; a lead kept over several chunks still switches."""
    one_chunk = [0.2] * 8 + [1.0] * 8 + [0.2] * 40
    default = spec(n=1, threshold=0.9, time_limit=3.0, safety={})
    result = TaskRunner(default, {"S1": ScriptedPolicy(one_chunk)}).run(FakeRobot(obj_pose()))
    assert result.subtasks[0].reason == "time_limit"
    assert max(s.progress for s in result.steps) == 1.0  # the log keeps what the policy said
    plain = spec(n=1, threshold=0.9, time_limit=3.0)  # progress_rise = 1: the paper's rule
    result = TaskRunner(plain, {"S1": ScriptedPolicy(one_chunk)}).run(FakeRobot(obj_pose()))
    assert result.subtasks[0].end_time == pytest.approx(0.9)  # the jump's first step
    lasting = [0.2] * 8 + [1.0] * 40
    result = TaskRunner(default, {"S1": ScriptedPolicy(lasting)}).run(FakeRobot(obj_pose()))
    # from 0.2, 0.05 a step: 0.9 at the 14th step of the lead, 22 steps in all
    assert result.subtasks[0].reason == "progress"
    assert result.subtasks[0].end_time == pytest.approx(2.2)


def test_progress_rise_outside_its_range_is_refused():
    with pytest.raises(ValueError, match=r"safety.progress_rise \(progress per step\) must be a number in \[0.001, 1\]"):
        spec(safety={"progress_rise": 0.0})


def test_time_limit_stops_a_subtask_that_never_finishes():
    result = TaskRunner(spec(time_limit=2.0), {"S1": ScriptedPolicy([0.1]), "S2": ScriptedPolicy([1.0])}).run(
        FakeRobot(obj_pose())
    )
    assert len(result.subtasks) == 1
    assert result.subtasks[0].reason == "time_limit" and not result.completed
    assert result.stop_reason == "S1: time_limit"
    assert result.subtasks[0].end_time == pytest.approx(2.0)


def test_anchored_rotation_does_not_follow_the_object():
    """A constant action in O gives targets that follow p_WA(t) but not R_WA(t) (the paper's
    frame, whose x axis points straight at the tool's start)."""

    def spin_and_slide(t, aff):
        aff["obj"] = make_pose(rotation_z(0.3 * t), [0.6 + 0.01 * t, 0.1, 0.05])

    robot = FakeRobot(obj_pose(), move=spin_and_slide)
    p_WA0, p_WT0 = np.array([0.6, 0.1, 0.05]), np.array([0.3, 0.0, 0.4])
    d0 = np.linalg.norm(p_WT0 - p_WA0)
    x_O = (p_WT0 - p_WA0) / d0  # the anchored funnel axis
    action = np.r_[d0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0]  # "stay where the tool started, seen from O"
    # R_OE = I turns the EE onto the anchored frame's axes: allow that turn here
    s = spec(n=1, time_limit=2.0, safety={"max_turn": np.pi}, representation="oriented_paper")
    policy = ScriptedPolicy([0.0], action=action, representation="oriented_paper")
    result = TaskRunner(s, {"S1": policy}).run(robot)
    assert len(result.steps) == 20 and all(s.status == "ok" for s in result.steps)
    for k, log in enumerate(result.steps):
        t_pred = (k // 8) * 0.8  # a chunk is decoded with the object origin at prediction time
        expected = np.array([0.6 + 0.01 * t_pred, 0.1, 0.05]) + d0 * x_O
        np.testing.assert_allclose(log.target, expected, atol=1e-5, err_msg=f"step {k}")


def test_a_target_carried_by_the_closed_hand_is_seen_where_it_was_grasped():
    """The hand holds the object, and after every command something lifts both 1 cm: the
    policy sees the tool rise in its frame (afford.frames.held), where a frame following
    the object would show it standing still."""
    X_WE0 = make_pose(np.eye(3), [0.5, 0.1, 0.2])
    X_EA = make_pose(np.eye(3), [0.0, 0.0, -0.02])

    def lift(t, aff):
        robot.X_WE[2, 3] += 0.01
        aff["obj"] = robot.X_WE @ X_EA

    robot = FakeRobot({"obj": X_WE0 @ X_EA}, X_WE=X_WE0.copy(), move=lift)
    robot.gripper = 1.0
    policy = ScriptedPolicy([0.0])
    stay_closed = policy.act
    policy.act = lambda obs: np.concatenate([stay_closed(obs)[:, :9], np.ones((8, 1)),
                                             np.zeros((8, 1))], axis=1)
    TaskRunner(spec(n=1, time_limit=2.4), {"S1": policy}).run(robot)
    heights = [seen[-1, 2] for seen in policy.seen]
    assert len(heights) == 3
    # each tick commands the pose the chunk started from, and the lift adds 1 cm to it
    np.testing.assert_allclose(np.diff(heights), 0.01, atol=1e-9)


def test_refuses_nan_out_of_workspace_and_jumps():
    for bad, reason in [
        (np.full(11, np.nan), "non-finite"),
        (np.r_[5.0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0], "outside the workspace"),
        (np.r_[0.4, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0], "jumps"),
    ]:
        s = spec(n=1, safety={"max_step": 0.05, "max_refusals": 3, "on_jump": "refuse"})
        robot = FakeRobot(obj_pose())
        result = TaskRunner(s, {"S1": ScriptedPolicy([0.0], action=bad)}).run(robot)
        refused = [e for e in result.events if e["event"] == "refused"]
        assert len(refused) == 3 and all(reason in e["reason"] for e in refused)
        assert "stopped: 3 consecutive refused actions" in result.stop_reason
        # every command sent while refusing is a hold at the current pose
        for _, X_BE, _ in robot.commands:
            np.testing.assert_allclose(X_BE[:3, 3], [0.3, 0.0, 0.4])


def test_lost_tracking_holds_the_arm_still():
    lost = lambda t: {"obj"} if 0.25 < t < 0.85 else set()  # noqa: E731
    robot = FakeRobot(obj_pose(), lost=lost)
    action = np.r_[0.35, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0]  # a small move along the funnel axis
    result = TaskRunner(spec(n=1, time_limit=1.5), {"S1": ScriptedPolicy([0.0], action=action)}).run(robot)
    holds = [s for s in result.steps if s.status.startswith("hold")]
    assert len(holds) == 6
    held_positions = {tuple(np.round(s.ee, 6)) for s in holds}
    assert len(held_positions) == 1  # still while lost
    assert any(e["reason"] == "tracking lost" for e in result.events)


def test_base_frame_targets_account_for_the_base_pose():
    X_WB = make_pose(rotation_z(0.5), [0.2, -0.1, 0.0])
    robot = FakeRobot(obj_pose(), X_WB=X_WB)
    TaskRunner(spec(n=1, time_limit=0.5), {"S1": ScriptedPolicy([0.0])}).run(robot)
    _, X_BE, _ = robot.commands[0]
    np.testing.assert_allclose(X_WB @ X_BE, make_pose(np.eye(3), [0.3, 0.0, 0.4]), atol=1e-9)


def test_runner_rejects_missing_or_mismatched_policies():
    with pytest.raises(ValueError, match=r"no policy for sub-task\(s\) \['S2'\]"):
        TaskRunner(spec(), {"S1": ScriptedPolicy([0.0])})
    with pytest.raises(ValueError, match="uses representation 'global'"):
        TaskRunner(spec(n=1), {"S1": ScriptedPolicy([0.0], representation="global", state_dim=STATE)})
    robot = FakeRobot({"other": make_pose(np.eye(3), [0.5, 0, 0])})
    with pytest.raises(ValueError, match="unknown affordance 'obj'"):
        TaskRunner(spec(n=1), {"S1": ScriptedPolicy([0.0])}).run(robot)


def test_safety_limits_defaults_are_the_documented_ones():
    """docs/compose.md: 5 cm and 0.35 rad per tick, 20 consecutive refusals, far targets
    clamped (approached at bounded speed, as an impedance controller would)."""
    from afford.compose import SafetyFilter

    limits = SafetyLimits()
    assert (limits.max_step, limits.max_turn, limits.max_refusals, limits.on_jump) == (0.05, 0.35, 20, "clamp")
    np.testing.assert_array_equal(limits.workspace_min, [-1.5, -1.5, -0.05])
    np.testing.assert_array_equal(limits.workspace_max, [1.5, 1.5, 1.5])
    # and the filter's check acts on them: 4.9 cm passes, 5.1 cm is beyond the step limit
    # (which on_jump = "clamp" then pulls in, and "refuse" refuses)
    X = make_pose(np.eye(3), [0.3, 0.0, 0.4])
    f = SafetyFilter(limits)
    assert f.check(make_pose(np.eye(3), [0.349, 0.0, 0.4]), 0.0, X) is None
    assert "max_step" in f.check(make_pose(np.eye(3), [0.351, 0.0, 0.4]), 0.0, X)
    assert "max_turn" in f.check(make_pose(rotation_z(0.36), [0.3, 0.0, 0.4]), 0.0, X)


def test_logs_and_progress_plot_are_written(tmp_path):
    from afford.compose.report import plot_progress, write_result_json, write_step_log

    result = TaskRunner(spec(), {"S1": ScriptedPolicy([0.1 * k for k in range(20)]),
                                 "S2": ScriptedPolicy([0.2 * k for k in range(20)])}).run(FakeRobot(obj_pose()))
    log = write_step_log(result, tmp_path / "steps.csv")
    rows = log.read_text().splitlines()
    assert len(rows) == 1 + len(result.steps) and rows[1].split(",")[1] == "S1"
    assert '"completed": true' in write_result_json(result, tmp_path / "r.json").read_text()
    png = plot_progress([result], tmp_path / "progress.png", thresholds={"S1": 0.5, "S2": 0.5})
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000
    with pytest.raises(ValueError, match="no executed steps"):
        plot_progress([], tmp_path / "empty.png")


def test_refuses_targets_that_turn_too_far():
    from afford.compose import SafetyFilter
    from afford.compose.spec import SafetyLimits

    X = make_pose(np.eye(3), [0.3, 0.0, 0.4])
    f = SafetyFilter(SafetyLimits(max_turn=0.35))
    assert f.check(make_pose(rotation_z(0.3), [0.3, 0.0, 0.4]), 0.0, X) is None
    assert "turns 0.50 rad > max_turn 0.35 rad" in f.check(make_pose(rotation_z(0.5), [0.3, 0.0, 0.4]), 0.0, X)


def test_clamp_pulls_far_targets_in_along_the_line_and_the_geodesic():
    from afford.compose import SafetyFilter

    f = SafetyFilter(SafetyLimits(max_step=0.05, max_turn=0.35, on_jump="clamp"))
    X_now = make_pose(np.eye(3), [0.3, 0.0, 0.4])
    far = make_pose(rotation_z(1.0), [0.3, 0.3, 0.0])  # 0.5 m away, turned 1 rad about z
    X, note = f.clamp(far, X_now)
    assert "jump 0.500 m" in note and "turn 1.00 rad" in note
    step = X[:3, 3] - X_now[:3, 3]
    assert np.linalg.norm(step) == pytest.approx(0.05, rel=1e-5)
    np.testing.assert_allclose(step / np.linalg.norm(step), [0.0, 0.6, -0.8], atol=1e-12)
    np.testing.assert_allclose(X[:3, :3], rotation_z(0.35), atol=1e-5)  # same axis, max_turn
    assert f.check(X, 0.0, X_now) is None  # lands inside the limits
    near = make_pose(rotation_z(0.1), [0.31, 0.0, 0.4])
    X, note = f.clamp(near, X_now)
    assert note is None and np.array_equal(X, near)


def test_clamp_mode_moves_toward_a_far_target_instead_of_stopping():
    s = spec(n=1, time_limit=1.0, safety={"max_step": 0.05, "max_refusals": 3, "on_jump": "clamp"},
             representation="oriented_paper")
    robot = FakeRobot(obj_pose())
    jump = np.r_[0.4, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0]  # 7 cm from the EE and turned 2.3 rad
    policy = ScriptedPolicy([0.0], action=jump, representation="oriented_paper")
    result = TaskRunner(s, {"S1": policy}).run(robot)
    assert not [e for e in result.events if e["event"] == "refused"]
    assert result.stop_reason == "S1: time_limit"
    assert result.steps[0].status == "clamped jump 0.072 m, turn 2.26 rad"
    assert result.steps[1].status.startswith("clamped turn")  # the rest of the turn
    ee = np.array([st.ee for st in result.steps])
    steps = np.linalg.norm(np.diff(np.vstack([[0.3, 0.0, 0.4], ee]), axis=0), axis=1)
    assert np.all(steps <= 0.05 + 1e-4) and steps[0] == pytest.approx(0.05, abs=1e-4)  # logs: 0.01 mm
    with pytest.raises(ValueError, match="on_jump must be one of"):
        spec(n=1, safety={"on_jump": "ignore"})


class ToolRobot(FakeRobot):
    """Holds a tool rigidly at ``grasp`` (hand-to-tool) in the hand (its gripper closed,
    unless ``gripper`` says the hand has let go: the tool then stays at ``grasp`` too)."""

    def __init__(self, grasp, gripper=1.0, **kw):
        super().__init__(obj_pose(), **kw)
        self.grasp, self.gripper = grasp, gripper

    def observe(self):
        state = super().observe()
        return replace(state, tools={"ee": state.X_WE, "spout": state.X_WE @ self.grasp})


def _first_command(grasp_now, demo_grasp, retarget=True, gripper=1.0):
    data = {"name": "t", "representation": "oriented", "safety": {"progress_rise": 1.0},
            "subtask": [{"name": "S1", "policy": "runs/s1", "affordance": "obj", "tool": "spout",
                         "threshold": 0.5, "time_limit": 0.5, "retarget_tool": retarget}]}
    policy = ScriptedPolicy([0.0] * 8)  # the hand to where the tool is now
    policy.tool_grasp = demo_grasp
    robot = ToolRobot(grasp_now, gripper)
    TaskRunner(spec_from_dict(data), {"S1": policy}).run(robot)
    return robot.commands[0][1]


def test_tool_retargeting_puts_the_held_tool_where_the_demonstrations_grasp_would():
    grasp_now = make_pose(rotation_z(0.1), [0.03, 0.0, -0.01])  # e.g. another teapot's spout
    demo_grasp = make_pose(rotation_z(0.05), [0.04, 0.005, -0.012])
    plain = _first_command(grasp_now, None)
    moved = _first_command(grasp_now, demo_grasp)
    # the tool, held at grasp_now, lands where the plain target held at demo_grasp would put it
    assert moved @ grasp_now == pytest.approx(plain @ demo_grasp, abs=1e-9)
    assert not np.allclose(moved, plain)
    assert _first_command(grasp_now, demo_grasp, retarget=False) == pytest.approx(plain)
    # the demonstrations' own grasp: nothing to correct
    assert _first_command(grasp_now, grasp_now) == pytest.approx(plain, abs=1e-12)
    # a tool the hand has not held in this sub-task: nothing to correct by
    assert _first_command(grasp_now, demo_grasp, gripper=0.0) == pytest.approx(
        _first_command(grasp_now, None, gripper=0.0))


class LayingRobot(ToolRobot):
    """Holds the tool at ``grasp`` until the hand opens; then the tool lies where it was."""

    def observe(self):
        state = FakeRobot.observe(self)
        if self.gripper > 0.5:
            self.lying = state.X_WE @ self.grasp
        return replace(state, tools={"ee": state.X_WE, "spout": self.lying.copy()})


def test_a_released_tool_is_seen_carried_by_its_last_grasp_and_keeps_its_correction():
    from afford.frames import make_representation

    grasp_now = make_pose(rotation_z(0.1), [0.05, 0.0, -0.01])  # the learned T6's grasp of the spoon
    demo_grasp = make_pose(rotation_z(0.05), [0.09, 0.005, -0.012])  # the demonstrations'
    data = {"name": "t", "representation": "oriented",
            "safety": {"progress_rise": 1.0, "max_step": 0.5, "max_turn": 3.0},  # one tick there
            "subtask": [{"name": "S1", "policy": "runs/s1", "affordance": "obj", "tool": "spout",
                         "threshold": 0.5, "time_limit": 0.6, "gripper_changes": 1}]}
    action = np.r_[0.1, 0.0, 0.15, 1, 0, 0, 0, 1, 0, 0.0, 0.0]  # a fixed hand pose, opening
    policy = ScriptedPolicy([0.0], action=action, n_execute=2)
    policy.tool_grasp = demo_grasp
    robot = LayingRobot(grasp_now, gripper=1.0)
    start = robot.observe()
    TaskRunner(spec_from_dict(data), {"S1": policy}).run(robot)
    assert robot.commands[0][2] == 0.0 and policy.calls >= 2  # let go at once, planned again after
    # every hand target, before and after the release, keeps the held grasp's correction
    first = robot.commands[0][1]
    for _, X, _ in robot.commands:
        np.testing.assert_allclose(X, first, atol=1e-9)
    # after the release the policy sees the tool where the hand would carry it by that grasp
    rep = make_representation("oriented")
    a = rep.anchor(obj_pose()["obj"], start.tools["spout"][:3, 3])
    carried = rep.encode_state(a, first @ grasp_now, 0.0, obj_pose()["obj"], first)
    lying = rep.encode_state(a, robot.lying, 0.0, obj_pose()["obj"], first)
    np.testing.assert_allclose(policy.seen[1][-1], carried, atol=1e-9)
    assert np.linalg.norm(carried[:3] - lying[:3]) > 0.02


def test_the_policy_wrappers_pass_the_demonstrations_grasp_on():
    from afford.evaluation import SeededPolicy
    from afford.viz.frames_view import _ViewedPolicy

    grasp = make_pose(rotation_z(0.2), [0.2, 0.0, -0.04])
    inner = ScriptedPolicy([0.0])
    inner.tool_grasp, inner.obs_horizon = grasp, 2
    assert SeededPolicy(inner, seed=0).tool_grasp is grasp
    assert _ViewedPolicy(inner, run_view=None).tool_grasp is grasp


def test_a_policy_trained_on_its_own_progress_sees_what_it_predicted():
    progress = [0.03 * k for k in range(40)]
    policy = ScriptedPolicy(progress, state_dim=STATE + 1)
    policy.progress_input = True
    TaskRunner(spec(n=1), {"S1": policy}).run(FakeRobot(obj_pose()))
    first, second = policy.seen[:2]
    assert first[:, STATE] == pytest.approx([0.0, 0.0])  # nothing predicted yet
    # the second chunk sees, with its two states, the progress of the steps executed before them
    assert second[:, STATE] == pytest.approx([progress[6], progress[7]])
    assert second[-1, :STATE] == pytest.approx(first[-1, :STATE])  # the state itself is unchanged
    plain = ScriptedPolicy(progress)  # a policy without it gets the state only
    TaskRunner(spec(n=1), {"S1": plain}).run(FakeRobot(obj_pose()))
    assert plain.seen[0].shape == (2, STATE)


def test_the_policy_wrappers_pass_progress_input_on():
    from afford.evaluation import SeededPolicy
    from afford.viz.frames_view import _ViewedPolicy

    inner = ScriptedPolicy([0.0], state_dim=17)
    inner.progress_input, inner.obs_horizon = True, 2
    assert SeededPolicy(inner, seed=0).progress_input is True
    assert _ViewedPolicy(inner, run_view=None).progress_input is True


def _seen_by_policy(cup_yaw, demo_bearing, symmetric=True):
    """What a scripted policy is shown first, and where it sends the hand, with the target
    turned ``cup_yaw`` about its own z axis."""
    data = {"name": "t", "representation": "oriented", "safety": {"progress_rise": 1.0},
            "subtask": [{"name": "S1", "policy": "runs/s1", "affordance": "obj", "tool": "ee",
                         "threshold": 0.5, "time_limit": 0.5, "symmetric_affordance": symmetric}]}
    policy = ScriptedPolicy([0.0] * 8, action=np.r_[-0.2, 0.05, 0.3, 1, 0, 0, 0, 1, 0, 0, 0])
    policy.affordance_bearing = demo_bearing
    robot = FakeRobot({"obj": make_pose(rotation_z(cup_yaw), [0.6, 0.1, 0.05])})
    result = TaskRunner(spec_from_dict(data), {"S1": policy}).run(robot)
    return policy.seen[0][-1], robot.commands[0][1], result.events


def test_a_round_affordance_is_shown_at_the_demonstrations_bearing_whatever_its_yaw():
    demo = np.radians(106.0)  # T7's demonstrations: the handle 103-110 deg round from the spoon
    state, target, events = _seen_by_policy(0.3, demo)
    for yaw in (-2.0, 0.0, 1.1, 3.0):  # the cup left turned any way: the policy sees one state
        again, again_target, _ = _seen_by_policy(yaw, demo)
        assert again == pytest.approx(state, abs=1e-9)
        assert again_target == pytest.approx(target, abs=1e-9)  # positions stay where they are
    # ... the one its demonstrations had: the affordance's x axis at 106 deg from the tool
    R_RA = matrix_from_rot6d(state[10:16])  # the oriented frame's x points at the tool (the hand)
    assert np.degrees(np.arctan2(R_RA[1, 0], R_RA[0, 0])) == pytest.approx(106.0, abs=1e-6)
    assert [e["event"] for e in events] == ["turned"]
    # not round, or no bearing recorded: the affordance is shown as it is
    plain, _, plain_events = _seen_by_policy(0.3, demo, symmetric=False)
    turned, _, _ = _seen_by_policy(1.1, demo, symmetric=False)
    assert not np.allclose(plain, turned) and not plain_events
    assert _seen_by_policy(0.3, None)[0] == pytest.approx(plain)


class _Camera(FakeRobot):
    """A fake robot whose observations carry a front camera frame showing the tick number."""

    def observe(self):
        state = super().observe()
        state.images = {"front": np.full((4, 6, 3), round(self.t * 10), np.uint8)}
        return state


class _SeeingPolicy(ScriptedPolicy):
    cameras = ("front",)

    def act(self, obs_history, images=None):
        self.frames = [*getattr(self, "frames", []), images]
        return super().act(obs_history)


def test_an_image_policy_sees_the_frames_of_its_observed_steps():
    policy = _SeeingPolicy([0.0] * 8 + [1.0] * 8, representation="image", state_dim=10)
    robot = _Camera(obj_pose())
    spec_image = spec(n=1, representation="image")
    result = TaskRunner(spec_image, {"S1": policy}).run(robot)
    assert result.completed
    first, second = policy.frames
    assert first["front"].shape == (2, 4, 6, 3)
    assert first["front"][:, 0, 0, 0].tolist() == [0, 0]  # the start's frame, twice
    assert second["front"][:, 0, 0, 0].tolist() == [7, 8]  # the frames beside the states t = 0.7, 0.8 s


def test_an_image_policy_is_refused_a_robot_without_its_camera():
    policy = _SeeingPolicy([0.0], representation="image", state_dim=10)
    result = TaskRunner(spec(n=1, representation="image", time_limit=1.0), {"S1": policy}).run(FakeRobot(obj_pose()))
    assert not result.completed and policy.calls == 0
    assert any("the policy sees cameras ['front'], which the robot's observation lacks" in e["reason"]
               for e in result.events)
