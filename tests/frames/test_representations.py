import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from afford.frames import (
    ACTION_DIM,
    ALL_REPRESENTATIONS,
    make_pose,
    make_representation,
    matrix_from_rot6d,
    progress_labels,
    rotation_z,
)
from afford.frames.representations import NEAR_SCALE, RANGE, REPRESENTATIONS

N_STEPS = 16


def random_pose(rng, scale=0.5):
    return make_pose(Rotation.random(random_state=rng.integers(1 << 31)).as_matrix(), rng.normal(size=3) * scale)


def scene(seed):
    """A sub-task in world coordinates: affordance, tool/EE history and EE targets."""
    rng = np.random.default_rng(seed)
    X_WA = random_pose(rng)
    X_WE = np.stack([random_pose(rng) for _ in range(3)])
    X_ET = random_pose(rng, scale=0.1)  # a held tool, rigidly attached
    X_WT = X_WE @ X_ET
    X_WE_target = np.stack([random_pose(rng) for _ in range(N_STEPS)])
    return X_WA, X_WT, X_WE, X_WE_target, rng.uniform(size=3), rng.uniform(size=N_STEPS)


def encode(rep, X_WA, X_WT, X_WE, X_WE_target, gripper, gripper_cmd):
    anchor = rep.anchor(X_WA, X_WT[0, :3, 3])
    X_WA_hist = np.broadcast_to(X_WA, X_WE.shape)
    states = rep.encode_state(anchor, X_WT, gripper, X_WA_hist, X_WE)
    actions = rep.encode_actions(anchor, X_WE_target, gripper_cmd, progress_labels(N_STEPS), X_WA, X_WE[-1])
    return anchor, states, actions


@pytest.mark.parametrize("name", ALL_REPRESENTATIONS)
def test_shapes_and_dims(name):
    rep = make_representation(name)
    X_WA, X_WT, X_WE, X_WE_target, g, gc = scene(0)
    _, states, actions = encode(rep, X_WA, X_WT, X_WE, X_WE_target, g, gc)
    expected_state = 19 if name.startswith("oriented") else 10 if name == "image" else 22
    assert rep.state_dim == expected_state
    assert states.shape == (3, expected_state)
    assert actions.shape == (N_STEPS, ACTION_DIM)
    np.testing.assert_allclose(actions[:, 10], np.linspace(0, 1, N_STEPS))
    np.testing.assert_allclose(actions[:, 9], gc)
    np.testing.assert_allclose(states[:, 9], g)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from(ALL_REPRESENTATIONS))
def test_encode_then_decode_returns_the_world_targets(seed, name):
    rep = make_representation(name)
    X_WA, X_WT, X_WE, X_WE_target, g, gc = scene(seed)
    anchor, _, actions = encode(rep, X_WA, X_WT, X_WE, X_WE_target, g, gc)
    decoded = rep.decode_actions(anchor, actions, X_WA, X_WE[-1])
    np.testing.assert_allclose(decoded.X_WE, X_WE_target, atol=1e-9)
    np.testing.assert_allclose(decoded.gripper, gc)
    np.testing.assert_allclose(decoded.progress, np.linspace(0, 1, N_STEPS))


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from(ALL_REPRESENTATIONS))
def test_rigid_motion_of_the_whole_scene(seed, name):
    """Every relative representation is invariant to moving the whole scene; global is not, and
    the image-based policy's state is the hand in the world (its actions are relative)."""
    rep = make_representation(name)
    X_WA, X_WT, X_WE, X_WE_target, g, gc = scene(seed)
    rng = np.random.default_rng(seed + 1)
    G = random_pose(rng, scale=1.0)
    if name == "oriented":  # gravity-aligned: invariant to motions that keep "up"
        G = make_pose(rotation_z(rng.uniform(-np.pi, np.pi)), rng.normal(size=3))
    _, s0, a0 = encode(rep, X_WA, X_WT, X_WE, X_WE_target, g, gc)
    _, s1, a1 = encode(rep, G @ X_WA, G @ X_WT, G @ X_WE, G @ X_WE_target, g, gc)
    if name == "global":
        assert not np.allclose(s0, s1, atol=1e-6)
        assert not np.allclose(a0, a1, atol=1e-6)
    elif name == "image":
        assert not np.allclose(s0, s1, atol=1e-6)
        np.testing.assert_allclose(a1, a0, atol=1e-9)
    else:
        np.testing.assert_allclose(s1, s0, atol=1e-9)
        np.testing.assert_allclose(a1, a0, atol=1e-9)


