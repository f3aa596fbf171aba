"""The gripper latch: which open/close command the runner sends (docs/compose.md).

The policy's gripper output is clamped to [0, 1] and binarised at
``GRIPPER_CLOSE_COMMAND``; a sub-task may change the latched command at most
``allowed`` times. Progress falling ``relatch_drop`` below its peak since the latch was
last armed says the sub-task was partly undone (a disturbance): its changes are allowed
again. A change that undoes the sub-task's last one (a close after a let-go) waits
``reversal_wait`` of the quickest such reversal in the policy's demonstrations.
"""

from __future__ import annotations

from afford.frames import GRIPPER_CLOSE_COMMAND, GRIPPER_CLOSED


class GripperLatch:
    """One sub-task's gripper latch. ``command`` (0 or 1, ``None`` until a command was sent
    or the hand observed) carries over from the sub-task before; the counts start afresh.

    :meth:`step` decides one executed action's command and says what happened, as the
    notes the runner logs as ``gripper`` events.
    """

    def __init__(self, allowed: int = 1, relatch_drop: float = 0.0, reversal_wait: float = 0.0,
                 quickest: dict[str, float] | None = None, command: float | None = None):
        self.allowed = allowed
        self.relatch_drop = relatch_drop
        self.quickest = dict(quickest or {})  # "open"/"close" -> the demonstrations' quickest reversal, s
        self.waits = {way: reversal_wait * s for way, s in self.quickest.items()}  # seconds a reversal waits
        self.command = command
        self.changes = 0  # changes made since the latch was (re-)armed
        self.peak = 0.0  # the highest progress since the latch was last armed
        self.changed_at: float | None = None  # sub-task time of the last change
        self.waiting = False  # a reversal is being held back (its wait is noted once)

    def take(self, gripper: float) -> float:
        """The latched command; the observed hand's state (closed or not) if none is latched yet."""
        if self.command is None:
            self.command = float(gripper > GRIPPER_CLOSED)
        return self.command

    def step(self, grip: float, progress: float, elapsed: float) -> list[str]:
        """Latch the command for an executed action asking for ``grip`` at predicted
        ``progress``, ``elapsed`` seconds into the sub-task (``command`` must be latched).
        Returns what happened, in order: ``"latch re-armed"``, ``"<way> waits: ..."``
        (once per run of asks) or the change made (``"open"``/``"close"``)."""
        notes = []
        self.peak = max(self.peak, progress)
        if self.changes and self.relatch_drop > 0 and progress <= self.peak - self.relatch_drop:
            self.changes, self.peak = 0, progress  # the sub-task was partly undone: redo it
            notes.append("latch re-armed")
        wanted = 1.0 if min(max(grip, 0.0), 1.0) >= GRIPPER_CLOSE_COMMAND else 0.0  # clamp, binarise
        way = "close" if wanted else "open"
        since = None if self.changed_at is None else elapsed - self.changed_at
        if wanted == self.command or self.changes >= self.allowed:
            self.waiting = False
        elif since is not None and since < self.waits.get(way, 0.0):
            if not self.waiting:  # once per run of asks: the policy asks again every tick
                notes.append(f"{way} waits: {since:.1f} s after the last change, "
                             f"the demonstrations' quickest {self.quickest[way]:.1f} s")
            self.waiting = True
        else:
            self.changes += 1
            self.command, self.changed_at, self.waiting = wanted, elapsed, False
            notes.append(way)
        return notes
