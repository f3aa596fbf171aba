"""The spec's control rate (``TaskSpec.rate_hz``) on a robot with a fixed tick.

A robot whose ``command()`` advances a fixed tick says so with ``control_dt``
(seconds; the simulator's ``afford.sim.catalog.CONTROL_DT``). The runner then sends
every target for one control period of the spec, ``1 / rate_hz``: at ``rate_hz = 5``
on a 0.1 s tick each target is held for two ticks. A robot without ``control_dt``
(a real adapter) holds the rate itself and gets each target once.
"""

from __future__ import annotations


class AtRate:
    """``robot`` with each ``command`` repeated for one control period of ``rate_hz``;
    everything else is the robot's."""

    def __init__(self, robot, rate_hz: float):
        dt = float(robot.control_dt)
        ticks = 1.0 / (float(rate_hz) * dt)
        self.ticks = int(round(ticks))
        if self.ticks < 1 or abs(ticks - self.ticks) > 1e-6:
            raise ValueError(f"rate_hz = {rate_hz} needs a control period of {1.0 / rate_hz:g} s, "
                             f"which is not a whole number of the robot's {dt:g} s ticks")
        self.robot = robot

    def command(self, X_BE_target, gripper) -> None:
        for _ in range(self.ticks):
            self.robot.command(X_BE_target, gripper)

    def __getattr__(self, name: str):
        if name == "robot":
            raise AttributeError(name)
        return getattr(self.robot, name)


def at_rate(robot, rate_hz: float):
    """``robot`` paced at ``rate_hz`` if it has a fixed tick (``control_dt``), else itself."""
    return AtRate(robot, rate_hz) if hasattr(robot, "control_dt") else robot


class Pacer:
    """Keeps a wall-clock control rate: :meth:`wait` returns when the next tick is due.

    Called right after each target is sent, it sleeps until one ``period`` after the tick
    the target was due at. A target sent so late that it would be held less than half a
    period (the caller spent longer than the period: a slow inference, say) is a late
    tick: the ticks it missed are dropped, not caught up, and the schedule starts again
    from it, so it is held a full period. No two targets go out closer than half a period
    however late one was. (A schedule that adds ``period`` to its deadline each tick, as
    franky's trackers do, sends the ticks it missed one right after another: 7 targets
    within milliseconds after a 0.8 s inference.) Each late tick is kept in
    :attr:`overruns` (:meth:`take_overruns` hands them over once)."""

    def __init__(self, period: float, clock=None, sleep=None):
        import time

        if not period > 0:
            raise ValueError(f"period must be a positive number of seconds, got {period!r}")
        self.period = float(period)
        self.clock = clock or time.perf_counter
        self.sleep = sleep or time.sleep
        self._due: float | None = None  # the tick the target being sent was due at
        self._last: float | None = None
        self._t0: float | None = None
        # {"t": when (s from the first tick), "late_s": how late the target went out,
        #  "dropped": the ticks it missed}
        self.overruns: list[dict] = []
        self._taken = 0

    def wait(self) -> float:
        """Sleep until the next tick is due; the seconds since the previous tick returned (the
        first call anchors the schedule and holds its target one period)."""
        now = self.clock()
        if self._due is None:
            self._t0 = self._last = self._due = now
        late = now - self._due
        deadline = self._due + self.period
        if deadline - now < self.period / 2:  # a late tick: drop what it missed, hold it a full period
            self.overruns.append({"t": round(now - self._t0, 4), "late_s": round(late, 4),
                                  "dropped": max(1, int(round(late / self.period)))})
            deadline = now + self.period
        self.sleep(max(deadline - self.clock(), 0.0))
        now = self.clock()
        dt, self._last, self._due = now - self._last, now, deadline
        return dt

    def take_overruns(self) -> list[dict]:
        """The late ticks since the last call."""
        new = self.overruns[self._taken:]
        self._taken = len(self.overruns)
        return new


class Paced:
    """``robot`` (a simulator) with each ``command`` held to the wall clock at ``rate_hz`` by a
    :class:`Pacer`, so that a person driving it sees it move in real time; everything else is
    the robot's. (A simulator steps as fast as it can: keyboard teleop ran 100 s of simulated
    time in 18 s, and an episode hit its step budget before a person's first key.)"""

    def __init__(self, robot, rate_hz: float):
        self.robot = robot
        self.pacer = Pacer(1.0 / float(rate_hz))

    def command(self, X_BE_target, gripper) -> None:
        self.robot.command(X_BE_target, gripper)
        self.pacer.wait()

    def take_overruns(self) -> list[dict]:
        return self.pacer.take_overruns()

    def __getattr__(self, name: str):
        if name == "robot":
            raise AttributeError(name)
        return getattr(self.robot, name)