def test_the_image_state_sees_the_hand_and_no_object():
    rep = make_representation("image")
    X_WA, X_WT, X_WE, X_WE_target, g, gc = scene(3)
    _, states, _ = encode(rep, X_WA, X_WT, X_WE, X_WE_target, g, gc)
    rng = np.random.default_rng(0)
    moved_tools = np.stack([random_pose(rng, scale=1.0) @ X for X in X_WT])
    _, states_moved, _ = encode(rep, random_pose(rng, scale=1.0) @ X_WA, moved_tools, X_WE, X_WE_target, g, gc)
    np.testing.assert_array_equal(states_moved, states)
    np.testing.assert_allclose(states[:, :3], X_WE[:, :3, 3])


def test_oriented_paper_state_places_the_tool_on_the_funnel_axis_whatever_the_bearing():
    rep = make_representation("oriented_paper")
    X_WA = make_pose(np.eye(3), [0.6, 0.0, 0.05])
    for bearing in np.linspace(-np.pi, np.pi, 9):
        p_WT = X_WA[:3, 3] + 0.3 * np.array([np.cos(bearing), np.sin(bearing), 0.5])
        X_WT = make_pose(rotation_z(bearing), p_WT)
        anchor = rep.anchor(X_WA, p_WT)
        state = rep.encode_state(anchor, X_WT, 0.0, X_WA, X_WT)
        np.testing.assert_allclose(state[:3], [np.linalg.norm(p_WT - X_WA[:3, 3]), 0, 0], atol=1e-12)


def test_oriented_default_is_gravity_aligned_and_the_paper_variant_keeps_its_name():
    """``oriented`` turns about world z only: the tool lies in its x-z plane, z stays up."""
    rep = make_representation("oriented")
    assert rep.variant == "gravity" and make_representation("oriented_paper").variant == "paper"
    X_WA = make_pose(rotation_z(0.7), [0.6, 0.0, 0.05])
    for bearing in np.linspace(-np.pi, np.pi, 9):
        p_WT = X_WA[:3, 3] + 0.3 * np.array([np.cos(bearing), np.sin(bearing), 0.5])
        anchor = rep.anchor(X_WA, p_WT)
        np.testing.assert_allclose(anchor.R_WR[:, 2], [0, 0, 1], atol=1e-12)
        state = rep.encode_state(anchor, make_pose(np.eye(3), p_WT), 0.0, X_WA, make_pose(np.eye(3), p_WT))
        np.testing.assert_allclose(state[:3], [0.3, 0, 0.15], atol=1e-12)


def test_old_representation_name_is_refused_with_its_new_name():
    with pytest.raises(ValueError, match="'oriented_gravity' was renamed.*now called 'oriented'"):
        make_representation("oriented_gravity")


