"""Teleoperation input devices.

Every device answers ``poll(state, target)`` once per control tick with a
:class:`TeleopCommand`: a translation ``dp`` (metres, world frame) and a rotation
``dr`` (rotation vector, radians, world axes about the end effector) to add to the
current target, and the event keys (toggle the gripper, next sub-task, finish,
discard, quit).
"""

from __future__ import annotations

import os
import select
import sys
from collections import deque
from dataclasses import dataclass, field

import numpy as np


@dataclass
class TeleopCommand:
    dp: np.ndarray = field(default_factory=lambda: np.zeros(3))
    dr: np.ndarray = field(default_factory=lambda: np.zeros(3))
    toggle_gripper: bool = False
    next_subtask: bool = False  # the steps that follow belong to the next sub-task
    finish: bool = False  # end the episode and keep it
    discard: bool = False  # end the episode and drop it
    quit: bool = False  # drop the episode and stop recording


KEYBOARD_HELP = """\
keys: w/s +x/-x   a/d +y/-y   r/f up/down   (world frame, one step per key press)
      i/k pitch   j/l yaw      u/o roll      space open/close gripper
      n next sub-task   Enter finish and keep the episode   x discard it   q quit"""

_MOVES = {
    "w": (0, 1.0), "s": (0, -1.0), "a": (1, 1.0), "d": (1, -1.0), "r": (2, 1.0), "f": (2, -1.0),
}
_TURNS = {
    "u": (0, 1.0), "o": (0, -1.0), "i": (1, 1.0), "k": (1, -1.0), "j": (2, 1.0), "l": (2, -1.0),
}


class KeyboardTeleop:
    """Keys from a terminal (raw mode, no Enter needed) or any readable stream.

    Each motion key moves the target ``step`` metres (or ``turn`` radians); at most
    ``keys_per_tick`` keys are taken per tick and the rest wait for the next ones,
    so holding a key gives a steady speed and typed-ahead keys are not lost.
    """

    def __init__(self, stream=None, step: float = 0.01, turn: float = 0.05, keys_per_tick: int = 3):
        self.stream = stream if stream is not None else sys.stdin
        self.step, self.turn, self.keys_per_tick = float(step), float(turn), int(keys_per_tick)
        self.pending: deque[str] = deque()
        self._saved = None
        self._eof = False
        if _isatty(self.stream):
            import termios
            import tty

            fd = self.stream.fileno()
            self._saved = termios.tcgetattr(fd)
            tty.setcbreak(fd)  # keys arrive one by one; Ctrl+C still interrupts

    def _read_available(self) -> None:
        if self._eof:
            return
        try:
            fd = self.stream.fileno()
        except (AttributeError, OSError, ValueError):  # in-memory: everything is available
            self.pending.extend(self.stream.read())
            self._eof = True
            return
        while select.select([fd], [], [], 0.0)[0]:
            chunk = os.read(fd, 64)
            if not chunk:
                self._eof = True
                return
            self.pending.extend(chunk.decode(errors="ignore"))

    def poll(self, state=None, target=None) -> TeleopCommand:
        self._read_available()
        cmd = TeleopCommand()
        taken = 0
        while self.pending and taken < self.keys_per_tick:
            key = self.pending.popleft()
            taken += 1
            k = key.lower()
            if k in _MOVES:
                axis, sign = _MOVES[k]
                cmd.dp[axis] += sign * self.step
            elif k in _TURNS:
                axis, sign = _TURNS[k]
                cmd.dr[axis] += sign * self.turn
            elif key == " ":
                cmd.toggle_gripper = True
            elif k == "n":
                cmd.next_subtask = True
            elif key in ("\n", "\r"):
                cmd.finish = True
            elif k == "x":
                cmd.discard = True
            elif k == "q":
                cmd.quit = True
            else:
                taken -= 1  # not a key of ours (a space after a newline...): free
                continue
            if cmd.toggle_gripper or cmd.next_subtask or cmd.finish or cmd.discard or cmd.quit:
                break  # an event ends this tick's keys, so it lands where it was typed
        if self._eof and not self.pending and not (cmd.finish or cmd.discard or cmd.quit):
            if not np.any(cmd.dp) and not np.any(cmd.dr) and not cmd.toggle_gripper and not cmd.next_subtask:
                cmd.quit = True  # the input ended: nothing more will come
        return cmd

    def close(self) -> None:
        if self._saved is not None:
            import termios

            termios.tcsetattr(self.stream.fileno(), termios.TCSADRAIN, self._saved)
            self._saved = None


def _isatty(stream) -> bool:
    try:
        return os.isatty(stream.fileno())
    except (AttributeError, OSError, ValueError):  # in-memory streams have no descriptor
        return False


class SpaceMouseTeleop:
    """A 3Dconnexion SpaceMouse (``pip install pyspacemouse``) for motion; its left
    button toggles the gripper, the right one marks the next sub-task; the keyboard
    (see :data:`KEYBOARD_HELP`) still finishes, discards and quits.

    Axes are read in [-1, 1] and scaled to ``speed`` m/s and ``angular_speed`` rad/s
    at ``rate_hz``; ``deadband`` ignores the puck's rest noise.
    """

    def __init__(self, rate_hz: float = 10.0, speed: float = 0.1, angular_speed: float = 0.5,
                 deadband: float = 0.05, keyboard: KeyboardTeleop | None = None):
        try:
            import pyspacemouse
        except ImportError as exc:
            raise ImportError("--teleop spacemouse needs pyspacemouse: pip install pyspacemouse "
                              "(and libhidapi); --teleop keyboard works without it") from exc
        self._sm = pyspacemouse
        if not pyspacemouse.open():
            raise RuntimeError("no SpaceMouse found (is it plugged in, and is /dev/hidraw* readable?)")
        self.dt = 1.0 / float(rate_hz)
        self.speed, self.angular_speed, self.deadband = float(speed), float(angular_speed), float(deadband)
        self.keyboard = keyboard if keyboard is not None else KeyboardTeleop()
        self._buttons = [0, 0]

    def poll(self, state=None, target=None) -> TeleopCommand:
        cmd = self.keyboard.poll(state, target)
        s = self._sm.read()
        if s is None:
            return cmd
        axes = np.array([s.x, s.y, s.z, s.roll, s.pitch, s.yaw], dtype=np.float64)
        axes[np.abs(axes) < self.deadband] = 0.0
        cmd.dp = cmd.dp + axes[:3] * self.speed * self.dt
        cmd.dr = cmd.dr + axes[3:] * self.angular_speed * self.dt
        buttons = list(getattr(s, "buttons", [0, 0])) + [0, 0]
        if buttons[0] and not self._buttons[0]:
            cmd.toggle_gripper = True
        if buttons[1] and not self._buttons[1]:
            cmd.next_subtask = True
        self._buttons = buttons[:2]
        return cmd

    def close(self) -> None:
        self.keyboard.close()
        try:
            self._sm.close()
        except Exception:  # pyspacemouse versions differ; the device closes with the process
            pass


class ScriptedTeleop:
    """Commands from ``script(state, target) -> TeleopCommand`` (tests, replays)."""

    def __init__(self, script):
        self.script = script

    def poll(self, state=None, target=None) -> TeleopCommand:
        return self.script(state, target)

    def close(self) -> None:
        pass
