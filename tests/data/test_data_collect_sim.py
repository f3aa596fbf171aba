"""`afford collect` against the real simulated world: a short recording, then a resume."""

import json

from afford.cli.main import main
from afford.data import Dataset, load_training_windows
from afford.data.check import check_dataset


def test_collect_records_checks_and_resumes(tmp_path, capsys):
    out = tmp_path / "t1"
    assert main(["collect", "--task", "T1", "--demos", "1", "--layout", "ind", "--out", str(out),
                 "--seed", "0"]) == 0
    assert "recorded 1 demonstrations (seeds [0])" in capsys.readouterr().out
    assert main(["collect", "--task", "T1", "--demos", "2", "--layout", "ind", "--out", str(out),
                 "--seed", "0"]) == 0
    text = capsys.readouterr().out
    assert "1 demonstrations were already there" in text
    ds = Dataset(out)
    assert len(ds) == 2 and ds.fps == 10.0
    log = json.loads((out / "meta/collect.json").read_text())
    stored = [e.seed for e in ds]
    assert stored == [a["seed"] for a in log["attempts"] if a["success"]]
    assert stored[0] == 0 and len(set(stored)) == 2
    ep = ds.episode(0)
    assert ep.subtasks == {"T1": {"affordance": "cup_handle", "tool": "ee"}} and ep.q.shape[1] == 7
    assert check_dataset(out) == []
    w = load_training_windows(out, "oriented", task="T1")
    assert w.obs.shape[1:] == (2, 16) and (w.affordance, w.tool) == ("cup_handle", "ee")
    assert main(["collect", "--task", "T9", "--demos", "1", "--out", str(tmp_path / "x")]) == 2
    assert "unknown --task 'T9'" in capsys.readouterr().err


def test_collect_composite_task_splits_by_subtask(tmp_path, capsys):
    out = tmp_path / "t12"
    assert main(["collect", "--task", "T1,T2", "--demos", "1", "--layout", "ind", "--out", str(out)]) == 0
    ep = Dataset(out).episode(0)
    assert [s[0] for s in ep.segments()] == ["T1", "T2"] and ep.success
    assert ep.subtasks["T2"] == {"affordance": "saucer_center", "tool": "ee"}
    w1 = load_training_windows(out, task="T1")
    w2 = load_training_windows(out, task="T2")
    assert (w1.affordance, w2.affordance) == ("cup_handle", "saucer_center")
    assert len(w1) + len(w2) == ep.length - 2 * 7
