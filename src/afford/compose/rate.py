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
