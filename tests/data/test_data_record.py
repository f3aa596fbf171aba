"""Recording scripted demonstrations (against a stand-in world with the sim's API)."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from _data_fakeworld import SUBTASKS, FakeWorld, make_demonstrator  # noqa: E402

from afford.data import Dataset, load_training_windows  # noqa: E402
from afford.data.record import record_demonstrations  # noqa: E402


def test_failed_attempts_are_retried_with_new_seeds(tmp_path):
    res = record_demonstrations(tmp_path, FakeWorld(fail_seeds={0, 2}), make_demonstrator, SUBTASKS,
                                ["T1"], 3, fps=10.0, seed=0, layout="ind", progress=False)
    assert res.recorded == [1, 3, 4]
    assert res.failed == [(0, "T1: dropped"), (2, "T1: dropped")]
    ds = Dataset(tmp_path)
    assert [e.seed for e in ds] == [1, 3, 4] and all(e.success for e in ds)
    ep = ds.episode(0)
    assert ep.layout == "ind" and ep.tasks == ["T1"] and ep.subtasks == {"T1": {"affordance": "mug_handle", "tool": "ee"}}
    assert ep.q.shape == (ep.length, 7) and ep.fps == 10.0
    np.testing.assert_allclose(np.diff(ep.timestamp), 0.1)
    # Finished: asking again records nothing.
    again = record_demonstrations(tmp_path, FakeWorld(fail_seeds={0, 2}), make_demonstrator, SUBTASKS,
                                  ["T1"], 3, fps=10.0, seed=0, layout="ind", progress=False)
    assert again.recorded == [] and again.existing == 3
    from afford.data.summary import dataset_summary, format_summary

    summary = dataset_summary(tmp_path)
    assert summary["collect"] == {"attempts": 5, "failed": 2,
                                  "failures": ["seed 0: T1: dropped", "seed 2: T1: dropped"]}
    assert "5 attempts, 2 failed and retried (seed 0: T1: dropped; seed 2: T1: dropped)" in format_summary(summary)


def test_composite_recording_splits_by_label(tmp_path):
    record_demonstrations(tmp_path, FakeWorld(), make_demonstrator, SUBTASKS, ["T1", "T2"], 2,
                          fps=10.0, seed=5, layout="ind", progress=False)
    ep = Dataset(tmp_path).episode(0)
    segs = ep.segments()
    assert [s[0] for s in segs] == ["T1", "T2"] and segs[0][2] == segs[1][1]
    w1 = load_training_windows(tmp_path, task="T1")
    w2 = load_training_windows(tmp_path, task="T2")
    assert (w1.affordance, w1.tool, w2.affordance, w2.tool) == ("mug_handle", "ee", "cup_rim", "spout")
    # Each segment is its own demonstration: progress restarts at 0 for T2.
    assert w2.actions[0, 1, 10] == 0.0


def test_resume_refuses_a_different_recording(tmp_path):
    record_demonstrations(tmp_path, FakeWorld(), make_demonstrator, SUBTASKS, ["T1"], 1,
                          fps=10.0, seed=0, layout="ind", progress=False)
    with pytest.raises(ValueError, match="holds a recording of"):
        record_demonstrations(tmp_path, FakeWorld(), make_demonstrator, SUBTASKS, ["T2"], 1,
                              fps=10.0, seed=0, layout="ind", progress=False)
    with pytest.raises(ValueError, match=r"unknown sub-task\(s\) \['T9'\]"):
        record_demonstrations(tmp_path, FakeWorld(), make_demonstrator, SUBTASKS, ["T9"], 1,
                              fps=10.0, progress=False)


def test_a_spread_recording_tells_the_world_which_demonstration_each_is(tmp_path):
    """With ``spread`` the attempt for the k-th successful demonstration is reset with
    ``demo=k``; a failed attempt's retry keeps its k, and resuming must ask the same."""
    world = FakeWorld(fail_seeds={1})
    record_demonstrations(tmp_path, world, make_demonstrator, SUBTASKS, ["T1"], 2, fps=10.0,
                          seed=0, layout="ind", progress=False, spread=True)
    assert world.demos_asked == [(0, 0), (1, 1), (2, 1)]
    with pytest.raises(ValueError, match="holds a recording of"):
        record_demonstrations(tmp_path, FakeWorld(), make_demonstrator, SUBTASKS, ["T1"], 3,
                              fps=10.0, seed=0, layout="ind", progress=False)  # not spread
    plain = FakeWorld()
    record_demonstrations(tmp_path / "plain", plain, make_demonstrator, SUBTASKS, ["T1"], 1,
                          fps=10.0, progress=False)
    assert plain.demos_asked == [(0, None)]


