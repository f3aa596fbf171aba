"""Control that keeps time on a robot whose ticks are wall-clock time: the tick schedule
drops a late tick instead of catching up (``Pacer``), the runner predicts the next chunk
while the current one executes and logs each late tick; an interrupted run still says
which sub-task it stopped in and why."""

import threading
import time

import numpy as np
import pytest

from afford.compose import RobotError, TaskRunner
from afford.compose.rate import Pacer
from afford.compose.runner import RunResult
from afford.frames import make_pose, rotation_z

from .fakes import FakeRobot, ScriptedPolicy
from .test_runner import obj_pose, spec


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t

    def sleep(self, s):
        assert s >= 0
        self.t += s


def test_a_late_tick_is_dropped_not_caught_up():
    clock = FakeClock()
    pacer = Pacer(0.1, clock, clock.sleep)
    sent = []
    for k in range(12):
        sent.append(clock.t)  # a target goes out, then the caller waits for the next tick
        pacer.wait()
        if k == 3:
            clock.t += 0.83  # the caller overran: 0.83 s before it sends the next target
    gaps = np.diff(sent)
    # A schedule that adds the period to its deadline sends the missed ticks back to back here.
    assert gaps[3] == pytest.approx(0.93)  # the late target: held 0.1 s, then 0.83 s of overrun
    assert np.delete(gaps, 3) == pytest.approx(np.full(10, 0.1))  # every other a full period apart
    assert pacer.overruns == [{"t": pytest.approx(1.23), "late_s": pytest.approx(0.83), "dropped": 8}]
    assert pacer.take_overruns() == pacer.overruns and pacer.take_overruns() == []
    # Late by less than half a period: kept in phase (held a little shorter), not an overrun.
    clock.t += 0.04
    sent.append(clock.t)
    pacer.wait()
    assert clock.t - sent[-1] == pytest.approx(0.06) and pacer.take_overruns() == []
    with pytest.raises(ValueError, match="period must be a positive"):
        Pacer(0.0)


class WallClockRobot(FakeRobot):
    """A robot that keeps wall-clock time as the Franka adapter does: ``command`` sends the
    target (its send time recorded) and returns when the next tick is due."""

    wall_clock = True

    def __init__(self, period, **kw):
        super().__init__(obj_pose(), **kw)
        self.pacer = Pacer(period)
        self.sent = []

    def observe(self):
        self.t = self.pacer.clock() - self.sent[0] if self.sent else 0.0
        return super().observe()

    def command(self, X_BE_target, gripper):
        self.sent.append(time.perf_counter())
        self.commands.append((self.t, X_BE_target.copy(), gripper))
        self.X_WE = self.X_WB @ X_BE_target
        self.pacer.wait()

    def take_overruns(self):
        return self.pacer.take_overruns()


class SlowPolicy(ScriptedPolicy):
    """Thinks ``seconds`` per chunk (a loaded machine's inference), noting when."""

    def __init__(self, seconds, *a, **kw):
        super().__init__(*a, **kw)
        self.seconds, self.busy, self.threads = seconds, [], set()

    def act(self, obs_history):
        t = time.perf_counter()
        self.threads.add(threading.current_thread().name)
        time.sleep(self.seconds)
        self.busy.append((t, time.perf_counter()))
        return super().act(obs_history)


@pytest.mark.parametrize("asynchronous", [True, False])
def test_a_slow_policy_never_bunches_targets_and_late_ticks_are_logged(asynchronous):
    period = 0.05
    robot = WallClockRobot(period, rate_hz=1 / period)
    policy = SlowPolicy(2.5 * period, [0.0] * 400)
    result = TaskRunner(spec(n=1, time_limit=1.2, rate_hz=1 / period), {"S1": policy},
                        asynchronous=asynchronous).run(robot)
    assert result.subtasks[0].reason == "time_limit" and len(robot.sent) >= 10
    gaps = np.diff(robot.sent)
    assert gaps.min() >= period / 2, np.round(gaps, 3)  # no two targets closer than half a period
    overruns = [e for e in result.events if e["event"] == "overrun"]
    assert len(overruns) == len(robot.pacer.overruns)  # every late tick is in the run's log
    assert all(e["dropped"] >= 1 and "not caught up" in e["reason"] for e in overruns)
    if asynchronous:
        # The next chunk was predicted in the worker while targets went out.
        assert any(name.startswith("afford-policy") for name in policy.threads)
        assert any(a < s < b for a, b in policy.busy for s in robot.sent)
    else:  # waiting for each chunk makes every chunk's first tick late
        assert policy.threads == {threading.main_thread().name}
        assert len(overruns) >= policy.calls - 1


