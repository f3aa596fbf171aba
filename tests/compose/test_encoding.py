"""ObservationEncoder and ToolRetarget: the sub-task's frame, what the policy is shown,
its history, and hand targets back."""

from types import SimpleNamespace

import numpy as np
import pytest

from afford.compose import ObservationEncoder, RobotState, ToolRetarget
from afford.compose.encoding import symmetric_turn
from afford.frames import bearing, invert_pose, make_pose, make_representation, rotation_z

DOWN = np.diag([1.0, -1.0, -1.0])  # the hand pointing down at the table


def _step(tool="ee", symmetric=False):
    return SimpleNamespace(affordance="obj", tool=tool, symmetric_affordance=symmetric)


def _state(X_WE, gripper=0.0, obj=None, mug=None):
    obj = make_pose(rotation_z(0.3), [0.6, 0.1, 0.05]) if obj is None else obj
    tools = {"ee": X_WE.copy()}
    if mug is not None:
        tools["mug"] = mug
    return RobotState(t=0.0, X_WE=X_WE, gripper=gripper, tools=tools, affordances={"obj": obj})


def _encoder(step=None, **kw):
    return ObservationEncoder(make_representation("oriented"), step or _step(), **kw)


def test_the_state_is_encoded_in_the_frame_anchored_at_the_start():
    rep = make_representation("oriented")
    start = _state(make_pose(DOWN, [0.3, 0.0, 0.4]))
    enc = _encoder()
    enc.anchor_at(start)
    later = _state(make_pose(DOWN, [0.35, 0.02, 0.3]), gripper=0.2)
    anchor = rep.anchor(start.affordances["obj"], start.X_WE[:3, 3])
    expected = rep.encode_state(anchor, later.X_WE, 0.2, later.affordances["obj"], later.X_WE)
    np.testing.assert_array_equal(enc.encode(later), expected)


def test_a_policy_with_progress_input_sees_its_last_progress_after_the_state():
    enc = _encoder(remembers=True)
    state = _state(make_pose(DOWN, [0.3, 0.0, 0.4]))
    enc.anchor_at(state)
    assert enc.encode(state)[-1] == 0.0  # before its first action
    enc.remember(0.42)
    plain = _encoder()
    plain.anchor_at(state)
    np.testing.assert_array_equal(enc.encode(state), np.r_[plain.encode(state), 0.42])


def test_the_history_starts_full_of_the_first_encoding_and_then_slides():
    enc = _encoder(horizon=3)
    a, b, c = np.zeros(4), np.ones(4), np.full(4, 2.0)
    enc.begin(a)
    enc.begin(b)  # only the sub-task's first encoding fills it
    np.testing.assert_array_equal(enc.window(), [a, a, a])
    enc.push(b)
    enc.push(c)
    np.testing.assert_array_equal(enc.window(), [a, b, c])


def test_an_action_repeating_the_hands_encoding_decodes_to_where_the_hand_is():
    enc = _encoder()
    state = _state(make_pose(rotation_z(0.5) @ DOWN, [0.32, -0.05, 0.35]))
    enc.anchor_at(state)
    obs = enc.encode(state)
    decoded = enc.decode(np.r_[obs[:9], 1.0, 0.3][None], state)
    np.testing.assert_allclose(decoded.X_WE[0], state.X_WE, atol=1e-9)
    assert decoded.gripper[0] == 1.0 and decoded.progress[0] == pytest.approx(0.3)


def test_an_affordance_the_closed_hand_carries_is_shown_where_it_was_grasped():
    enc = _encoder()
    X_WE = make_pose(DOWN, [0.6, 0.1, 0.15])
    obj = make_pose(np.eye(3), [0.6, 0.1, 0.05])
    enc.anchor_at(_state(X_WE, obj=obj))
    X_EA = invert_pose(X_WE) @ obj
    lifted = make_pose(DOWN, [0.6, 0.1, 0.35])
    shown = enc.affordance(_state(X_WE, gripper=1.0, obj=obj))
    np.testing.assert_allclose(shown[:3, 3], obj[:3, 3])
    carried = enc.affordance(_state(lifted, gripper=1.0, obj=lifted @ X_EA))
    np.testing.assert_allclose(carried[:3, 3], obj[:3, 3])  # still where the hand closed on it
    let_go = enc.affordance(_state(lifted, gripper=0.0, obj=lifted @ X_EA))
    np.testing.assert_allclose(let_go[:3, 3], (lifted @ X_EA)[:3, 3])


