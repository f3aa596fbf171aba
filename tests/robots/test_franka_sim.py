"""FrankaRobot against franky-sim: frames, tracking, stops, and ``afford run --robot franka:HOST``.

franky-sim runs MuJoCo behind libfranka's network protocol on a loopback address;
franky (the real client library) talks to it exactly as it would to an arm.
"""

from __future__ import annotations

import json
import time
from dataclasses import replace

import numpy as np
import pytest

from afford.compose.robot import RobotError
from afford.frames import invert_pose, rotation_angle

pytestmark = pytest.mark.slow


def _config(host, **changes):
    from afford.panda import Q_HOME
    from afford.robots.franka import franka_config_from_dict

    data = {"host": host, "home_q": list(Q_HOME), "motion": {"relative_dynamics_factor": 0.4},
            "affordances": {"kind": "fixed", "cup_handle": {"xyz": [0.5, 0.1, 0.05]}}}
    data.update(changes)
    return franka_config_from_dict(data)


def _at_rest(host, robot=None) -> tuple[bool, float]:
    """(in control, largest joint speed) seen by ``robot`` or a fresh client (libfranka
    serves one client at a time, so a run must have released its connection)."""
    from afford.robots.franka import FrankaRobot

    arm = FrankaRobot(_config(host)) if robot is None else robot
    arm.connect()
    r = arm.robot
    state = (bool(r.is_in_control), float(np.max(np.abs(np.asarray(r.state.dq)))))
    if robot is None:
        arm.close()
    return state


@pytest.fixture
def arm(franka_sim_host):
    from afford.robots.franka import FrankaRobot

    robot = FrankaRobot(_config(franka_sim_host))
    robot.start()
    yield robot
    robot.close()


def test_frames_match_the_simulated_panda_and_the_controller(arm):
    from afford.panda import dh_forward_kinematics

    state = arm.observe()
    raw = arm.robot.state  # one consistent reading of joints and poses
    X_BE_dh = dh_forward_kinematics(np.asarray(raw.q))  # afford's own Panda: flange, -45 deg, 0.1034 m
    X_BE = arm.X_BE_now(raw)
    assert np.linalg.norm(X_BE[:3, 3] - X_BE_dh[:3, 3]) < 1e-3
    assert rotation_angle(X_BE[:3, :3], X_BE_dh[:3, :3]) < 1e-2
    # franky-sim's end effector is the Franka Hand's TCP, so afford's E coincides with it
    assert np.allclose(X_BE, np.array(raw.O_T_EE.matrix), atol=1e-9)
    assert np.linalg.norm(state.X_WE[:3, 3] - X_BE[:3, 3]) < 1e-3  # observe(): X_WB is identity
    assert set(state.tools) == {"ee"} and set(state.affordances) == {"cup_handle"}
    assert state.gripper < 0.05  # start() opened it
    assert state.lost == frozenset()


def test_scripted_motion_is_tracked_and_the_gripper_does_not_block_ticks(arm):
    s0 = arm.observe()
    X0 = invert_pose(s0.X_WB) @ s0.X_WE
    errors, busy = [], []
    for k, s in enumerate(np.linspace(0.0, 1.0, 11)):  # 3 cm along base x in 10 ticks
        target = X0.copy()
        target[0, 3] += 0.03 * s
        arm.command(target, 1.0 if k >= 5 else 0.0)  # close the gripper half-way
        busy.append(arm.gripper_busy)
        now = arm.observe()
        errors.append(np.linalg.norm(now.X_WE[:3, 3] - target[:3, 3]))
    # Hold for 1 s of the robot's clock: franky-sim falls behind wall-clock ticks on a
    # loaded machine, so the lag while moving varies; the settled error does not.
    t_end = now.t
    for _ in range(100):
        arm.command(target, 1.0)
        now = arm.observe()
        if now.t - t_end >= 1.0:
            break
    errors.append(np.linalg.norm(now.X_WE[:3, 3] - target[:3, 3]))
    assert max(errors) < 0.03, errors
    assert errors[-1] < 0.004, errors  # settled on the target
    moved = now.X_WE[:3, 3] - s0.X_WE[:3, 3]
    assert abs(moved[0] - 0.03) < 0.004 and abs(moved[1]) < 0.003 and abs(moved[2]) < 0.004, moved
    # The grasp does not block: command() returned while the gripper was still moving
    # (a blocking grasp would return only once it had closed), and the arm kept moving.
    assert any(busy[5:]), busy
    for _ in range(100):
        if not arm.gripper_busy:
            break
        arm.command(target, 1.0)
    assert arm.observe().gripper > 0.5


