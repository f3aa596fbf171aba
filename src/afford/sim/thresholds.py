"""Progress switch thresholds derived from the scripted demonstrations.

A sub-policy's self-progress is learned from ``t / (T - 1)`` labels, so a policy
that imitates its demonstrations reports progress ``f`` when it is a share ``f``
through the sub-task. Switching is safe only once the sub-task's success predicate
holds; :func:`afford.sim.rollout.run_demo_episode` measures, for each demonstration,
the share of its ticks after which the predicate holds to the end (``holds_from``).
The threshold of a sub-task is the latest of these over the demonstrations (one that
held only after the demonstration ended counts as 1), plus ``THRESHOLD_MARGIN``,
kept within ``THRESHOLD_BOUNDS``: above the top bound predicted progress is too
close to its ceiling of 1 to be crossed reliably, and the authors' thresholds lay
between 0.80 and 0.94.

``afford sim thresholds`` prints them; ``--write`` puts them into the sub-task modules
(``SubTask.threshold``, the one default every spec, ``make_spec`` and bench reads) and
writes the shipped specs again from them (``afford.sim.subtasks.specs``). A spec's own
``threshold`` or a bench's ``--threshold`` still overrides them.
"""

from __future__ import annotations

from dataclasses import dataclass

THRESHOLD_MARGIN = 0.02
THRESHOLD_BOUNDS = (0.5, 0.95)


@dataclass(frozen=True)
class ThresholdEstimate:
    task: str
    threshold: float
    holds_from: tuple  # per successful demonstration; None: held only after it ended
    demos: int  # demonstrations run (failed ones give no holds_from)

    @property
    def latest(self) -> float:
        return max(1.0 if f is None else f for f in self.holds_from)


def threshold_from_holds(holds_from, margin: float = THRESHOLD_MARGIN,
                         bounds: tuple[float, float] = THRESHOLD_BOUNDS) -> float:
    """The switch threshold for demonstrations whose success starts to hold at ``holds_from``."""
    values = [1.0 if f is None else float(f) for f in holds_from]
    if not values:
        raise ValueError("no successful demonstration to derive a threshold from")
    if any(not 0.0 <= v <= 1.0 for v in values):
        raise ValueError(f"holds_from values must lie in [0, 1], got {values}")
    lo, hi = bounds
    return round(min(hi, max(lo, max(values) + margin)), 2)


def derive_thresholds(tasks, demos: int = 10, layout: str = "ind", seed: int = 0, env=None,
                      progress: bool = False, **threshold_options) -> dict[str, ThresholdEstimate]:
    """Run ``demos`` scripted demonstrations of each sub-task on its own (as they are recorded
    for training, from seed ``seed`` on) and derive each sub-task's switch threshold."""
    from tqdm import tqdm

    from afford.sim.episode import TeaWorld  # MuJoCo: loaded only when thresholds are derived
    from afford.sim.rollout import run_demo_episode
    from afford.sim.subtasks import check_tasks

    tasks = check_tasks(tasks)
    if demos < 1:
        raise ValueError(f"demos must be >= 1, got {demos}")
    env = env or TeaWorld(layout=layout)
    out = {}
    for task in tasks:
        holds = []
        for i in tqdm(range(demos), desc=f"thresholds {task}", disable=not progress, leave=False):
            r = run_demo_episode(env, (task,), seed=seed + i)
            if r.success:
                holds.append(r.holds_from.get(task))
        if not holds:
            raise ValueError(f"sub-task {task}: none of {demos} demonstrations succeeded")
        out[task] = ThresholdEstimate(task, threshold_from_holds(holds, **threshold_options),
                                      tuple(holds), demos)
    return out
