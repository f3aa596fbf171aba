"""Pose helpers of afford.frames.se3 that the SO(3)/6D tests do not cover."""

import numpy as np
import pytest

from afford.frames import average_poses, make_pose, rotation_angle, rotation_z


def test_average_poses_is_the_mean_position_and_the_middle_rotation():
    poses = [make_pose(rotation_z(a), [x, 0.0, 0.1]) for a, x in ((0.1, 0.0), (0.3, 0.2))]
    mean = average_poses(poses)
    np.testing.assert_allclose(mean[:3, 3], [0.1, 0.0, 0.1], atol=1e-12)
    assert rotation_angle(mean[:3, :3], rotation_z(0.2)) == pytest.approx(0.0, abs=1e-7)  # arccos near 0
    weighted = average_poses(poses, [3.0, 1.0])
    np.testing.assert_allclose(weighted[:3, 3], [0.05, 0.0, 0.1], atol=1e-12)
    with pytest.raises(ValueError, match="needs >= 1 pose"):
        average_poses([])
    with pytest.raises(ValueError, match="positive weights"):
        average_poses(poses, [0.0, 0.0])
