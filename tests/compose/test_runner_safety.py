"""The run loop under malformed policy outputs and observations: it refuses and holds,
never raises, never sends a bad command, and always ends (issue 20)."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from afford.compose import RobotState, TaskRunner, spec_from_dict
from afford.frames import check_pose, make_pose, make_representation

from .fakes import FakeRobot, ScriptedPolicy

WS_MIN, WS_MAX = np.array([-0.5, -0.8, -0.02]), np.array([1.0, 0.8, 0.9])


def spec(time_limit=2.0, **safety):
    safety.setdefault("progress_rise", 1.0)  # the plain threshold: these tests script progress jumps
    return spec_from_dict({
        "name": "t", "representation": "oriented",
        "safety": {"workspace_min": WS_MIN.tolist(), "workspace_max": WS_MAX.tolist(), **safety},
        "subtask": [{"name": "S1", "policy": "p", "affordance": "obj", "tool": "ee", "threshold": 0.9,
                     "time_limit": time_limit}],
    })


def obj():
    return {"obj": make_pose(np.eye(3), [0.6, 0.1, 0.05])}


class ChunkPolicy:
    representation, state_dim = "oriented", 19

    def __init__(self, chunks):
        self.chunks, self.k = list(chunks), 0

    def act(self, obs_history):
        assert obs_history.shape == (2, make_representation("oriented").state_dim) and np.all(np.isfinite(obs_history))
        out = self.chunks[min(self.k, len(self.chunks) - 1)]
        self.k += 1
        return out


def assert_commands_safe(robot, limits):
    """Every command: a finite rigid transform, gripper 0 or 1, inside the workspace (or a
    hold where the arm was seen), within max_step of the EE as last validly observed or of
    the previous command (a hold while the observation is unusable)."""
    prev = None
    for (_, X_BE, grip), seen in zip(robot.commands, robot.seen_before_command, strict=True):
        check_pose(X_BE, "command")
        assert grip in (0.0, 1.0)
        p = (robot.X_WB @ X_BE)[:3, 3]
        near = [q for q in (seen, prev) if q is not None]
        assert min(np.linalg.norm(p - q) for q in near) <= limits.max_step + 1e-9
        inside = np.all(p >= limits.workspace_min - 1e-9) and np.all(p <= limits.workspace_max + 1e-9)
        assert inside or np.allclose(p, seen) or np.allclose(p, prev)
        prev = p


@pytest.mark.parametrize("chunk, reason", [
    (np.zeros((0, 11)), "malformed policy output: shape (0, 11)"),
    (np.zeros((8, 10)), "malformed policy output: shape (8, 10)"),
    ("garbage", "malformed policy output"),
    (np.r_[0.4, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0][None].repeat(8, 0), "undecodable action"),  # 6D all zero
    (np.r_[0.4, 0, 0, 1, 0, 0, 2, 0, 0, 0, 0][None].repeat(8, 0), "undecodable action"),  # parallel columns
    (np.full((8, 11), np.inf), "non-finite action"),
])
def test_malformed_policy_outputs_are_refused_and_the_arm_holds(chunk, reason):
    robot = FakeRobot(obj())
    result = TaskRunner(spec(max_refusals=4), {"S1": ChunkPolicy([chunk])}).run(robot)
    refused = [e for e in result.events if e["event"] == "refused"]
    assert len(refused) == 4 and all(reason in e["reason"] for e in refused), refused
    assert "stopped: 4 consecutive refused actions" in result.stop_reason
    assert len(robot.commands) == 3  # one hold per refusal before the stop
    for _, X_BE, _ in robot.commands:
        np.testing.assert_allclose(X_BE[:3, 3], [0.3, 0.0, 0.4])


def test_gripper_commands_are_clamped_binarised_and_latched():
    hold = np.r_[0.3, 0.0, 0.4]
    chunk = []
    for g in (1e6, -50.0, 0.7, 0.2):  # close, then three attempts to change again
        row = np.r_[0, 0, 0, 1, 0, 0, 0, 1, 0, g, 0.0]
        chunk.append(row)
    robot = FakeRobot(obj())
    s = spec(time_limit=0.4, on_jump="clamp", max_turn=math.pi)
    policy = ScriptedPolicy([0.0], representation="oriented")
    policy.action = None
    # stay put in the oriented frame, with scripted gripper values
    inner = policy.act

    def act(obs_history):
        out = inner(obs_history)[:4]
        out[:, 9] = [c[9] for c in chunk]
        return out

    policy.act = act
    result = TaskRunner(s, {"S1": policy}).run(robot)
    assert [g for _, _, g in robot.commands] == [1.0, 1.0, 1.0, 1.0]  # one change allowed: closed stays
    assert [e["reason"] for e in result.events if e["event"] == "gripper"] == ["close"]
    np.testing.assert_allclose(robot.commands[0][1][:3, 3], hold, atol=1e-6)
    s2 = spec_from_dict({**_as_dict(s), "subtask": [{**_sub(s), "gripper_changes": 3}]})
    robot = FakeRobot(obj())
    policy.k = 0
    TaskRunner(s2, {"S1": policy}).run(robot)
    assert [g for _, _, g in robot.commands] == [1.0, 0.0, 1.0, 1.0]  # the fourth change is one too many


def _scripted_gripper(grip_progress):
    """A policy that stays put in the oriented frame with scripted (gripper, progress)."""
    policy = ScriptedPolicy([0.0], representation="oriented")
    inner = policy.act

    def act(obs_history):
        out = inner(obs_history)[:len(grip_progress)]
        out[:, 9:11] = grip_progress
        return out

    policy.act = act
    return policy


def test_a_progress_fall_re_arms_the_gripper_latch():
    """Progress falling ``relatch_drop`` below its peak says the sub-task was partly undone
    (a disturbance): the latch lets the gripper changes through again."""
    # close; try to open (latched); progress falls 0.4 (re-armed): open; try to close again
    script = [(1.0, 0.5), (0.0, 0.6), (0.0, 0.2), (1.0, 0.25)]
    robot = FakeRobot(obj())
    s = spec(time_limit=0.4, max_turn=math.pi)
    result = TaskRunner(s, {"S1": _scripted_gripper(script)}).run(robot)
    assert [g for _, _, g in robot.commands] == [1.0, 1.0, 0.0, 0.0]
    assert [e["reason"] for e in result.events if e["event"] == "gripper"] == ["close", "latch re-armed", "open"]
    robot = FakeRobot(obj())
    TaskRunner(spec(time_limit=0.4, max_turn=math.pi, relatch_drop=0.0), {"S1": _scripted_gripper(script)}).run(robot)
    assert [g for _, _, g in robot.commands] == [1.0, 1.0, 1.0, 1.0]  # never re-armed
    with pytest.raises(Exception, match="relatch_drop"):
        spec(relatch_drop=1.5)


def test_a_policy_that_keeps_to_its_plan_is_reset_when_its_plan_is_not_followed():
    """``reset()`` at the sub-task's start, after every refusal, and after a chunk cut
    short, never while whole chunks are executed."""
    stay = np.r_[0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0.0][None].repeat(8, 0)
    refused = np.full((8, 11), np.inf)

    class Planning(ChunkPolicy):
        resets = 0

        def reset(self):
            self.resets += 1

    robot = FakeRobot(obj())
    whole = Planning([stay])
    TaskRunner(spec(time_limit=1.6, max_turn=math.pi), {"S1": whole}).run(robot)
    assert whole.k == 2 and whole.resets == 1  # two whole chunks: only the start's reset
    robot = FakeRobot(obj())
    broken = Planning([stay, refused, stay])  # 8 steps, a refused tick, 8 steps
    TaskRunner(spec(time_limit=1.7, max_turn=math.pi), {"S1": broken}).run(robot)
    assert broken.resets == 2  # the start and the refused chunk
    robot = FakeRobot(obj())
    short = Planning([stay])
    TaskRunner(spec(time_limit=1.2, max_turn=math.pi), {"S1": short}).run(robot)
    assert short.resets == 2  # the second chunk is cut short by the time limit


def test_a_gripper_change_undoing_the_last_waits_part_of_the_demonstrations_quickest():
    """A policy whose let-go looks like its pinch asks to close again a tick after opening;
    the runner makes a reversal wait ``reversal_wait`` (here half) of the quickest one its
    demonstrations made (``quickest_reversal``), logs the wait once, then lets it through."""
    script = [(g, 0.5) for g in (1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0)]  # ticks of 0.1 s
    policy = _scripted_gripper(script)
    policy.quickest_reversal = {"open": 0.25, "close": 0.5}  # waits of 0.125 s and 0.25 s
    robot = FakeRobot(obj())
    s = spec(time_limit=0.8, max_turn=math.pi, gripper_changes=3, reversal_wait=0.5)
    result = TaskRunner(s, {"S1": policy}).run(robot)
    # the open asked at 0.1 s goes at 0.2 s; the close asked 0.2 s after it, 0.1 s later
    assert [g for _, _, g in robot.commands] == [1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0]
    reasons = [e["reason"] for e in result.events if e["event"] == "gripper"]
    assert reasons[0] == "close" and reasons[2] == "open" and reasons[4] == "close" and len(reasons) == 5
    assert reasons[1].startswith("open waits: 0.1 s after the last change, the demonstrations' quickest 0.2")
    assert reasons[3].startswith("close waits: 0.2 s after the last change, the demonstrations' quickest 0.5")
    for wait, known in ((0.0, {"open": 0.25, "close": 0.5}), (1.0, None)):  # no wait; none recorded
        policy = _scripted_gripper(script)
        policy.quickest_reversal = known
        robot = FakeRobot(obj())
        s = spec(time_limit=0.8, max_turn=math.pi, gripper_changes=3, reversal_wait=wait)
        TaskRunner(s, {"S1": policy}).run(robot)
        assert [g for _, _, g in robot.commands] == [1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0]
    with pytest.raises(Exception, match=r"safety.reversal_wait \(a fraction"):
        spec(reversal_wait=-0.1)


def _as_dict(s):
    lim = s.safety
    return {"name": s.name, "representation": s.representation,
            "safety": {"workspace_min": lim.workspace_min.tolist(), "workspace_max": lim.workspace_max.tolist(),
                       "max_step": lim.max_step, "max_turn": lim.max_turn, "on_jump": lim.on_jump}}


def _sub(s):
    t = s.subtasks[0]
    return {"name": t.name, "policy": str(t.policy), "affordance": t.affordance, "tool": t.tool,
            "threshold": t.threshold, "time_limit": t.time_limit}


class GlitchyRobot(FakeRobot):
    """A fake robot whose observations are corrupted by ``glitch(k, state) -> state``."""

    def __init__(self, glitch, **kw):
        super().__init__(obj(), **kw)
        self.glitch, self.k = glitch, 0
        self.seen = None  # the EE position of the last observation that was a valid pose
        self.seen_before_command = []

    def observe(self):
        self.k += 1
        s = self.glitch(self.k, super().observe())
        try:
            check_pose(s.X_WE)
            self.seen = s.X_WE[:3, 3].copy()
        except ValueError:
            pass
        return s

    def command(self, X_BE_target, gripper):
        self.seen_before_command.append(self.seen)
        super().command(X_BE_target, gripper)


@pytest.mark.parametrize("field, value, reason", [
    ("X_WE", np.full((4, 4), np.nan), "observed X_WE contains NaN"),
    ("affordance", np.full((4, 4), np.nan), "observed affordance 'obj' contains NaN"),
    ("t", float("nan"), "observation time is nan"),
    ("gripper", float("inf"), "observed gripper is inf"),
    ("X_WB", np.eye(3), "observed X_WB must have shape"),
])
def test_a_malformed_observation_is_refused_not_encoded(field, value, reason):
    def glitch(k, s):
        if 3 <= k <= 5:
            if field == "affordance":
                s.affordances["obj"] = value
            else:
                setattr(s, field, value)
        return s

    robot = GlitchyRobot(glitch)
    result = TaskRunner(spec(max_refusals=10), {"S1": ScriptedPolicy([0.0])}).run(robot)
    reasons = [e["reason"] for e in result.events if e["event"] == "refused"]
    assert len(reasons) == 3 and all(reason in r for r in reasons), reasons
    assert result.stop_reason == "S1: time_limit"
    assert_commands_safe(robot, spec().safety)


def test_a_stalled_or_nan_clock_still_ends_at_the_time_limit():
    class Stalled(FakeRobot):
        def observe(self):
            s = super().observe()
            s.t = float("nan") if self.t > 0.5 else 0.0
            return s

    robot = Stalled(obj())
    result = TaskRunner(spec(time_limit=2.0), {"S1": ScriptedPolicy([0.0])}).run(robot)
    assert result.stop_reason == "S1: time_limit"
    assert len(robot.commands) == 20  # 2 s at 10 Hz, counted in ticks


finite = st.floats(-3.0, 3.0, allow_nan=False, allow_infinity=False)
any_float = st.one_of(finite, st.sampled_from([np.nan, np.inf, -np.inf, 1e6, -1e6, 1e300, 0.0]))


@st.composite
def chunks(draw):
    n = draw(st.integers(0, 9))
    width = draw(st.sampled_from([11, 11, 11, 10]))
    values = draw(st.lists(any_float, min_size=n * width, max_size=n * width))
    return np.array(values, dtype=np.float64).reshape(n, width)


@st.composite
def glitches(draw):
    """Per observation: None (fine) or a corruption of one field."""
    return draw(st.lists(st.one_of(st.none(), st.tuples(
        st.sampled_from(["X_WE", "affordance", "tool", "t", "gripper", "lost"]), any_float)),
        min_size=1, max_size=40))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(chunk_list=st.lists(chunks(), min_size=1, max_size=6), glitch_list=glitches(),
       on_jump=st.sampled_from(["clamp", "refuse"]), max_refusals=st.integers(1, 30))
def test_property_runner_never_raises_never_sends_bad_commands_always_ends(chunk_list, glitch_list, on_jump,
                                                                          max_refusals):
    time_limit = 1.5

    def glitch(k, s: RobotState):
        g = glitch_list[k % len(glitch_list)]
        if g is None:
            return s
        field, v = g
        if field == "X_WE":
            s.X_WE = s.X_WE.copy()
            s.X_WE[0, 3] = v
        elif field == "affordance":
            s.affordances["obj"] = s.affordances["obj"].copy()
            s.affordances["obj"][1, 1] = v
        elif field == "tool":
            s.tools["ee"] = s.tools["ee"].copy()
            s.tools["ee"][2, 3] = v
        elif field == "t":
            s.t = v
        elif field == "gripper":
            s.gripper = v
        else:
            s.lost = frozenset({"obj"})
        return s

    robot = GlitchyRobot(glitch)
    limits = spec().safety
    s = spec(time_limit=time_limit, on_jump=on_jump, max_refusals=max_refusals)
    result = TaskRunner(s, {"S1": ChunkPolicy(chunk_list)}).run(robot)
    assert len(result.subtasks) == 1
    assert len(robot.commands) <= time_limit * s.rate_hz + 1e-9  # ended within the time limit
    assert robot.t <= time_limit + 1e-9
    assert_commands_safe(robot, limits)
