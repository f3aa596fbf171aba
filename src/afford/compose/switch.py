"""The progress switch: when a sub-task hands over to the next (paper Sec. 3.2).

The policy's predicted progress of each executed step, its rises limited to ``rise`` a
step (it falls freely), must stay at or above the sub-task's ``threshold`` for
``debounce`` consecutive steps (1: the first crossing switches). Progress falling far
below its peak says the opposite: the sub-task was undone (:meth:`ProgressSwitch.undone`,
what a sub-task's ``restart_drop`` begins it again on).
"""

from __future__ import annotations


class ProgressSwitch:
    """One sub-task's switch; :meth:`update` with each executed step's predicted progress."""

    def __init__(self, threshold: float, debounce: int = 1, rise: float = 1.0):
        self.threshold = threshold
        self.debounce = debounce
        self.rise = rise
        self.level = 0.0  # the progress compared with the threshold: rises at most ``rise`` a step
        self.above = 0  # consecutive executed steps with ``level`` at or above the threshold
        self.peak = 0.0  # the highest progress predicted (SubTaskResult.max_progress)

    def update(self, progress: float) -> bool:
        """Take one executed step's ``progress``; whether the sub-task switches now."""
        self.peak = max(self.peak, progress)
        self.level = min(progress, self.level + self.rise)
        self.above = self.above + 1 if self.level >= self.threshold else 0
        return self.above >= self.debounce

    def undone(self, progress: float, drop: float) -> bool:
        """Whether ``progress`` lies ``drop`` or more below the peak (``drop`` 0: never)."""
        return drop > 0 and self.peak - progress >= drop
