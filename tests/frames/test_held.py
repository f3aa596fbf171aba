"""Where a carried target is seen: held at the grasp while the hand carries it, followed
otherwise; where a released tool is seen: carried by its last grasp; and the same decisions
one observation at a time and for a whole sequence."""

import numpy as np
import pytest

from afford.frames import (
    AffordanceHold,
    ToolRelease,
    held_sources,
    invert_pose,
    make_pose,
    make_representation,
    rotation_z,
    seen_affordances,
    seen_tools,
)


def _lift(T=30, close_at=10, lift_from=15):
    """The hand comes down over a handle, closes on it and lifts it 1 cm a step."""
    X_WE, X_WA, g = [], [], []
    for t in range(T):
        z = 0.02 * max(close_at - t, 0) + 0.01 * max(t - lift_from, 0)
        X_WE.append(make_pose(np.eye(3), [0.5, 0.0, 0.10 + z]))
        X_WA.append(make_pose(rotation_z(0.2), [0.5, 0.0, 0.10 + 0.01 * max(t - lift_from, 0)]))
        g.append(1.0 if t >= close_at else 0.0)
    return np.array(X_WA), np.array(X_WE), np.array(g)


def test_a_lifted_target_is_seen_where_it_was_grasped_so_the_lift_shows_in_the_state():
    X_WA, X_WE, g = _lift()
    sources = held_sources(X_WA, X_WE, g)
    assert sources[:10].tolist() == list(range(10))  # open hand: followed
    assert (sources[10:] == 10).all()  # closed on it, and it moves with the hand
    rep = make_representation("oriented")
    anchor = rep.anchor(X_WA[0], X_WE[0, :3, 3])
    seen = seen_affordances(X_WA, X_WE, g)
    heights = rep.encode_state(anchor, X_WE, g, seen, X_WE)[:, 2]
    followed = rep.encode_state(anchor, X_WE, g, X_WA, X_WE)[:, 2]
    assert heights[-1] - heights[15] == pytest.approx(0.14)  # the 14 cm lift
    assert followed[-1] == pytest.approx(followed[15])  # the frame that follows hides it
    np.testing.assert_allclose(seen[:, :3, :3], X_WA[:, :3, :3])  # orientation stays live


def test_a_target_the_closed_hand_moves_past_is_followed():
    """T2: the hand holds the cup and moves over the saucer, which a person then moves."""
    T = 20
    X_WE = np.array([make_pose(np.eye(3), [0.4 + 0.01 * t, 0.0, 0.2]) for t in range(T)])
    X_WA = np.array([make_pose(np.eye(3), [0.6, 0.05 * (t >= 12), 0.0]) for t in range(T)])
    g = np.ones(T)
    sources = held_sources(X_WA, X_WE, g)
    assert (sources[1:] == np.arange(1, T)).all()  # left the hand's pose at once
    assert seen_affordances(X_WA, X_WE, g)[15, 1, 3] == pytest.approx(0.05)  # the move is seen


def test_a_target_that_slips_is_followed_until_the_hand_opens_and_closes_again():
    X_WA, X_WE, g = _lift(T=40)
    X_WA[22:, 0, 3] += 0.02  # slips 2 cm in the fingers at step 22
    g[30:33] = 0.0  # lets go and grasps again
    sources = held_sources(X_WA, X_WE, g)
    assert (sources[10:22] == 10).all()
    assert sources[22:30].tolist() == list(range(22, 30))  # not held again while closed
    assert (sources[33:] == 33).all()


def test_one_observation_at_a_time_agrees_with_the_sequence():
    X_WA, X_WE, g = _lift(T=40)
    X_WA[22:, 0, 3] += 0.02
    g[30:33] = 0.0
    want = seen_affordances(X_WA, X_WE, g)
    hold = AffordanceHold()
    for t in range(len(X_WA)):
        first = hold(X_WA[t], X_WE[t], g[t])
        np.testing.assert_array_equal(first, want[t])
        np.testing.assert_array_equal(hold(X_WA[t], X_WE[t], g[t]), first)  # asking twice


