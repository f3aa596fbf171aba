"""``afford bench disturbance``: an object is moved back part-way through a sub-task.

Part-way through a sub-task of cup rearrangement a human moves its target object,
as in the paper's disturbance figure; predicted self-progress should drop and
recover as the robot redoes the task. Reports success with and without the
disturbance on the same seeds, how often progress dropped, how often the
sub-task then still succeeded, and plots progress over time.

* ``--subtask T1`` (rotate and grasp the cup): once the hand has pinched and turned the
  cup, let go of it and risen 2 cm over the rim, the cup is turned back to the yaw it had
  when T1 began (the paper's disturbance: the rotation is undone). A cup that had turned
  less than 20 degrees by then is left alone, and an episode whose hand never let go of
  the cup is not disturbed; neither counts as disturbed.
* ``--subtask T2`` (place the held cup on the saucer): the saucer is pushed away
  from the gripper while the cup is carried to it. T2 runs alone, from the
  simulator's staged start with the cup already in the hand.

Both undo progress the way the demonstrations made it: after T1's undo the handle
is where the demonstrations' turns started, and with the saucer pushed away the
held cup is where an earlier moment of a T2 demonstration had it.

The push is given in the world frame (``--shift-frame world``) or along the
gripper's approach (``--shift-frame approach``: x away from the gripper, y to
its left), which undoes part of the approach without changing which side of the
object the gripper is on.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from afford.bench.common import Settings, check_counts, check_fields
from afford.bench.engine.hooks import Disturbance
from afford.errors import InputError
from afford.files import save_figure
from afford.frames import ALL_REPRESENTATIONS

NAME = "disturbance"
HELP = "move the target object back part-way through a sub-task: progress should drop and recover"


@dataclass(frozen=True)
class DisturbanceConfig:
    """The same cells with and without ``disturbance`` (default: T1's, the cup turned back)."""

    disturbance: Disturbance = field(default_factory=Disturbance.default)
    repr: str = "oriented"
    demos: int = 10  # demonstrations per sub-task
    settings: Settings = field(default_factory=Settings)
    # seconds the disturbed sub-task may run, in both cells (None: its spec's time limit):
    # redoing what the disturbance undid takes longer than one attempt
    time_limit: float | None = None
    # every k-th demonstration of the disturbed sub-task shows a redo (Cell.redo_every); 0: none
    redo_every: int = 0

    def __post_init__(self):
        check_fields(self, repr=(ALL_REPRESENTATIONS, "representation"))
        check_counts(demos=self.demos)
        if self.redo_every:
            from afford.sim import check_redoes

            check_counts(redo_every=self.redo_every)
            try:
                check_redoes(self.disturbance.subtask)
            except ValueError as exc:
                raise InputError(f"--redo-every: {exc}") from None
        if self.time_limit is not None and not (math.isfinite(self.time_limit) and self.time_limit > 0):
            raise InputError(f"a time limit is a number of seconds > 0, got {self.time_limit}")


def _after(trace, subtask, start, lo, hi):
    return [p for t, s, p in trace if s == subtask and lo <= t - start < hi]


def progress_dropped(trace, at_s: float, subtask: str = "T1", start: float = 0.0,
                     window: float = 2.0, drop: float = 0.1) -> bool:
    """Did ``subtask``'s predicted progress fall ``drop`` below its last value before the
    disturbance (``at_s`` after the sub-task's ``start``) within ``window`` s after it?

    Measured against the value at the push, not a mean over the second before: progress
    rises steeply there, and a mean would hide a drop back to where it stood a second ago.
    """
    before = _after(trace, subtask, start, -np.inf, at_s)
    after = _after(trace, subtask, start, at_s, at_s + window)
    return bool(before and after and min(after) <= before[-1] - drop)


def progress_change(trace, plain_trace, at_s: float, subtask: str = "T1", start: float = 0.0,
                    window: float = 2.0) -> float | None:
    """Mean ``subtask`` progress in the ``window`` s after the disturbance minus the same
    seed's undisturbed run over the same times (negative: the disturbance lowered progress).

    Both runs are identical up to the disturbance (same seed, same sampling noise), so this
    pairs out the episode-to-episode spread that an absolute drop detector has to fight.
    """
    a = _after(trace, subtask, start, at_s, at_s + window)
    b = _after(plain_trace, subtask, start, at_s, at_s + window)
    return float(np.mean(a) - np.mean(b)) if a and b else None


def subtask_start(outcome: dict, tasks, subtask: str) -> float | None:
    """When ``subtask`` began in an episode: 0 for the first, else the previous one's switch."""
    i = list(tasks).index(subtask)
    return 0.0 if i == 0 else outcome["switch_times"].get(tasks[i - 1])


@dataclass
class Curve:
    """One disturbed episode's progress and its undisturbed twin's: (times, progress) each,
    time counted from the moment the object was moved."""

    disturbed: tuple[list[float], list[float]]
    plain: tuple[list[float], list[float]]
    success: bool  # the disturbed sub-task still succeeded
    dropped: bool


def _relative(trace, subtask, start):
    steps = [(t - start, p) for t, s, p in trace if s == subtask]
    return [t for t, _ in steps], [p for _, p in steps]


def plot_disturbance(curves: list[Curve], path: Path, subtask: str, what: str) -> Path:
    """Left: a few episodes beside their undisturbed twins (the paper's figure); right: every
    disturbed episode, green where the sub-task still succeeded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_pairs, ax_all) = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    examples = ([c for c in curves if c.dropped] + [c for c in curves if not c.dropped])[:4]
    for c, color in zip(examples, plt.rcParams["axes.prop_cycle"].by_key()["color"], strict=False):
        ax_pairs.plot(*c.plain, color=color, ls="--", lw=1.0, alpha=0.7)
        ax_pairs.plot(*c.disturbed, color=color, lw=1.6)
    ax_pairs.plot([], [], color="k", lw=1.6, label="disturbed")
    ax_pairs.plot([], [], color="k", ls="--", lw=1.0, label="same seed, undisturbed")
    ax_pairs.legend(fontsize=8, loc="lower right")
    ax_pairs.set_title(f"{len(examples)} episodes and their undisturbed twins", fontsize=10)
    for c in curves:
        ax_all.plot(*c.disturbed, color="tab:green" if c.success else "tab:red", alpha=0.5, lw=1.0)
    ax_all.set_title(f"all {len(curves)} disturbed episodes (green: {subtask} succeeded)", fontsize=10)
    for ax in (ax_pairs, ax_all):
        ax.axvline(0.0, ls=":", color="grey")
        ax.set_xlabel("time since the disturbance [s]")
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
    ax_pairs.set_ylabel("predicted progress")
    fig.suptitle(f"Self-progress with a disturbance: {what} (dotted line)", fontsize=10)
    return save_figure(fig, path, dpi=110)


@dataclass
class Summary:
    """What the disturbance table counts, over the disturbed cell's episodes paired with the
    undisturbed cell's episode of the same seed."""

    reached: int = 0  # the object was moved while the sub-task ran
    dropped: int = 0  # ... and its progress dropped
    recovered: int = 0  # ... and it still succeeded
    twin_dropped: int = 0  # the undisturbed twin "dropped" at the same moment (ripple alone)
    begun_again: int = 0  # ... the runner began a sub-task again (its restart_drop)
    twin_begun_again: int = 0  # ... and in its undisturbed twin (a restart nothing undid)
    changes: list[float] = field(default_factory=list)  # progress vs the twin, per reached episode
    curves: list[Curve] = field(default_factory=list)


def summarise(rec_plain: dict, rec_dist: dict, disturbance: Disturbance, tasks) -> Summary:
    """Pair each disturbed episode with its undisturbed twin (same seed) and count.

    An episode counts as disturbed where the hook moved the object (its ``disturbed_at``);
    progress is compared from that moment on, in both twins. The two cells ran the same
    seeds in the same order; a seed mismatch is an error, not a silent mis-pairing."""
    sub = disturbance.subtask
    out = Summary()
    seeds = ([o["seed"] for o in rec_plain["outcomes"]], [o["seed"] for o in rec_dist["outcomes"]])
    if seeds[0] != seeds[1]:
        raise ValueError(f"disturbed and undisturbed cells ran different seeds: {seeds[1]} vs {seeds[0]}")
    for o, twin, trace, plain_trace in zip(rec_dist["outcomes"], rec_plain["outcomes"], rec_dist.get("progress", []),
                                           rec_plain.get("progress", []), strict=True):
        start = subtask_start(o, tasks, sub)
        if start is None or o.get("disturbed_at") is None:
            continue  # the object was never moved
        at = o["disturbed_at"] - start
        out.reached += 1
        out.begun_again += o.get("restarts", 0) > 0  # records from before restarts have none
        out.twin_begun_again += twin.get("restarts", 0) > 0
        ok = o["outcomes"].get(sub) == "success"
        fell = progress_dropped(trace, at, sub, start)
        out.dropped += fell
        out.recovered += fell and ok
        out.twin_dropped += progress_dropped(plain_trace, at, sub, start)  # how often it happens anyway
        change = progress_change(trace, plain_trace, at, sub, start)
        if change is not None:
            out.changes.append(change)
        out.curves.append(Curve(_relative(trace, sub, start + at), _relative(plain_trace, sub, start + at), ok,
                                fell))
    return out


def cells(config: DisturbanceConfig) -> list:
    """The cells ``run(config)`` evaluates: undisturbed, then disturbed (progress kept)."""
    from afford.bench.engine.cells import Cell

    settings, disturbance = config.settings, config.disturbance
    opts = settings.cell_options()
    limits = () if config.time_limit is None else ((disturbance.subtask, config.time_limit),)
    return [Cell(disturbance.target.tasks, config.repr, config.demos, "ind", settings.episodes, keep_steps=True,
                 disturbance=d, time_limits=limits, redo_every=config.redo_every, **opts)
            for d in (None, disturbance)]


def run(config: DisturbanceConfig) -> Path:
    from afford.bench.common import check_output, rate
    from afford.bench.engine.results import ResultTable
    from afford.bench.engine.stats import format_rate

    t0 = time.time()
    settings, disturbance = config.settings, config.disturbance
    check_output(settings.out, settings.allow_dirty)
    sub, at, (dx, dy), turn, frame = (disturbance.subtask, disturbance.at_s, disturbance.shift,
                                      disturbance.turn_rad, disturbance.frame)
    s = disturbance.target
    tasks = s.tasks
    rec_plain, rec_dist = settings.run_cells(cells(config))
    summary = summarise(rec_plain, rec_dist, disturbance, tasks)
    along = " away from the gripper" if frame == "approach" and dy == 0 else ""
    when = (f"{at:g} s after the hand let go of it" if disturbance.after_release else f"{at:g} s into {sub}")
    if disturbance.after_release and at == 0:
        when = f"once the hand had let go of it in {sub}"
    if disturbance.undo:
        what = f"{s.obj} turned back to its starting yaw {when}"
    else:
        turned = f" and turned {np.degrees(turn):.0f} degrees" if turn else ""
        what = f"{s.obj} moved {np.hypot(dx, dy) * 100:.0f} cm{along}{turned} {when}"
    composite = [f"{'+'.join(tasks)} success"] if len(tasks) > 1 else []
    table = ResultTable(NAME if sub == "T1" else f"{NAME}_{sub}", f"Disturbance during {sub} ({what})",
                        ["Condition", *composite, f"{sub} success", "Disturbed", "Progress dropped",
                         "Recovered", "Begun again", "Progress vs undisturbed"])

    def rates(rec):
        sub_ok = sum(o["outcomes"].get(sub) == "success" for o in rec["outcomes"])
        return [rate(rec)] * bool(composite) + [format_rate(sub_ok, rec["episodes"])]

    n, changes = max(1, summary.reached), summary.changes
    table.rows.append(["undisturbed", *rates(rec_plain), "-", format_rate(summary.twin_dropped, n), "-",
                       format_rate(summary.twin_begun_again, n), "-"])
    change = f"{np.median(changes):+.3f} [{min(changes):+.3f}, {max(changes):+.3f}]" if changes else "-"
    table.rows.append(["disturbed", *rates(rec_dist), f"{summary.reached}/{rec_dist['episodes']}",
                       format_rate(summary.dropped, n),
                       format_rate(summary.recovered, summary.dropped) if summary.dropped else "-",
                       format_rate(summary.begun_again, n), change])
    moved = (f"the hand let go of the {s.obj} it had turned at least 20 degrees (gripper opened after "
             f"closing, 2 cm over the rim) and the {s.obj} was turned back" if disturbance.after_release
             else f"{sub} was still running {at:g} s after it began and the {s.obj} was moved")
    table.notes.append(f"Disturbed: episodes in which {moved}. "
                       f"Progress dropped: {sub}'s predicted progress fell 0.1 or more below its last value "
                       "before the disturbance within 2 s after it; the undisturbed row applies the same test "
                       "to each disturbed episode's undisturbed twin, at the same moment (how often the "
                       "chunk-to-chunk ripple alone looks like a drop). Recovered: of the drops, how many "
                       f"still finished {sub} successfully. Begun again: how many the runner began again "
                       "from the homed arm because the progress fell its sub-task's restart_drop below its "
                       "peak (docs/compose.md, \"Beginning again\"); the undisturbed row: their twins. "
                       "Progress vs undisturbed: mean progress over those "
                       "2 s minus the twin's (median [min, max] over episodes; the two runs are identical "
                       "until the disturbance).")
    if config.time_limit is not None:
        table.notes.append(f"{sub} may run {config.time_limit:g} s in both rows, instead of its spec's time limit.")
    if config.redo_every:
        table.notes.append(f"One in {config.redo_every} of {sub}'s demonstrations shows a redo (the object turned "
                           "back where the disturbance strikes, the demonstrator doing it again; "
                           "`afford collect --redo-every`).")
    if tasks == (sub,) and sub != "T1":
        table.notes.append(f"{sub} runs alone: the simulator stages its start with the scripted demonstrator "
                           "(the cup already in the hand), as Table 1's single sub-task rows do.")
    table.notes.append("Paper (real robot): progress 'immediately decreases as the task is partially reset and "
                       "gradually increases as the robot proceeds'; no success rate is reported.")
    if summary.curves:
        png = plot_disturbance(summary.curves, Path(settings.out) / f"{table.name}.png", sub, what)
        table.plots.append(png.name)
    return table.write(Path(settings.out), time.time() - t0, [rec_plain, rec_dist],
                       allow_dirty=settings.allow_dirty)