def _from_home(arm) -> tuple[float, float]:
    """(largest joint offset from Q_HOME in rad, hand's distance from its home position in m).
    Plain floats: an assertion that fails keeps its operands alive in the traceback, and a
    franky Robot kept alive there keeps the one connection libfranka serves, so every later
    test would fail to connect."""
    from afford.panda import Q_HOME, dh_forward_kinematics

    q = np.asarray(arm.robot.state.q)
    X_home = dh_forward_kinematics(np.asarray(Q_HOME))
    return float(np.abs(q - Q_HOME).max()), float(np.linalg.norm(arm.X_BE_now()[:3, 3] - X_home[:3, 3]))


def test_home_moves_to_home_q_and_targets_are_tracked_again(arm):
    s0 = arm.observe()
    target = invert_pose(s0.X_WB) @ s0.X_WE
    target[:3, 3] += [0.04, -0.03, -0.03]
    for _ in range(15):
        arm.command(target, 0.0)
    dq_away, dx_away = _from_home(arm)
    assert dx_away > 0.03, (dq_away, dx_away)  # it moved away (5.8 cm; 0.12-0.31 rad)
    arm.home("T3")
    # The hand is back; the joints within about six degrees: the impedance tracker takes
    # over at once and the redundant joints drift under it, further on a loaded machine
    # (0.006 rad idle, 0.051 rad seen in a CI run).
    dq_home, dx_home = _from_home(arm)
    assert dq_home < 0.1 and dx_home < 0.01, (dq_home, dx_home)
    back = invert_pose(s0.X_WB) @ arm.observe().X_WE
    back[2, 3] += 0.02
    for _ in range(15):
        arm.command(back, 0.0)  # the impedance tracker runs again after the joint motion
    assert np.linalg.norm(arm.observe().X_WE[:3, 3] - (s0.X_WB @ back)[:3, 3]) < 0.01


def test_home_without_home_q_is_refused(franka_sim_host):
    from afford.robots.franka import FrankaRobot

    robot = FrankaRobot(replace(_config(franka_sim_host), home_q=None))
    with pytest.raises(RobotError, match="sets no home_q"):
        robot.home("T3")


def test_a_failed_or_refused_command_leaves_the_arm_stopped(arm, franka_sim_host):
    s0 = arm.observe()
    X0 = invert_pose(s0.X_WB) @ s0.X_WE
    arm.robot.stop()  # the controller is preempted, as when the arm faults mid-motion
    with pytest.raises(RobotError, match="control failed.*the arm was stopped"):
        arm.command(X0, 0.0)
    in_control = bool(arm.robot.is_in_control)  # a plain bool in the assertion (see _from_home)
    assert not in_control
    with pytest.raises(RobotError, match="not started"):
        arm.command(X0, 0.0)  # nothing moves until start() again
    assert arm.recover()
    arm.start()
    bad = X0.copy()
    bad[0, 3] = np.nan
    with pytest.raises(RobotError, match="refused command.*the arm was stopped"):
        arm.command(bad, 0.0)
    in_control, dq = _at_rest(franka_sim_host, arm)
    assert not in_control and dq < 0.02


