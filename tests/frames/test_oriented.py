import numpy as np
import pytest
from hypothesis import assume, example, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from afford.frames import (
    OrientedAffordanceFrame,
    align_rotation,
    check_rotation,
    invert_pose,
    make_pose,
    rotation_angle,
    transform_points,
)

X_AXIS = np.array([1.0, 0.0, 0.0])
vectors = arrays(np.float64, 3, elements=st.floats(-10, 10)).filter(lambda v: np.linalg.norm(v) > 1e-6)
quats = arrays(np.float64, 4, elements=st.floats(-1, 1)).filter(lambda q: np.linalg.norm(q) > 1e-3)


def minimal_rotation_reference(d):
    """Independent construction: scipy's rotation vector along x cross d with the angle between."""
    d = d / np.linalg.norm(d)
    axis = np.cross(X_AXIS, d)
    angle = np.arctan2(np.linalg.norm(axis), X_AXIS @ d)
    return Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).as_matrix()


@given(vectors)
@example(np.array([-1.0, 4.69432596e-160, 4.69432596e-160]))  # its squares underflow
def test_align_rotation_maps_x_onto_d_and_is_a_rotation(d):
    R = align_rotation(d)
    check_rotation(R, tol=1e-9)
    np.testing.assert_allclose(R @ X_AXIS, d / np.linalg.norm(d), atol=1e-12)


@given(vectors)
def test_align_rotation_is_the_minimal_rotation(d):
    dn = d / np.linalg.norm(d)
    assume(np.linalg.norm(np.cross(X_AXIS, dn)) > 1e-6)
    np.testing.assert_allclose(align_rotation(d), minimal_rotation_reference(d), atol=1e-9)
    # minimal: the rotation angle equals the angle between x and d
    angle = rotation_angle(np.eye(3), align_rotation(d))
    assert angle == pytest.approx(np.arccos(np.clip(dn[0], -1, 1)), abs=1e-9)


def test_align_rotation_on_the_axis():
    np.testing.assert_array_equal(align_rotation([2.0, 0, 0]), np.eye(3))
    R = align_rotation([-3.0, 0, 0])
    check_rotation(R)
    np.testing.assert_allclose(R @ X_AXIS, -X_AXIS)
    assert rotation_angle(np.eye(3), R) == pytest.approx(np.pi)
    # the half-turn axis is perpendicular to x
    np.testing.assert_allclose(Rotation.from_matrix(R).as_rotvec()[0], 0.0, atol=1e-12)


@pytest.mark.parametrize("sign", [1.0, -1.0])
@pytest.mark.parametrize("eps", [1e-9, 1e-10, 1e-12, 1e-15])
def test_align_rotation_stable_near_the_axis(sign, eps):
    for phi in np.linspace(0, 2 * np.pi, 7):
        d = np.array([sign * np.cos(eps), np.sin(eps) * np.cos(phi), np.sin(eps) * np.sin(phi)])
        R = align_rotation(d)
        check_rotation(R, tol=1e-12)
        np.testing.assert_allclose(R @ X_AXIS, d, atol=1e-14)
        expected = eps if sign > 0 else np.pi - eps
        assert rotation_angle(np.eye(3), R) == pytest.approx(expected, abs=1e-7)


@pytest.mark.parametrize("bad", [[0, 0, 0], [np.nan, 1, 0], [np.inf, 0, 0], [1, 2]])
def test_align_rotation_rejects_bad_directions(bad):
    with pytest.raises(ValueError, match="direction d"):
        align_rotation(bad)


@given(quats, vectors, vectors)
def test_tool_starts_on_the_funnel_axis(q, p_WA, p_WT):
    """p_OT(t0) = (|p_AT|, 0, 0) whatever the robot's bearing to the object."""
    assume(np.linalg.norm(p_WT - p_WA) > 1e-3)
    X_WA = make_pose(Rotation.from_quat(q).as_matrix(), p_WA)
    frame = OrientedAffordanceFrame.anchor(X_WA, p_WT)
    p_OT = transform_points(invert_pose(frame.pose(X_WA)), p_WT)
    np.testing.assert_allclose(p_OT, [np.linalg.norm(p_WT - p_WA), 0, 0], atol=1e-9)


@given(quats, vectors, vectors)
def test_gravity_variant_stays_upright_and_faces_the_tool(q, p_WA, p_WT):
    assume(np.linalg.norm((p_WT - p_WA)[:2]) > 1e-3)
    X_WA = make_pose(Rotation.from_quat(q).as_matrix(), p_WA)
    frame = OrientedAffordanceFrame.anchor(X_WA, p_WT, variant="gravity")
    np.testing.assert_allclose(frame.R_WO[:, 2], [0, 0, 1], atol=1e-12)
    p_OT = transform_points(invert_pose(frame.pose(X_WA)), p_WT)
    assert p_OT[0] == pytest.approx(np.linalg.norm((p_WT - p_WA)[:2]), abs=1e-9)
    assert p_OT[1] == pytest.approx(0.0, abs=1e-9)
    assert p_OT[2] == pytest.approx(p_WT[2] - p_WA[2], abs=1e-9)


def test_gravity_variant_tool_straight_above_keeps_the_object_yaw():
    X_WA = make_pose(Rotation.from_euler("z", 0.7).as_matrix(), [0.5, 0, 0])
    frame = OrientedAffordanceFrame.anchor(X_WA, [0.5, 0, 0.3], variant="gravity")
    np.testing.assert_allclose(frame.R_WO, Rotation.from_euler("z", 0.7).as_matrix(), atol=1e-12)


def test_rotation_stays_anchored_while_origin_follows_the_object():
    X_WA0 = make_pose(Rotation.from_euler("z", 0.3).as_matrix(), [0.5, 0.1, 0.0])
    frame = OrientedAffordanceFrame.anchor(X_WA0, [0.2, -0.3, 0.4])
    X_WA1 = make_pose(Rotation.from_euler("xyz", [0.2, -0.4, 1.5]).as_matrix(), [0.1, 0.6, 0.2])
    X_WO1 = frame.pose(X_WA1)
    np.testing.assert_array_equal(X_WO1[:3, :3], frame.pose(X_WA0)[:3, :3])
    np.testing.assert_array_equal(X_WO1[:3, 3], X_WA1[:3, 3])
    with pytest.raises(ValueError):
        frame.R_WO[0, 0] = 2.0  # the anchored rotation is read-only


def test_anchor_rejects_bad_input():
    X_WA = make_pose(np.eye(3), [0.5, 0, 0])
    with pytest.raises(ValueError, match="coincides with the affordance origin"):
        OrientedAffordanceFrame.anchor(X_WA, [0.5, 0, 0])
    with pytest.raises(ValueError, match="p_WT contains NaN"):
        OrientedAffordanceFrame.anchor(X_WA, [np.nan, 0, 0])
    with pytest.raises(ValueError, match="X_WA contains NaN"):
        OrientedAffordanceFrame.anchor(np.full((4, 4), np.nan), [0, 0, 0])
    with pytest.raises(ValueError, match="not orthonormal"):
        OrientedAffordanceFrame.anchor(make_pose(2 * np.eye(3), [0, 0, 0]), [1, 0, 0])
    with pytest.raises(ValueError, match="unknown oriented-frame variant"):
        OrientedAffordanceFrame.anchor(X_WA, [0, 0, 0], variant="sideways")
