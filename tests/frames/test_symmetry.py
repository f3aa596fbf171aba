import numpy as np
import pytest

from afford.frames import (
    bearing,
    make_pose,
    mean_bearing,
    rotation_z,
    turned_about_axis,
    wrap_angle,
)


def test_the_bearing_is_the_affordance_x_axis_seen_from_the_tool_direction():
    X_WA = make_pose(rotation_z(np.radians(30.0)), [0.5, 0.2, 0.1])
    assert np.degrees(bearing(X_WA, [0.9, 0.2, 0.4])) == pytest.approx(30.0)  # tool along +x
    assert np.degrees(bearing(X_WA, [0.5, 0.6, 0.1])) == pytest.approx(-60.0)  # tool along +y
    assert np.degrees(bearing(X_WA, [0.1, 0.2, 0.1])) == pytest.approx(-150.0)  # wrapped


def test_turning_about_the_axis_moves_the_bearing_and_nothing_else():
    X_WA = make_pose(rotation_z(0.4), [0.5, 0.2, 0.1])
    turned = turned_about_axis(X_WA, 0.25)
    assert bearing(turned, [0.9, 0.0, 0.3]) - bearing(X_WA, [0.9, 0.0, 0.3]) == pytest.approx(0.25)
    assert np.array_equal(turned[:3, 3], X_WA[:3, 3]) and turned[:3, 2] == pytest.approx(X_WA[:3, 2])
    assert turned_about_axis(X_WA, 0.0) == pytest.approx(X_WA)


def test_the_mean_bearing_is_circular_and_refuses_what_has_none():
    assert abs(mean_bearing(np.radians([170.0, -170.0]))) == pytest.approx(np.pi)  # not 0
    assert np.degrees(mean_bearing(np.radians([103.0, 110.0]))) == pytest.approx(106.5)
    with pytest.raises(ValueError, match="cancel out"):
        mean_bearing([0.0, np.pi])
    with pytest.raises(ValueError, match="finite"):
        mean_bearing([0.1, float("nan")])
    assert wrap_angle(3 * np.pi / 2) == pytest.approx(-np.pi / 2) and wrap_angle(-np.pi) == pytest.approx(np.pi)


def test_a_tool_straight_above_gives_no_bearing():
    X_WA = make_pose(np.eye(3), [0.5, 0.2, 0.1])
    with pytest.raises(ValueError, match="the tool has no horizontal direction"):
        bearing(X_WA, [0.5, 0.2, 0.4])
    lying = make_pose(np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]), [0.5, 0.2, 0.1])
    with pytest.raises(ValueError, match="x axis has no horizontal direction"):
        bearing(lying, [0.9, 0.2, 0.1])