def _tiny_t1_policy(cache):
    """A tiny T1 policy trained for one epoch on one scripted demonstration (not converged:
    these tests check the machinery on the arm, not the method)."""
    from afford.bench.engine.pipeline import ensure_demos
    from afford.data import load_training_windows
    from afford.policy.config import SchedulerConfig, TrainConfig
    from afford.policy.train import train_policy

    data = ensure_demos(cache, ["T1"], 1, progress=False)
    windows = load_training_windows(data, representation="oriented", task="T1")
    config = TrainConfig(preset="test", down_dims=(16, 32), step_embed_dim=16, kernel_size=3, n_groups=4,
                         scheduler=SchedulerConfig(num_inference_steps=4), epochs=1, batch_size=32,
                         lr=1e-3, warmup_steps=1, checkpoint_every=1)
    out = cache / "t1"
    train_policy(windows.obs, windows.actions, config, out, representation="oriented", task="T1",
                 progress=False)
    return out


def _write_run_files(tmp_path, host, policy, safety: str):
    from afford.sim import TeaWorld

    obs = TeaWorld(layout="ind").reset(seed=100_000, tasks=("T1",))
    X = obs.affordances["cup_handle"]  # where the cup stood in the simulated scene
    config = tmp_path / "franka.toml"
    config.write_text(
        f'host = "{host}"\nhome_q = [0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398]\n'
        f"[motion]\nrelative_dynamics_factor = 0.4\n"
        f'[affordances]\nkind = "fixed"\n'
        f"cup_handle = {{ matrix = [[{X[0, 0]}, {X[0, 1]}, {X[0, 2]}, {X[0, 3]}], "
        f"[{X[1, 0]}, {X[1, 1]}, {X[1, 2]}, {X[1, 3]}], [{X[2, 0]}, {X[2, 1]}, {X[2, 2]}, {X[2, 3]}], "
        f"[0, 0, 0, 1]] }}\n")
    spec = tmp_path / "t1.toml"
    spec.write_text(
        f'name = "t1_on_franka"\nrepresentation = "oriented"\nrate_hz = 10\n'
        f"[safety]\n{safety}\n"
        f'[[subtask]]\nname = "T1"\npolicy = "{policy}"\naffordance = "cup_handle"\ntool = "ee"\n'
        f"threshold = 0.9\ndebounce = 1000\ntime_limit = 2.5\n")  # never switches: runs 2.5 s
    return config, spec


@pytest.fixture(scope="module")
def tiny_policy(tmp_path_factory):
    return _tiny_t1_policy(tmp_path_factory.mktemp("franka-cache"))


def test_afford_run_drives_a_trained_policy_on_the_arm(franka_sim_host, tiny_policy, tmp_path, capsys):
    from afford.cli.main import main

    # An untrained policy's targets are pulled in to 2 cm a tick, so the arm moves gently.
    config, spec = _write_run_files(tmp_path, franka_sim_host, tiny_policy,
                                    'on_jump = "clamp"\nmax_step = 0.02\nmax_refusals = 1000')
    rc = main(["run", "--robot", f"franka:{franka_sim_host}", "--robot-config", str(config),
               "--spec", str(spec), "--out", str(tmp_path / "out"), "--json"])
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rc == 0, summary
    assert summary["stop_reason"] == "T1: time_limit"
    assert summary["executed_steps"] >= 15  # 2.5 s at 10 Hz, some ticks spent on inference
    # The untrained policy's targets (each at most 2 cm from the hand when sent) jump about
    # from chunk to chunk; the hand follows them. A step's logged hand is the one observed a
    # tick after the send, still moving toward the last target, so its lag can exceed 2 cm.
    # (The settled accuracy is checked with the scripted motion above.)
    rows = _steps(tmp_path / "out" / "steps.csv")
    executed = [r for r in rows if r["status"] == "ok" or r["status"].startswith("clamped")]
    lag = np.array([np.linalg.norm(r["target"] - r["ee"]) for r in executed])
    path = sum(np.linalg.norm(b["ee"] - a["ee"]) for a, b in zip(rows[:-1], rows[1:], strict=True))
    assert path > 0.03, path  # the policy's targets moved the arm
    # How far the hand falls behind depends on how fast franky-sim runs on the machine,
    # not on afford: a median of 1-2.4 steps on this 2-core VM, more under the suite's load.
    assert np.median(lag) < 3 * 0.02, np.round(lag, 4)
    assert summary["tracking_error_mm"]["max"] == pytest.approx(np.max(lag) * 1e3, abs=0.05)
    assert (tmp_path / "out" / "steps.csv").exists() and (tmp_path / "out" / "result.json").exists()
    in_control, dq = _at_rest(franka_sim_host)
    assert not in_control and dq < 0.02  # close() brought the arm to rest


