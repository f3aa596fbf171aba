"""Adapters that put a concrete robot behind ``afford.compose.Robot``.

``SimRobot`` wraps the MuJoCo tea world; ``afford.robots.franka.FrankaRobot`` a
Franka arm through franky (``pip install 'afford[franka]'``, imported on demand).
A new arm needs one class with the same two methods (see ``afford.compose.robot``
for the contract); nothing in ``afford.compose`` changes.
"""

from afford.robots.sim import SimRobot

__all__ = ["SimRobot"]