def test_the_reach_at_closing_is_kept_until_the_gripper_opens():
    X_WE = make_pose(np.eye(3), [0.5, 0.1, 0.1])
    hold = AffordanceHold()
    hold(make_pose(rotation_z(0.3), [0.5, 0.16, 0.1]), X_WE, 0.0)
    assert hold.closed_reach is None  # open
    hold(make_pose(rotation_z(0.3), [0.5, 0.16, 0.1]), X_WE, 0.9)
    assert hold.closed_reach == pytest.approx(0.06)
    hold(make_pose(rotation_z(0.3), [0.5, 0.30, 0.1]), X_WE, 0.9)  # slid away: still the closing's
    assert hold.closed_reach == pytest.approx(0.06)
    hold(make_pose(rotation_z(0.3), [0.5, 0.30, 0.1]), X_WE, 0.1)
    assert hold.closed_reach is None


def test_bad_shapes_are_named():
    X_WA, X_WE, g = _lift()
    with pytest.raises(ValueError, match="held_sources takes"):
        held_sources(X_WA, X_WE[:-1], g)


def _lay_down(T=30, open_at=12):
    """The hand carries a spoon 6 cm ahead of it, lays it down, opens and lifts 1 cm a step."""
    grasp = make_pose(rotation_z(0.3), [0.06, 0.0, -0.01])
    X_WE, X_WT, g = [], [], []
    for t in range(T):
        X_WE.append(make_pose(np.eye(3), [0.5 + 0.005 * min(t, open_at), 0.0, 0.1 + 0.01 * max(t - open_at, 0)]))
        X_WT.append(X_WE[min(t, open_at - 1)] @ grasp if t >= open_at else X_WE[t] @ grasp)
        g.append(0.0 if t >= open_at else 1.0)
    return np.array(X_WT), np.array(X_WE), np.array(g), grasp


def test_a_released_tool_is_seen_carried_by_its_last_grasp_so_the_hand_backing_off_shows():
    X_WT, X_WE, g, grasp = _lay_down()
    seen = seen_tools(X_WT, X_WE, g)
    np.testing.assert_array_equal(seen[:12], X_WT[:12])  # held: where it is
    np.testing.assert_allclose(seen[12:], X_WE[12:] @ grasp, atol=1e-12)  # let go: with the hand
    rep = make_representation("oriented")
    anchor = rep.anchor(make_pose(np.eye(3), [0.7, 0.0, 0.0]), X_WT[0, :3, 3])
    X_WA = np.repeat(make_pose(np.eye(3), [0.7, 0.0, 0.0])[None], len(g), axis=0)
    heights = rep.encode_state(anchor, seen, g, X_WA, X_WE)[:, 2]
    lying = rep.encode_state(anchor, X_WT, g, X_WA, X_WE)[:, 2]
    assert heights[-1] - heights[12] == pytest.approx(0.17)  # the 17 cm back-off is seen
    assert lying[-1] == pytest.approx(lying[12])  # the tool as it lies hides it
    # the hand's last closed step sets the grasp: where the tool was let go, nothing jumps
    assert np.linalg.norm(seen[12, :3, 3] - X_WT[11, :3, 3]) < 0.011


def test_a_tool_never_held_and_the_hand_itself_are_seen_as_they_are():
    X_WT, X_WE, g, _ = _lay_down()
    np.testing.assert_array_equal(seen_tools(X_WT, X_WE, np.zeros_like(g)), X_WT)
    np.testing.assert_array_equal(seen_tools(X_WE, X_WE, g), X_WE)
    release = ToolRelease()
    release(X_WE[0], X_WE[0], 1.0)
    assert release.grasp is None  # the hand holds no grasp of itself


def test_a_released_tool_one_observation_at_a_time_agrees_with_the_sequence():
    X_WT, X_WE, g, _ = _lay_down(T=40)
    g[30:] = 1.0  # grasped again: seen where it is from then on
    X_WT[30:] = X_WE[30:] @ (invert_pose(X_WE[30]) @ X_WT[29])
    want = seen_tools(X_WT, X_WE, g)
    np.testing.assert_array_equal(want[30:], X_WT[30:])
    release = ToolRelease()
    for t in range(len(g)):
        first = release(X_WT[t], X_WE[t], g[t])
        np.testing.assert_array_equal(first, want[t])
        np.testing.assert_array_equal(release(X_WT[t], X_WE[t], g[t]), first)  # asking twice
    with pytest.raises(ValueError, match="seen_tools takes"):
        seen_tools(X_WT, X_WE[:-1], g)