def test_a_spec_that_may_home_the_arm_is_refused_without_home_q(franka_sim_host, tiny_policy, tmp_path, capsys):
    from afford.cli.main import main

    config, spec = _write_run_files(tmp_path, franka_sim_host, tiny_policy, "max_step = 0.02")
    config.write_text("\n".join(line for line in config.read_text().splitlines() if not line.startswith("home_q")))
    spec.write_text(spec.read_text() + "restart_drop = 0.2\n")
    rc = main(["run", "--robot", f"franka:{franka_sim_host}", "--robot-config", str(config),
               "--spec", str(spec), "--out", str(tmp_path / "out")])
    assert rc == 2
    assert "homes the arm before ['T1'] (home_first, or a restart_drop" in capsys.readouterr().err
    assert not (tmp_path / "out" / "steps.csv").exists()  # refused before anything moved


def test_refused_targets_stop_the_run_with_the_arm_held_still(franka_sim_host, tiny_policy, tmp_path, capsys):
    from afford.cli.main import main

    # max_step of 0.1 mm: every policy target is refused, the runner holds and then stops.
    config, spec = _write_run_files(tmp_path, franka_sim_host, tiny_policy,
                                    'on_jump = "refuse"\nmax_step = 0.0001\nmax_refusals = 5')
    rc = main(["run", "--robot", f"franka:{franka_sim_host}", "--robot-config", str(config),
               "--spec", str(spec), "--out", str(tmp_path / "out"), "--json"])
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rc == 0 and summary["completed"] is False, summary
    assert summary["refused_steps"] >= 1 and summary["executed_steps"] == 0, summary
    rows = _steps(tmp_path / "out" / "steps.csv")
    ee = np.array([r["ee"] for r in rows])
    assert np.max(np.linalg.norm(ee - ee[0], axis=1)) < 0.002  # held where it was
    in_control, dq = _at_rest(franka_sim_host)
    assert not in_control and dq < 0.02


def _steps(path) -> list[dict]:
    import csv

    rows = []
    for r in csv.DictReader(path.open()):
        rows.append({"status": r["status"],
                     "target": np.array([float(r[f"target_{a}"]) for a in "xyz"]),
                     "ee": np.array([float(r[f"ee_{a}"]) for a in "xyz"])})
    return rows


class _SlowPolicy:
    """Wraps Policy.load's policies: each chunk takes ``seconds`` longer (a loaded machine)."""

    def __init__(self, seconds):
        self.seconds = seconds

    def load(self, original):
        from afford.compose.robot import PolicyWrapper

        seconds = self.seconds

        class Slow(PolicyWrapper):
            def act(self, obs_history):
                time.sleep(seconds)
                return self.policy.act(obs_history)

        return lambda *a, **kw: Slow(original(*a, **kw))


def _record_sends(monkeypatch):
    """Wall-clock times at which afford's Franka adapter sends its targets."""
    from afford.robots.franka import FrankaRobot

    sent, original = [], FrankaRobot.command

    def command(self, X_BE_target, gripper):
        sent.append(time.perf_counter())
        return original(self, X_BE_target, gripper)

    monkeypatch.setattr(FrankaRobot, "command", command)
    return sent


