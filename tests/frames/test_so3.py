import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from afford.frames import so3


@pytest.mark.parametrize("angle", [0.0, 1e-8, 1e-3, 0.7, 2.5, np.pi - 1e-6, np.pi])
def test_exp_and_log_agree_with_scipy_and_invert_each_other(angle):
    rng = np.random.default_rng(int(angle * 1000))
    axis = rng.normal(size=3)
    r = axis / np.linalg.norm(axis) * angle
    R = so3.exp(r)
    np.testing.assert_allclose(R, Rotation.from_rotvec(r).as_matrix(), atol=1e-12)
    back = so3.log(R)
    # at a half turn +r and -r are the same rotation
    np.testing.assert_allclose(so3.exp(back), R, atol=1e-9)
    if angle < np.pi - 1e-4:
        np.testing.assert_allclose(back, r, atol=1e-9)


@pytest.mark.parametrize("short_of_half_turn", [0.0, 1e-9, 1e-6, 5e-5, 2e-4])
def test_log_is_exact_at_and_near_a_half_turn_for_any_axis(short_of_half_turn):
    # there the antisymmetric part is rounding noise: the axis's signs must not come from it
    rng = np.random.default_rng(7)
    for axis in rng.normal(size=(500, 3)):
        axis /= np.linalg.norm(axis)
        R = so3.exp(axis * (np.pi - short_of_half_turn))
        back = so3.log(R)
        np.testing.assert_allclose(so3.exp(back), R, atol=1e-11)
        assert np.linalg.norm(back) == pytest.approx(np.pi - short_of_half_turn, abs=1e-11)
        if short_of_half_turn >= 1e-6:  # not yet a half turn: the sign is the rotation's
            np.testing.assert_allclose(back, axis * (np.pi - short_of_half_turn), atol=1e-9)


def test_rotation_error_is_the_world_frame_vector_between_two_rotations():
    R0 = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix()
    R1 = Rotation.from_rotvec([-0.4, 0.1, 1.2]).as_matrix()
    r = so3.rotation_error(R1, R0)
    np.testing.assert_allclose(so3.exp(r) @ R0, R1, atol=1e-12)


def test_interpolation_runs_along_the_geodesic():
    R0 = Rotation.from_rotvec([0.1, 0.2, 0.3]).as_matrix()
    R1 = Rotation.from_rotvec([0.9, -0.4, 1.1]).as_matrix()
    np.testing.assert_allclose(so3.interpolate(R0, R1, 0.0), R0, atol=1e-12)
    np.testing.assert_allclose(so3.interpolate(R0, R1, 1.0), R1, atol=1e-12)
    half = so3.interpolate(R0, R1, 0.5)
    total = np.linalg.norm(so3.rotation_error(R1, R0))
    assert np.linalg.norm(so3.rotation_error(half, R0)) == pytest.approx(total / 2)
    assert np.linalg.norm(so3.rotation_error(R1, half)) == pytest.approx(total / 2)
    np.testing.assert_allclose(so3.rotation_about([0, 0, 2.0], np.pi / 2) @ [1, 0, 0], [0, 1, 0], atol=1e-12)