def test_the_asynchronous_chunk_skips_the_steps_executed_while_it_was_predicted():
    """A chunk predicted from the observation of tick k starts at tick k: the steps of it that
    belong to ticks already executed are skipped, so each target still belongs to its tick.
    The robot turns the object 1 deg about its axis per target, so the policy reads from
    the state it is shown (R_OA) which tick it was observed at, and stamps its steps."""
    period, spin = 0.05, np.radians(1.0)
    robot = WallClockRobot(period, rate_hz=1 / period)

    def command(X_BE_target, gripper, send=robot.command):
        send(X_BE_target, gripper)
        robot.affordances["obj"] = robot.affordances["obj"] @ make_pose(rotation_z(spin), [0, 0, 0])

    robot.command = command

    class Stamped(SlowPolicy):  # progress of each step = the tick it is meant for, / 1000
        yaw0 = None

        def act(self, obs_history):
            c0 = obs_history[-1, 10:13]  # R_OA's first column: the object's yaw in the anchored frame
            yaw = np.arctan2(c0[1], c0[0])
            self.yaw0 = yaw if self.yaw0 is None else self.yaw0  # asked first at tick 0
            tick = int(round(np.angle(np.exp(1j * (yaw - self.yaw0))) / spin))
            out = super().act(obs_history)
            out[:, 10] = (tick + np.arange(len(out))) / 1000
            return out

    policy = Stamped(1.5 * period, [0.0] * 10)
    result = TaskRunner(spec(n=1, time_limit=1.5, rate_hz=1 / period), {"S1": policy},
                        asynchronous=True).run(robot)
    executed = [s.progress for s in result.steps if s.status == "ok" or s.status.startswith("clamped")]
    assert len(executed) == len(result.steps) >= 8
    # The i-th target sent carries the stamp of tick i: nothing repeated, nothing skipped.
    assert executed == pytest.approx(np.arange(len(executed)) / 1000)
    assert policy.calls >= 3 and any(name.startswith("afford-policy") for name in policy.threads)


class InterruptingRobot(FakeRobot):
    def __init__(self, after, exc, **kw):
        super().__init__(obj_pose(), **kw)
        self.after, self.exc = after, exc

    def command(self, X_BE_target, gripper):
        if len(self.commands) == self.after:
            raise self.exc
        super().command(X_BE_target, gripper)


@pytest.mark.parametrize("exc, reason", [
    (KeyboardInterrupt(), "interrupted: Ctrl-C (KeyboardInterrupt)"),
    (RobotError("franka: control failed (NetworkException: connection lost); the arm was stopped"),
     "interrupted: robot error: franka: control failed (NetworkException: connection lost); the arm was stopped"),
])
def test_an_interrupted_run_keeps_its_steps_and_names_the_subtask_and_reason(exc, reason):
    robot = InterruptingRobot(13, exc)
    result = RunResult(spec="test")
    p1, p2 = ScriptedPolicy([0.1 * k for k in range(20)]), ScriptedPolicy([0.0] * 40)
    with pytest.raises(type(exc)):
        TaskRunner(spec(), {"S1": p1, "S2": p2}).run(robot, result=result)
    first, second = result.subtasks
    assert first.name == "S1" and first.switched
    assert second.name == "S2" and not second.switched and second.reason == reason
    assert second.start_time == pytest.approx(first.end_time) and second.end_time >= second.start_time
    assert len(result.steps) == 13 and result.steps[-1].subtask == "S2"
    assert result.events[-1] == {"t": pytest.approx(second.end_time), "subtask": "S2", "event": "interrupted",
                                 "reason": reason}
    assert result.stop_reason == f"S2: {reason}"


def test_a_paced_simulator_steps_on_the_wall_clock():
    """``Paced``: each command of a simulator held to the rate (teleop in real time)."""
    from afford.compose.rate import Paced

    clock = FakeClock()
    sim = FakeRobot(obj_pose())
    sim.env = "the world"
    robot = Paced(sim, rate_hz=10)
    robot.pacer.clock, robot.pacer.sleep = clock, clock.sleep
    for _ in range(5):
        robot.command(np.eye(4), 0.0)
    assert clock.t == pytest.approx(0.5) and sim.t == pytest.approx(0.5)  # wall time = simulated time
    assert robot.env == "the world" and robot.take_overruns() == []
