import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from afford.frames import (
    check_pose,
    check_rotation,
    make_pose,
    matrix_from_rot6d,
    rot6d_from_matrix,
)

quats = arrays(np.float64, 4, elements=st.floats(-1, 1)).filter(lambda q: np.linalg.norm(q) > 1e-3)


@given(quats)
def test_rot6d_round_trip(q):
    R = Rotation.from_quat(q).as_matrix()
    v = rot6d_from_matrix(R)
    assert v.shape == (6,)
    np.testing.assert_allclose(v[:3], R[:, 0])
    np.testing.assert_allclose(v[3:], R[:, 1])
    np.testing.assert_allclose(matrix_from_rot6d(v), R, atol=1e-12)


def test_rot6d_batched_numpy_and_torch_agree():
    R = Rotation.random(12, random_state=1).as_matrix().reshape(3, 4, 3, 3)
    v = rot6d_from_matrix(R)
    assert v.shape == (3, 4, 6)
    vt = rot6d_from_matrix(torch.from_numpy(R))
    np.testing.assert_allclose(vt.numpy(), v)
    np.testing.assert_allclose(matrix_from_rot6d(vt).numpy(), R, atol=1e-12)


def test_gram_schmidt_projects_noisy_6d_onto_rotations():
    rng = np.random.default_rng(0)
    v = rot6d_from_matrix(Rotation.random(50, random_state=2).as_matrix()) + 0.1 * rng.normal(size=(50, 6))
    R = matrix_from_rot6d(v)
    np.testing.assert_allclose(np.swapaxes(R, -1, -2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    a1, a2 = v[:, :3], v[:, 3:]
    # Gram-Schmidt: the first column is the first 3-vector normalised, the second lies in the
    # plane of both on a1's side, and the third completes a right-handed frame
    np.testing.assert_allclose(R[:, :, 0], a1 / np.linalg.norm(a1, axis=1, keepdims=True), atol=1e-12)
    np.testing.assert_allclose(np.einsum("ni,ni->n", R[:, :, 1], np.cross(a1, a2)), 0.0, atol=1e-12)
    assert np.all(np.einsum("ni,ni->n", R[:, :, 1], a2) > 0)
    np.testing.assert_allclose(R[:, :, 2], np.cross(R[:, :, 0], R[:, :, 1]), atol=1e-12)
    check_rotation(R)  # the library's own check agrees


def test_torch_decoding_is_differentiable():
    v = torch.randn(5, 6, dtype=torch.float64, requires_grad=True)
    R = matrix_from_rot6d(v)
    target = torch.from_numpy(Rotation.random(5, random_state=3).as_matrix())
    loss = ((R - target) ** 2).sum()
    loss.backward()
    assert v.grad is not None and torch.isfinite(v.grad).all() and v.grad.abs().sum() > 0


@pytest.mark.parametrize(
    "bad, match",
    [(np.zeros(5), "shape"), (np.full(6, np.nan), "NaN"), (np.array([1.0, 0, 0, 2.0, 0, 0]), "degenerate")],
)
def test_bad_6d_input_raises(bad, match):
    with pytest.raises(ValueError, match=match):
        matrix_from_rot6d(bad)


def test_check_pose_rejects_malformed_input():
    good = make_pose(np.eye(3), [1, 2, 3])
    check_pose(good)
    nan = good.copy()
    nan[0, 3] = np.nan
    with pytest.raises(ValueError, match="X_WA contains NaN"):
        check_pose(nan, "X_WA")
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 4, 4\)"):
        check_pose(np.eye(3), "X_WA")
    skewed = good.copy()
    skewed[:3, :3] *= 1.1
    with pytest.raises(ValueError, match="not orthonormal"):
        check_pose(skewed, "X_WA")
    mirror = make_pose(np.diag([1.0, 1.0, -1.0]), [0, 0, 0])
    with pytest.raises(ValueError, match="reflection"):
        check_pose(mirror, "X_WA")
    row = good.copy()
    row[3, 0] = 1.0
    with pytest.raises(ValueError, match="bottom row"):
        check_pose(row, "X_WA")