def test_oriented_frame_origin_follows_a_moving_target_but_not_its_rotation():
    rep = make_representation("oriented_paper")  # Algorithm 1's frame (the default is gravity-aligned)
    X_WA0 = make_pose(np.eye(3), [0.5, 0.0, 0.0])
    p_WT = np.array([0.3, 0.2, 0.3])
    anchor = rep.anchor(X_WA0, p_WT)
    X_WA1 = make_pose(rotation_z(0.5), [0.6, 0.1, 0.0])
    X_WT = make_pose(np.eye(3), p_WT)
    s0 = rep.encode_state(anchor, X_WT, 0.0, X_WA0, X_WT)
    s1 = rep.encode_state(anchor, X_WT, 0.0, X_WA1, X_WT)
    p_AT0 = p_WT - X_WA0[:3, 3]
    R_OA0 = matrix_from_rot6d(s0[10:16])  # = R_WO^T, since R_WA(t0) is the identity
    # Algorithm 1: the funnel axis x_O points from the affordance to the tool at t0
    np.testing.assert_allclose(R_OA0[0], p_AT0 / np.linalg.norm(p_AT0), atol=1e-12)
    np.testing.assert_allclose(s0[:3], [np.linalg.norm(p_AT0), 0, 0], atol=1e-12)
    # after the move: the tool seen from the moved origin, in the unmoved (anchored) axes ...
    np.testing.assert_allclose(s1[:3], R_OA0 @ (p_WT - X_WA1[:3, 3]), atol=1e-12)
    # ... and R_OA(t) = R_WO^T R_WA(t) reports exactly the object's turn
    np.testing.assert_allclose(matrix_from_rot6d(s1[10:16]), R_OA0 @ rotation_z(0.5), atol=1e-12)
    np.testing.assert_allclose(s1[3:10], s0[3:10], atol=1e-12)  # the tool's own rotation and gripper: unchanged


@pytest.mark.parametrize("name", REPRESENTATIONS)
def test_contact_scale_offset_tells_a_pinch_from_a_grasp(name):
    # T1's pinch holds the cup's wall about 6 cm from the handle, its grasp 1.5 cm: a small
    # part of p_RT's range, but far apart once squashed at the contact's scale
    rep = make_representation(name)
    X_WA = make_pose(rotation_z(0.7), [0.5, 0.1, 0.04])
    anchor = rep.anchor(X_WA, np.array([0.3, -0.1, 0.4]))
    near = []
    for offset in ([0.0, 0.015, 0.0], [0.0, 0.057, 0.0]):
        X_WT = make_pose(np.eye(3), X_WA[:3, 3] + offset)
        state = rep.encode_state(anchor, X_WT, 0.9, X_WA, X_WT)
        p_RA = state[16:19] if rep.includes_target_position else np.zeros(3)
        np.testing.assert_allclose(state[-3:], np.tanh((state[:3] - p_RA) / NEAR_SCALE), atol=1e-12)
        near.append(state[-3:])
    assert rep.state_fields[-3:] == (RANGE,) * 3 and len(rep.state_names) == rep.state_dim
    assert np.linalg.norm(near[1] - near[0]) > 0.5  # 0.042 m: 0.2 of a 40 cm range normalised to [-1, 1]


def test_progress_labels():
    np.testing.assert_allclose(progress_labels(5), [0, 0.25, 0.5, 0.75, 1])
    for bad in (1, 0, 2.5):
        with pytest.raises(ValueError, match="at least 2 steps"):
            progress_labels(bad)


def test_bad_inputs_name_the_problem():
    rep = make_representation("oriented")
    X = make_pose(np.eye(3), [0.5, 0, 0])
    anchor = rep.anchor(X, [0.2, 0, 0.3])
    with pytest.raises(ValueError, match="unknown representation 'wrist'"):
        make_representation("wrist")
    with pytest.raises(ValueError, match="gripper must have shape"):
        rep.encode_state(anchor, np.stack([X, X]), [0.0], np.stack([X, X]), np.stack([X, X]))
    with pytest.raises(ValueError, match="gripper state contains NaN"):
        rep.encode_state(anchor, X, np.nan, X, X)
    with pytest.raises(ValueError, match="actions must have shape"):
        rep.decode_actions(anchor, np.zeros((4, 10)), X, X)
    with pytest.raises(ValueError, match="actions contains NaN"):
        rep.decode_actions(anchor, np.full((4, 11), np.nan), X, X)
    with pytest.raises(ValueError, match="progress contains NaN"):
        rep.encode_actions(anchor, np.stack([X, X]), [0, 0], [0, np.nan], X, X)
    with pytest.raises(ValueError, match="coincides"):
        rep.anchor(X, X[:3, 3])
