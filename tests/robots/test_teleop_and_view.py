"""Teleoperated recording in the simulator, the keyboard device, and the rerun viewer."""

from __future__ import annotations

import io
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from afford.cli.main import main
from afford.teleop.devices import KeyboardTeleop, ScriptedTeleop, TeleopCommand


def test_keyboard_keys_become_increments_and_events_in_order():
    kb = KeyboardTeleop(io.StringIO("wwwwdn \nq"), step=0.01, turn=0.05, keys_per_tick=3)
    first = kb.poll()
    assert np.allclose(first.dp, [0.03, 0.0, 0.0]) and not first.next_subtask  # 3 keys a tick
    second = kb.poll()
    assert np.allclose(second.dp, [0.01, -0.01, 0.0]) and second.next_subtask  # event ends the tick
    third = kb.poll()
    assert third.toggle_gripper and not third.finish
    assert kb.poll().finish
    assert kb.poll().quit
    assert kb.poll().quit  # the input has ended: nothing more will come


def _demonstrator_device(holder):
    """A scripted input device that steers toward the simulator's scripted demonstrator,
    the way a person would move a SpaceMouse toward where they want the hand."""

    def script(state, target):
        demo, obs = holder["demo"], holder["robot"].obs
        X, g = (None, None) if demo.done else demo.act(obs)
        if X is None:
            return TeleopCommand(next_subtask=True)
        rot = Rotation.from_matrix(X[:3, :3] @ target[:3, :3].T).as_rotvec()
        cmd = TeleopCommand(dp=X[:3, 3] - target[:3, 3], dr=rot)
        closed = g > 0.5
        cmd.toggle_gripper = closed != holder.get("closed", False)
        holder["closed"] = closed
        return cmd

    return ScriptedTeleop(script)


@pytest.fixture(scope="module")
def teleop_dataset(tmp_path_factory):
    from afford.robots import SimRobot
    from afford.sim import CONTROL_DT, SUBTASKS, TeaWorld, make_demonstrator
    from afford.teleop.recorder import record_teleop_episodes

    env = TeaWorld(layout="ind")
    holder = {}

    def make_episode_robot(i):
        robot = SimRobot(env, env.reset(seed=i, tasks=("T1",)))
        holder.update(robot=robot, demo=make_demonstrator("T1", np.random.default_rng(i)), closed=False)
        return robot, i

    def judge_for(robot):
        return lambda name: (bool(robot.env.subtask_success(name)), str(robot.env.outcome(name)))

    out = tmp_path_factory.mktemp("teleop") / "t1"
    specs = {"T1": {"affordance": SUBTASKS["T1"].affordance, "tool": SUBTASKS["T1"].tool}}
    res = record_teleop_episodes(out, make_episode_robot, _demonstrator_device(holder), specs, ["T1"], 1,
                                 fps=1.0 / CONTROL_DT, layout="ind", judge_for=judge_for,
                                 print_fn=lambda m: None)
    return out, res


def test_a_scripted_device_records_a_checked_simulator_episode(teleop_dataset, capsys):
    from afford.data.storage import Dataset

    out, res = teleop_dataset
    assert res.saved == [0] and not res.quit
    assert main(["dataset", "check", str(out)]) == 0
    ep = Dataset(out).episode(0)
    assert ep.success and ep.tasks == ["T1"] and ep.extra["teleop"] is True
    assert ep.length > 20 and ep.gripper_cmd[-1] == 1.0  # the grasp was commanded and held
    # targets stay within reach of the measured hand, as the recorder promises
    assert np.max(np.linalg.norm(ep.X_WE_target[:, :3, 3] - ep.X_WE[:, :3, 3], axis=1)) <= 0.05 + 1e-9


