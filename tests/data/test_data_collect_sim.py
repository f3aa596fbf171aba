"""`afford collect` against the real simulated world: a short recording, then a resume."""

import json

import numpy as np
import pytest

from afford.cli.main import main
from afford.data import Dataset, load_training_windows
from afford.data.check import check_dataset
from afford.frames import make_representation
from afford.sim import SUBTASKS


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
    assert ep.subtasks == {"T1": {"affordance": "cup_handle", "tool": "ee",
                                  "instruction": SUBTASKS["T1"].instruction}} and ep.q.shape[1] == 7
    assert check_dataset(out) == []
    w = load_training_windows(out, "oriented", task="T1")
    assert w.obs.shape[1:] == (2, make_representation("oriented").state_dim) and (w.affordance, w.tool) == ("cup_handle", "ee")
    assert main(["collect", "--task", "T9", "--demos", "1", "--out", str(tmp_path / "x")]) == 2
    assert "unknown --task 'T9'" in capsys.readouterr().err
    # no slips unless asked; a resume asks for the same slips
    assert log["slip"] is None
    assert main(["collect", "--task", "T1", "--demos", "3", "--slip", "5", "--out", str(out)]) == 2
    assert "'slip': 5.0" in capsys.readouterr().err
    assert main(["collect", "--task", "T2", "--slip", "5", "--out", str(tmp_path / "t2")]) == 2
    assert "--slip: T2 has no slip demonstration; these have: ['T1']" in capsys.readouterr().err


def test_collect_slip_records_the_cup_slipping_as_the_pinch_closes(tmp_path):
    out = tmp_path / "slips"
    assert main(["collect", "--task", "T1", "--demos", "1", "--slip", "30", "--out", str(out), "--seed", "0"]) == 0
    assert json.loads((out / "meta/collect.json").read_text())["slip"] == 30.0
    plain = tmp_path / "plain"
    assert main(["collect", "--task", "T1", "--demos", "1", "--out", str(plain), "--seed", "0"]) == 0
    a, b = Dataset(out).episode(0), Dataset(plain).episode(0)
    yaw = lambda X: np.arctan2(X[..., 1, 0], X[..., 0, 0])  # noqa: E731
    n = min(a.length, b.length)
    off = np.abs(yaw(a.affordances["cup_handle"][:n]) - yaw(b.affordances["cup_handle"][:n]))
    k = int(np.argmax(off > 1e-9))  # the first step the two differ in
    # the same seed's plan: the hand is where the plain one's is until the handle jumps
    assert k > 10 and off[k] > np.radians(1) and np.array_equal(a.X_WE[:k], b.X_WE[:k])


def test_collect_composite_task_splits_by_subtask(tmp_path, capsys):
    out = tmp_path / "t12"
    assert main(["collect", "--task", "T1,T2", "--demos", "1", "--layout", "ind", "--out", str(out)]) == 0
    ep = Dataset(out).episode(0)
    assert [s[0] for s in ep.segments()] == ["T1", "T2"] and ep.success
    assert ep.subtasks["T2"] == {"affordance": "saucer_center", "tool": "ee",
                                 "instruction": SUBTASKS["T2"].instruction}
    w1 = load_training_windows(out, task="T1", noise_copies=0)
    w2 = load_training_windows(out, task="T2", noise_copies=0)
    assert (w1.affordance, w2.affordance) == ("cup_handle", "saucer_center")
    assert len(w1) + len(w2) == ep.length - 2 * 7


@pytest.mark.slow
def test_killed_collect_resumes_with_the_same_seeds(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    out = tmp_path / "killed"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2] / "src"))
    cmd = [sys.executable, "-m", "afford", "collect", "--task", "T1", "--demos", "2",
           "--layout", "ind", "--out", str(out), "--seed", "4"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    info = out / "meta/info.json"
    try:
        deadline = time.time() + 120
        while not (info.exists() and json.loads(info.read_text())["total_episodes"] >= 1):
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.time() < deadline, "no episode recorded in time"
            time.sleep(0.02)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    n = len(Dataset(out))
    assert n == 1
    assert subprocess.run(cmd, env=env, capture_output=True).returncode == 0
    seeds = [e.seed for e in Dataset(out)]
    log = json.loads((out / "meta/collect.json").read_text())
    tried = [a["seed"] for a in log["attempts"]]
    assert tried == sorted(set(tried)) and tried[0] == 4  # no seed tried twice after the kill
    assert seeds == [a["seed"] for a in log["attempts"] if a["success"]] and len(seeds) == 2
    assert check_dataset(out) == []


def test_collect_redo_every_records_a_redo_whose_progress_drops_at_the_undo(tmp_path, capsys):
    out = tmp_path / "t1"
    assert main(["collect", "--task", "T1", "--demos", "2", "--redo-every", "2", "--out", str(out),
                 "--seed", "102"]) == 0
    plain, redo = Dataset(out).episode(0), Dataset(out).episode(1)
    assert plain.success and redo.success and "progress_knots" not in plain.extra
    (x0, _), (x1, p1), (x2, p2), (x3, p3), (x4, p4) = redo.extra["progress_knots"]["T1"]
    assert x0 == 0 and x4 == redo.length - 1 and p4 == 1.0
    assert x2 == x1 + 1 and p2 < p1 - 0.3 and abs(p3 - p1) < 0.05  # it drops, and climbs back
    assert redo.length > 1.4 * plain.length  # the turn was done twice
    # the cup stands at the yaw it began with when the redo starts
    yaw = lambda X: np.arctan2(X[1, 0], X[0, 0])  # noqa: E731
    cup = redo.affordances["cup_handle"]
    assert abs(yaw(cup[x2]) - yaw(cup[0])) < np.radians(3) < abs(yaw(cup[x1]) - yaw(cup[0]))
    assert json.loads((out / "meta/collect.json").read_text())["redo_every"] == 2
    assert main(["collect", "--task", "T1", "--demos", "3", "--out", str(out), "--seed", "102"]) == 2
    assert "'redo_every': 2" in capsys.readouterr().err  # a resume asks for the same redos
    assert main(["collect", "--task", "T2", "--redo-every", "2", "--out", str(tmp_path / "t2")]) == 2
    assert "T2 has no redo demonstration; these have: ['T1']" in capsys.readouterr().err
