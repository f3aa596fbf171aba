"""Teleoperated recording: a person drives the arm (or the simulator) with an input
device and the steps are written as afford episodes, exactly as ``afford collect``
writes the scripted demonstrator's.

* ``afford.teleop.devices``: ``poll(state, target) -> TeleopCommand`` and ``close()``
  of :class:`KeyboardTeleop` (a terminal), :class:`SpaceMouseTeleop` (a 3Dconnexion
  SpaceMouse through pyspacemouse, the keyboard for the other keys) and
  :class:`ScriptedTeleop` (a callable; tests and replays);
* ``afford.teleop.recorder``: :func:`record_teleop_episode` (one episode on any
  ``compose.Robot``) and :func:`record_teleop_episodes` (into a dataset).

Nothing is imported here, so that the devices load without the dataset writer.
"""