def test_record_cli_with_typed_keys_marks_sub_tasks(tmp_path, monkeypatch, capsys):
    import os

    r, w = os.pipe()
    os.write(w, b"rrrr" + b"n" + b"ffff" + b"\n")  # up in T1, mark T2, down in T2, finish
    os.close(w)
    monkeypatch.setattr("sys.stdin", os.fdopen(r))
    out = tmp_path / "kb"
    started = time.monotonic()
    rc = main(["record", "--robot", "sim", "--teleop", "keyboard", "--task", "T1,T2", "--out", str(out),
               "--keep-failed", "--step", "0.01"])
    took = time.monotonic() - started
    err = capsys.readouterr().err
    assert rc == 0, err
    from afford.data.storage import Dataset

    ep = Dataset(out).episode(0)
    # The simulator runs in real time while a person drives it: no faster than its 10 Hz ticks.
    assert took >= 0.99 * (ep.length - 1) * 0.1, (took, ep.length)
    assert "episode 0 saved" in err and "T1: T1:" not in err, err
    assert ep.tasks == ["T1", "T2"] and [s[0] for s in ep.segments()] == ["T1", "T2"]
    dz = ep.X_WE_target[:, 2, 3] - ep.X_WE[0, 2, 3]
    assert dz.max() > 0.015  # the four up keys raised the target
    assert not ep.success  # nothing was grasped: kept only because of --keep-failed
    assert main(["dataset", "check", str(out)]) == 0


def test_view_writes_an_rrd_that_rerun_reads_back(teleop_dataset, tmp_path, capsys):
    pytest.importorskip("rerun", reason="the viz extra is not installed (pip install 'afford[viz]')")
    from rerun.chunk import RrdReader

    out, _ = teleop_dataset
    rrd = tmp_path / "t1.rrd"
    assert main(["view", str(out), "--save", str(rrd)]) == 0
    store = RrdReader(rrd).stream().collect()
    paths = set(store.schema().entity_paths())
    for expected in ("/world/ep000/ee", "/world/ep000/affordances/cup_handle", "/world/ep000/frames/T1",
                     "/world/ep000/trajectories/T1", "/frames/T1/ep000", "/progress/T1/ep000",
                     "/gripper/ep000"):
        assert expected in paths, sorted(paths)
    assert main(["view", str(out), "--save", str(tmp_path / "x.rrd"), "--episodes", "3"]) == 2  # issue 61.13
    assert "out of range" in capsys.readouterr().err


def test_run_view_streams_a_simulated_run_to_an_rrd(tmp_path, capsys):
    """``afford run --view FILE.rrd`` on the simulator logs frames, chunks and progress."""
    pytest.importorskip("rerun", reason="the viz extra is not installed (pip install 'afford[viz]')")
    from rerun.chunk import RrdReader

    from afford.compose import TaskRunner, spec_from_dict
    from afford.robots import SimRobot
    from afford.sim import TeaWorld
    from afford.viz import RunView

    class Hold:  # a stand-in policy: stay where the tool is, progress rising
        representation, state_dim = "oriented", 16

        def __init__(self):
            self.k = 0

        def act(self, obs):
            a = np.zeros((8, 11))
            a[:, :3] = obs[-1, :3]
            a[:, 3:9] = obs[-1, 3:9]
            a[:, 10] = np.linspace(self.k, self.k + 0.07, 8)
            self.k += 0.08
            return a

    spec = spec_from_dict({"name": "t1", "subtask": [
        {"name": "T1", "policy": "unused", "affordance": "cup_handle", "tool": "ee", "threshold": 0.5}]})
    env = TeaWorld(layout="ind")
    view = RunView.open(tmp_path / "run.rrd")
    robot = view.wrap(SimRobot(env, env.reset(seed=0, tasks=("T1",))), spec)
    result = TaskRunner(spec, view.wrap_policies({"T1": Hold()})).run(robot)
    view.close()
    assert result.completed
    paths = set(RrdReader(tmp_path / "run.rrd").stream().collect().schema().entity_paths())
    for expected in ("/world/live/ee", "/world/live/frames/T1", "/world/live/actions", "/world/live/target",
                     "/progress/T1/live", "/frames/T1/live"):
        assert expected in paths, sorted(paths)