def test_gives_up_after_max_attempts(tmp_path):
    with pytest.raises(ValueError, match="only 0/2 successful demos after 3 attempts"):
        record_demonstrations(tmp_path, FakeWorld(fail_seeds=set(range(10))), make_demonstrator,
                              SUBTASKS, ["T1"], 2, fps=10.0, max_attempts=3, progress=False)


def test_episode_missing_from_the_log_is_reconciled(tmp_path):
    import json

    kw = dict(fps=10.0, seed=0, layout="ind", progress=False)
    record_demonstrations(tmp_path, FakeWorld(fail_seeds={1}), make_demonstrator, SUBTASKS, ["T1"], 2, **kw)
    log_path = tmp_path / "meta/collect.json"
    log = json.loads(log_path.read_text())
    assert [a["seed"] for a in log["attempts"]] == [0, 1, 2]
    log["attempts"].pop()  # killed after seed 2 landed, before its log entry
    log_path.write_text(json.dumps(log))
    res = record_demonstrations(tmp_path, FakeWorld(fail_seeds={1}), make_demonstrator, SUBTASKS,
                                ["T1"], 3, **kw)
    assert res.recorded == [3]
    assert [e.seed for e in Dataset(tmp_path)] == [0, 2, 3]
    assert [a["seed"] for a in json.loads(log_path.read_text())["attempts"]] == [0, 1, 2, 3]


def test_every_kth_demonstration_is_a_redo_that_labels_its_own_progress(tmp_path):
    from _data_fakeworld import Demo

    class Redo(Demo):  # stands in for sim.RedoDemonstrator: knows where its progress dropped
        def progress_knots(self, T):
            return [[0, 0.0], [T // 2, 0.6], [T // 2 + 1, 0.1], [T - 1, 1.0]]

    made = []

    def make_redo(name, rng):
        made.append(name)
        return Redo(name, rng)

    record_demonstrations(tmp_path, FakeWorld(), make_demonstrator, SUBTASKS, ["T1"], 4, fps=10.0,
                          progress=False, redo_every=2, make_redo_demonstrator=make_redo)
    ds = Dataset(tmp_path)
    assert made == ["T1", "T1"]  # the 2nd and 4th demonstrations
    assert ["progress_knots" in ds.episode(i).extra for i in range(4)] == [False, True, False, True]
    ep = ds.episode(1)
    assert ep.extra["progress_knots"]["T1"][-1] == [ep.length - 1, 1.0]
    assert ep.progress("T1", np.arange(ep.length))[ep.length // 2 + 1] == pytest.approx(0.1)
    with pytest.raises(ValueError, match="asked for .*'redo_every': None"):  # a resume asks the same
        record_demonstrations(tmp_path, FakeWorld(), make_demonstrator, SUBTASKS, ["T1"], 5, fps=10.0,
                              progress=False)
    with pytest.raises(ValueError, match="redo_every needs make_redo_demonstrator"):
        record_demonstrations(tmp_path / "x", FakeWorld(), make_demonstrator, SUBTASKS, ["T1"], 2, fps=10.0,
                              progress=False, redo_every=2)
