"""``afford bench start-states``: start states measured in each frame's own code."""

import numpy as np
import pytest

from afford.bench.start_states import in_frame, nearest_distances, start_poses
from afford.cli.main import main
from afford.frames import make_representation


def test_a_start_is_at_distance_zero_from_itself_and_frames_fix_what_they_anchor():
    poses = start_poses("T1", "sector", [100_000, 100_001])
    for r in ("oriented", "affordance", "end_effector", "global"):
        starts = [in_frame(make_representation(r), p) for p in poses]
        np.testing.assert_allclose(nearest_distances(starts, starts), 0.0, atol=1e-4)
    ee = np.array([in_frame(make_representation("end_effector"), p)[2] for p in poses])
    np.testing.assert_allclose(ee, 0.0, atol=1e-9)  # the end-effector frame is the tool's own
    handle = np.array([in_frame(make_representation("oriented"), p)[3] for p in poses])
    np.testing.assert_allclose(handle, 0.0, atol=1e-9)  # the oriented frame's origin is the handle


def test_sector_moves_the_cup_in_the_world_but_not_in_the_affordance_frames(tmp_path):
    """The turned scene puts the cup 10+ cm from every demonstrated place in the world frame,
    while its pose in the object-anchored frames does not change at all."""
    assert main(["bench", "start-states", "--reprs", "global,affordance", "--layouts", "sector",
                 "--demos", "3", "--episodes", "3", "--out", str(tmp_path)]) == 0
    rows = [r.split(",") for r in (tmp_path / "start_states.csv").read_text().splitlines()[1:]]
    median = {r[0]: [float(c.split(" ")[0]) for c in r[2:]] for r in rows}  # frame -> 4 medians
    assert median["Global"][3] > 10.0
    assert median["Non-oriented affordance"][1] == 0.0 and median["Non-oriented affordance"][3] == 0.0
    assert "| Global | sector |" in (tmp_path / "start_states.md").read_text()


def test_start_states_rejects_bad_arguments(tmp_path, capsys):
    assert main(["bench", "start-states", "--task", "T9", "--out", str(tmp_path)]) == 2
    assert "unknown sub-task 'T9'" in capsys.readouterr().err
    assert main(["bench", "start-states", "--episodes", "0", "--out", str(tmp_path)]) == 2
    assert "--episodes must be >= 1" in capsys.readouterr().err


def test_bearings_and_angle_spans():
    from afford.bench.start_states import angle_span, bearings
    from afford.frames import make_pose, rotation_z

    X_WA = make_pose(rotation_z(np.radians(100)), [0.5, 0.0, 0.1])
    X_WT = make_pose(np.eye(3), [0.5, 0.3, 0.4])  # straight along +y from the handle: bearing 90
    (b,) = bearings([{"X_WA": X_WA, "X_WT": X_WT, "X_WE": X_WT}])
    np.testing.assert_allclose(b, [90.0, 10.0], atol=1e-9)
    assert angle_span([170.0, -170.0, 175.0]) == pytest.approx((170.0, 190.0))  # one span across 180
    assert angle_span([-20.0, 10.0]) == pytest.approx((-20.0, 10.0))