def test_a_tool_let_go_of_is_shown_carried_by_its_last_grasp():
    enc = _encoder(_step(tool="mug"))
    X_WE = make_pose(DOWN, [0.4, 0.0, 0.3])
    grasp = make_pose(rotation_z(0.2), [0.0, 0.01, 0.09])
    held = _state(X_WE, gripper=1.0, mug=X_WE @ grasp)
    enc.anchor_at(held)
    assert enc.grasp is None
    enc.encode(held)
    np.testing.assert_allclose(enc.grasp, grasp, atol=1e-12)
    away = make_pose(DOWN, [0.45, 0.05, 0.35])
    released = _state(away, gripper=0.0, mug=make_pose(np.eye(3), [0.4, 0.0, 0.05]))
    rep = make_representation("oriented")
    expected = rep.encode_state(enc.anchor, away @ grasp, 0.0, enc.affordance(released), away)
    np.testing.assert_allclose(enc.encode(released), expected, atol=1e-12)


def test_a_round_affordance_is_shown_turned_to_the_demonstrations_bearing():
    demo = np.radians(106.0)
    state = _state(make_pose(DOWN, [0.3, 0.0, 0.4]))
    enc = _encoder(_step(symmetric=True))
    turn = enc.turn_to(demo, state)
    assert turn != 0.0
    assert bearing(enc.affordance(state), state.X_WE[:3, 3]) == pytest.approx(demo)
    np.testing.assert_array_equal(enc.affordance(state)[:3, 3], state.affordances["obj"][:3, 3])
    assert symmetric_turn(demo, state, _step(symmetric=False)) == 0.0
    assert symmetric_turn(None, state, _step(symmetric=True)) == 0.0
    above = _state(make_pose(DOWN, [0.6, 0.1, 0.4]))  # the tool straight above: no bearing
    assert symmetric_turn(demo, above, _step(symmetric=True)) == 0.0


def test_an_unencodable_observation_is_none():
    enc = _encoder()
    state = _state(make_pose(DOWN, [0.3, 0.0, 0.4]))
    enc.anchor_at(state)
    bad = _state(make_pose(DOWN, [0.3, 0.0, 0.4]), obj=np.full((4, 4), np.nan))
    assert enc.encode(bad) is None


def test_retargeting_puts_the_tool_where_the_demonstrations_grasp_would_have():
    demo_grasp = make_pose(rotation_z(0.1), [0.0, 0.0, 0.1])
    now = make_pose(rotation_z(-0.2), [0.01, -0.02, 0.08])
    targets = np.stack([make_pose(DOWN, [0.4, 0.0, 0.3]), make_pose(rotation_z(1.0) @ DOWN, [0.5, 0.1, 0.2])])
    moved = ToolRetarget(demo_grasp)(targets, now)
    np.testing.assert_allclose(moved @ now, targets @ demo_grasp, atol=1e-12)  # the tool's poses
    np.testing.assert_allclose(ToolRetarget(demo_grasp)(targets, demo_grasp), targets, atol=1e-12)


@pytest.mark.parametrize("demo, enabled, now", [(None, True, "g"), ("g", False, "g"), ("g", True, None)])
def test_no_retargeting_without_a_demonstrated_grasp_a_held_tool_or_the_sub_tasks_leave(demo, enabled, now):
    g = make_pose(rotation_z(0.1), [0.0, 0.0, 0.1])
    targets = np.stack([make_pose(DOWN, [0.4, 0.0, 0.3])])
    out = ToolRetarget(g if demo else None, enabled)(targets, g if now else None)
    assert out is targets


def _pushed_start(start=None, step=None):
    """An encoder (of ``step``) anchored at a start and shown it once, and that start."""
    start = _state(make_pose(DOWN, [0.3, 0.0, 0.4])) if start is None else start
    enc = _encoder(step)
    enc.anchor_at(start)
    enc.begin(enc.encode(start))
    return enc, start