def test_a_slow_policy_on_the_arm_never_bunches_its_targets(franka_sim_host, tiny_policy, tmp_path, capsys,
                                                             monkeypatch):
    """Inference of 0.35 s a chunk at 10 Hz: the next chunk is predicted while the arm executes
    the current one, and a late tick is dropped and logged, never caught up."""
    from afford.cli.main import main
    from afford.policy import Policy

    monkeypatch.setattr(Policy, "load", _SlowPolicy(0.35).load(Policy.load))
    sent = _record_sends(monkeypatch)
    config, spec = _write_run_files(tmp_path, franka_sim_host, tiny_policy,
                                    'on_jump = "clamp"\nmax_step = 0.02\nmax_refusals = 1000')
    rc = main(["run", "--robot", f"franka:{franka_sim_host}", "--robot-config", str(config),
               "--spec", str(spec), "--out", str(tmp_path / "out"), "--json"])
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rc == 0 and summary["stop_reason"] == "T1: time_limit", summary
    gaps = np.diff(sent)
    assert len(sent) >= 10 and gaps.min() >= 0.05, np.round(gaps, 3)  # never closer than half a period
    events = json.loads((tmp_path / "out" / "result.json").read_text())["events"]
    overruns = [e for e in events if e["event"] == "overrun"]
    assert summary["overruns"]["count"] == len(overruns)
    assert summary["overruns"]["dropped_ticks"] == sum(e["dropped"] for e in overruns)


def test_ctrl_c_and_a_killed_server_keep_the_logs(tiny_policy, tmp_path, capsys, monkeypatch):
    """Ctrl-C in the middle of the run, then franky-sim killed under a second run: both write
    steps.csv, result.json and summary.json naming the interrupted sub-task and the reason."""
    from afford.cli.main import main
    from afford.robots.franka import FrankaRobot

    from .conftest import running_franky_sim

    original = FrankaRobot.command
    count = {"n": 0}

    def interrupted_command(self, X_BE_target, gripper):
        count["n"] += 1
        if count["n"] == 8:
            raise KeyboardInterrupt
        return original(self, X_BE_target, gripper)

    with running_franky_sim(tmp_path) as (host, server):
        config, spec = _write_run_files(tmp_path, host, tiny_policy,
                                        'on_jump = "clamp"\nmax_step = 0.02\nmax_refusals = 1000')
        args = ["run", "--robot", f"franka:{host}", "--robot-config", str(config), "--spec", str(spec), "--json"]
        monkeypatch.setattr(FrankaRobot, "command", interrupted_command)
        assert main([*args, "--out", str(tmp_path / "ctrl-c")]) == 130
        monkeypatch.setattr(FrankaRobot, "command", original)
        summary = json.loads((tmp_path / "ctrl-c" / "summary.json").read_text())
        assert summary["stop_reason"] == "interrupted: Ctrl-C (KeyboardInterrupt)"
        assert summary["subtasks"] == [{"name": "T1", "switched": False, "reason": summary["stop_reason"],
                                        "restarts": 0, "duration_s": summary["subtasks"][0]["duration_s"]}]
        assert summary["steps"] == 7 and len(_steps(tmp_path / "ctrl-c" / "steps.csv")) == 7
        in_control, dq = _at_rest(host)
        assert not in_control and dq < 0.02  # the arm was brought to rest first

        def kill_after(self, X_BE_target, gripper):  # the server dies mid-run
            count["n"] += 1
            if count["n"] == 20:
                server.kill()
                server.wait(timeout=10)
            return original(self, X_BE_target, gripper)

        monkeypatch.setattr(FrankaRobot, "command", kill_after)
        capsys.readouterr()
        assert main([*args, "--out", str(tmp_path / "killed")]) == 1
        assert "afford run: franka:" in capsys.readouterr().err
    summary = json.loads((tmp_path / "killed" / "summary.json").read_text())
    assert summary["stop_reason"].startswith("error: franka:"), summary
    (t1,) = summary["subtasks"]
    assert t1["name"] == "T1" and not t1["switched"] and t1["reason"].startswith("interrupted: robot error: franka:")
    assert summary["steps"] >= 5 and len(_steps(tmp_path / "killed" / "steps.csv")) == summary["steps"]
