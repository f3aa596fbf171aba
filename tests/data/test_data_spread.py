"""The demonstrations' spread that `afford dataset info` reports before training."""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _data_fakeworld import SUBTASKS, FakeWorld, make_demonstrator  # noqa: E402

from afford.data.record import record_demonstrations  # noqa: E402
from afford.data.summary import _nn_median, dataset_summary, format_summary  # noqa: E402
from afford.frames import rotation_z  # noqa: E402


def test_nearest_neighbour_median_on_known_poses():
    P = np.array([[0, 0, 0], [0.01, 0, 0], [0.5, 0, 0]], float)
    R = np.stack([np.eye(3), rotation_z(np.radians(10)), rotation_z(np.radians(180))])
    dp, dr = _nn_median(P, R)
    # nearest neighbours: 1 cm, 1 cm, 49 cm -> median 1 cm; 10, 10, 170 degrees -> median 10
    assert np.isclose(dp, 0.01) and np.isclose(dr, 10.0)
    # a single demonstration has no neighbour
    assert all(np.isnan(_nn_median(P[:1], R[:1])))


def test_an_arbitrary_choice_per_demonstration_shows_in_the_spread():
    rng = np.random.default_rng(0)
    P = rng.normal(0, 0.002, (10, 3))
    consistent = np.stack([rotation_z(a) for a in rng.normal(0, 0.02, 10)])
    arbitrary = np.stack([rotation_z(a) for a in rng.uniform(-np.pi, np.pi, 10)])  # e.g. a random stir start
    assert _nn_median(P, consistent)[1] < 3.0
    assert _nn_median(P, arbitrary)[1] > 10.0


def test_dataset_info_reports_the_spread_per_subtask(tmp_path):
    record_demonstrations(tmp_path, FakeWorld(), make_demonstrator, SUBTASKS, ["T1", "T2"], 3,
                          fps=10.0, seed=0, layout="ind", progress=False)
    s = dataset_summary(tmp_path)
    assert s["spread"]["representation"] == "oriented"
    assert set(s["spread"]["subtasks"]) == {"T1", "T2"}
    for t in s["spread"]["subtasks"].values():
        assert all(np.isfinite(v) and v >= 0 for v in t.values())
    assert "demonstration spread in the oriented frame" in format_summary(s)