def test_an_affordance_pushed_away_from_the_tool_starts_the_sub_task_afresh():
    """A saucer pushed 12 cm while the hand carries the cup: the frame is anchored again,
    turned toward the tool as at a start, and the history holds only the pushed state."""
    rep = make_representation("oriented")
    enc, start = _pushed_start()
    old_anchor = enc.anchor
    pushed = _state(start.X_WE, obj=make_pose(rotation_z(0.3), [0.62, 0.22, 0.05]))
    encoded = enc.encode(pushed)
    assert enc.pushed == pytest.approx(np.hypot(0.02, 0.12))
    expected = rep.anchor(pushed.affordances["obj"], pushed.X_WE[:3, 3])
    np.testing.assert_allclose(enc.anchor.R_WR, expected.R_WR)
    assert not np.allclose(enc.anchor.R_WR, old_anchor.R_WR)
    np.testing.assert_array_equal(encoded, rep.encode_state(expected, pushed.X_WE, 0.0,
                                                            pushed.affordances["obj"], pushed.X_WE))
    enc.push(encoded)  # the emptied history is filled again, as at a start
    np.testing.assert_array_equal(enc.window(), [encoded, encoded])
    enc.encode(pushed)
    assert enc.pushed == 0.0  # it stays where it was pushed: no second start


@pytest.mark.parametrize("case", ["turned", "carried", "quick hand", "nudged"])
def test_a_turned_carried_or_nudged_affordance_or_a_quick_hand_keeps_the_frame(case):
    enc, start = _pushed_start()
    anchor = enc.anchor
    X_WE, obj = start.X_WE.copy(), start.affordances["obj"].copy()
    if case == "turned":  # a handle going round its cup, turned back by someone: 6 cm, 30 deg
        obj = make_pose(rotation_z(0.3 + np.radians(30)), obj[:3, 3] + [0.05, 0.03, 0.0])
    elif case == "carried":  # the hand drags it along
        X_WE[:3, 3] += [0.05, 0.03, 0.0]
        obj[:3, 3] += [0.05, 0.03, 0.0]
    elif case == "quick hand":  # the hand jumps 6 cm toward a still target
        X_WE[:3, 3] += [0.06, 0.0, 0.0]
    else:  # 2 cm: within what tracking and contact move it
        obj[:3, 3] += [0.02, 0.0, 0.0]
    enc.encode(_state(X_WE, obj=obj))
    assert enc.pushed == 0.0 and enc.anchor is anchor and enc.history is not None


def _closed_near(obj_from_hand):
    """An encoder whose bare hand closed ``obj_from_hand`` metres from the affordance, anchored there."""
    X_WE = make_pose(DOWN, [0.5, 0.1, 0.1])
    obj = make_pose(rotation_z(0.3), X_WE[:3, 3] + [obj_from_hand, 0.0, 0.0])
    return _pushed_start(_state(X_WE, gripper=0.9, obj=obj))


def test_a_target_the_fingers_closed_on_is_not_pushed_when_it_jumps():
    """T1's pinch, 6 cm from the handle: the cup slides 5 cm in a tick as it turns. The hand
    moved it, so the frame stays; once the fingers open, the same jump is a push again."""
    enc, start = _closed_near(0.06)
    anchor = enc.anchor
    jumped = start.affordances["obj"].copy()
    jumped[:3, 3] += [0.0, 0.05, 0.0]
    enc.encode(_state(start.X_WE, gripper=0.9, obj=jumped))
    assert enc.pushed == 0.0 and enc.anchor is anchor and enc.history is not None
    enc.encode(_state(start.X_WE, gripper=0.0, obj=jumped))  # the fingers open
    back = jumped.copy()
    back[:3, 3] -= [0.0, 0.05, 0.0]
    enc.encode(_state(start.X_WE, gripper=0.0, obj=back))
    assert enc.pushed == pytest.approx(0.05)


def test_a_target_far_from_the_closed_hand_is_still_pushed():
    """T2: the hand holds the cup and the saucer, 25 cm away, is pushed 12 cm: a push."""
    enc, start = _closed_near(0.25)
    pushed = start.affordances["obj"].copy()
    pushed[:3, 3] += [0.0, 0.12, 0.0]
    enc.encode(_state(start.X_WE, gripper=0.9, obj=pushed))
    assert enc.pushed == pytest.approx(0.12)


def test_a_target_near_a_hand_holding_a_tool_is_still_pushed():
    """The fingers hold a tool (a spoon over the cup): the cup pushed near it is a push."""
    X_WE = make_pose(DOWN, [0.5, 0.1, 0.1])
    spoon = make_pose(DOWN, [0.5, 0.1, 0.05])
    obj = make_pose(rotation_z(0.3), [0.55, 0.1, 0.05])
    enc, _ = _pushed_start(_state(X_WE, gripper=0.9, obj=obj, mug=spoon), _step(tool="mug"))
    pushed = obj.copy()
    pushed[:3, 3] += [0.0, 0.06, 0.0]
    enc.encode(_state(X_WE, gripper=0.9, obj=pushed, mug=spoon))
    assert enc.pushed == pytest.approx(0.06)
