"""Adapters that put a concrete robot behind ``afford.compose.Robot``.

``SimRobot`` wraps the MuJoCo tea world. A real arm needs one class with the
same two methods (see ``afford.compose.robot`` for the contract); nothing in
``afford.compose`` changes.
"""

from afford.robots.sim import SimRobot

__all__ = ["SimRobot"]
