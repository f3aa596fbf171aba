"""Where a carried target is seen: held at the grasp while the hand carries it, followed
otherwise, and the same decision one observation at a time and for a whole sequence."""

import numpy as np
import pytest

from afford.frames import (
    AffordanceHold,
    held_sources,
    make_pose,
    make_representation,
    rotation_z,
    seen_affordances,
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


def test_bad_shapes_are_named():
    X_WA, X_WE, g = _lift()
    with pytest.raises(ValueError, match="held_sources takes"):
        held_sources(X_WA, X_WE[:-1], g)
