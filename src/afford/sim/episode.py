"""``TeaWorld``: episodes in the tea world (gymnasium-style reset/step).

The episode owns what the physics does not: the layout and seeds, ``reset`` with the
start condition of the first sub-task (staged through the one rollout loop,
``afford.sim.rollout``), sub-task starts, the log of failure events and each
sub-task's outcome. The scene itself is a :class:`afford.sim.world.TeaPhysics`
(``env.physics``); its public interface (``render``, ``camera_info``,
``marker_layout``, ``move_base``, ``site_pose``, ``held``, ``tea_in_cup_ml``, ...)
is read through the episode too.
"""

from __future__ import annotations

import numpy as np

from afford.panda import dh_forward_kinematics
from afford.sim.catalog import CONTROL_DT, EVENT_NAMES, EVENT_OUTCOME, LAYOUTS
from afford.sim.layouts import (
    demo_fraction,
    home_q,
    sample_layout,
    spread_yaw,
)
from afford.sim.rollout import run_subtask
from afford.sim.scene import PHYSICS_DT
from afford.sim.subtasks import SUBTASKS, check_tasks, make_demonstrator
from afford.sim.world import Observation, TeaPhysics

STAGING_ATTEMPTS = 4  # layouts drawn from an episode's seed before reset gives up


class StagingError(RuntimeError):
    """``TeaWorld.reset`` drew ``attempts`` layouts from ``seed`` and reached the start
    condition of ``task`` on none: the simulator's warm-up failed, not a policy under test."""

    def __init__(self, task: str, layout: str, seed: int, attempts: int = STAGING_ATTEMPTS):
        super().__init__(f"could not reach the start condition of {task} on layout {layout!r} "
                         f"(seed {seed}) in {attempts} draws")
        self.task, self.layout, self.seed, self.attempts = task, layout, seed, attempts

    def __reduce__(self):  # pickles through a process pool with its fields
        return type(self), (self.task, self.layout, self.seed, self.attempts)
HOMING_SPEED = 0.6  # rad/s: the fastest joint of a homing move at its peak (Franka: 2.2-2.6)
HOMING_SETTLE_TICKS = 5  # ticks the homed pose is held before the sub-task begins


class TeaWorld:
    """Episodes of the tea-serving world. See ``docs/sim.md`` for the full interface."""

    def __init__(self, layout: str = "ind", cup: int = 0, teapot: int = 0,
                 mobile_base: bool = False, seed: int | None = None, markers: bool = True,
                 robot_xml: str | None = None, image_size: tuple = (240, 320),
                 physics_dt: float = PHYSICS_DT):
        if layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
        self.layout = layout
        self.physics = TeaPhysics(cup=cup, teapot=teapot, mobile_base=mobile_base,
                                  markers=markers, robot_xml=robot_xml, image_size=image_size,
                                  physics_dt=physics_dt)
        self._seed_seq = np.random.SeedSequence(seed)
        self.seed: int | None = None
        self.tasks: tuple = ()
        self.current_task = ""
        self._started = False
        self._clear_log()

    def __getattr__(self, name: str):
        # the physics' public interface; private names stay private
        if name.startswith("_") or name == "physics":
            raise AttributeError(name)
        return getattr(self.physics, name)

    def __setattr__(self, name: str, value):
        # a physics attribute set here would only hide the physics' own, silently
        physics = self.__dict__.get("physics")
        if physics is not None and name not in self.__dict__ and hasattr(physics, name):
            raise AttributeError(f"{name!r} is the physics' state: set env.physics.{name}")
        object.__setattr__(self, name, value)

    def _clear_log(self):
        self._events = {e: [] for e in EVENT_NAMES}  # event -> ticks at which it was flagged
        self._task_start = {}  # sub-task -> tick at which it began

    # ------------------------------------------------------------------ reset
    def reset(self, seed: int | None = None, tasks=("T1",), render: bool = False,
              demo: int | None = None) -> Observation:
        """A new episode of ``tasks`` from ``seed`` (same seed, same episode). ``demo = k``
        says this is the k-th demonstration of a recording: where the first sub-task names
        a ``spread_yaw`` object (T3's teapot), that object's yaw is set at
        ``layouts.demo_fraction(k)`` of the circle, so the recording's starts cover it
        evenly; everything else is the seed's."""
        tasks = check_tasks(tasks)
        spread = SUBTASKS[tasks[0]].spread_yaw if demo is not None else None
        if seed is None:
            seed = int(self._seed_seq.spawn(1)[0].generate_state(1)[0])
        elif not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative int or None, got {seed!r}")
        self.seed = int(seed)
        rng = np.random.default_rng(self.seed)
        self.tasks = tasks
        for _attempt in range(STAGING_ATTEMPTS):
            sample = sample_layout(self.layout, rng, self.physics.mobile_base)
            if spread is not None:
                sample = spread_yaw(sample, spread, demo_fraction(demo))
            # the homed start, facing the first object (as the authors' robot does before
            # every episode); later sub-tasks of a composite start where the last one ended
            self.q0 = home_q(sample, SUBTASKS[tasks[0]].home_object)
            if self._stage(tasks[0], sample, rng):
                self.begin_subtask(tasks[0])
                return self.observe(render)
        raise StagingError(tasks[0], self.layout, self.seed)

    def _stage(self, task: str, sample, rng: np.random.Generator) -> bool:
        """Bring the world to the start condition of ``task``; False if a warm-up failed.

        Resting prerequisites are staged by placing objects where earlier sub-tasks
        leave them (each earlier sub-task's ``stage_done``: the cup on the saucer, the
        teapot on its spot, tea in the cup; the cup's and the teapot's handles turned as
        T1 and T3 leave them); held
        prerequisites are produced by running the earlier sub-tasks' demonstrators
        through the one rollout loop (``SubTask.warmup``), with the ticks then discarded. If
        such a warm-up fails (a start the demonstrator cannot work from, e.g. a
        ``start_noise`` pose it cannot turn the cup from), ``reset`` draws the next
        layout from the seed's stream: the episode stays a pure function of the seed.
        """
        order = tuple(SUBTASKS)
        phys = self.physics
        phys.reset_scene(sample, self.q0)
        self._clear_log()
        for done in order[:order.index(task)]:  # e.g. T1+T2 done: the cup upright on the saucer
            if SUBTASKS[done].stage_done is not None:
                SUBTASKS[done].stage_done(phys, sample)
        phys.forward()
        sub = np.random.default_rng(rng.integers(2**63))
        for w in SUBTASKS[task].warmup:
            self.begin_subtask(w)
            if not run_subtask(self, w, make_demonstrator(w, rng=sub), self.observe()).success:
                return False
        phys.restart_clock()
        self._clear_log()
        return True

    # ------------------------------------------------------------------ homing
    def home_q(self, task: str) -> np.ndarray:
        """The joints ``task``'s demonstrations begin from on this layout: the homed arm
        facing its object (``SubTask.home_object``), with the layout's joint spread."""
        if task not in SUBTASKS:
            raise ValueError(f"unknown sub-task {task!r}; expected one of {tuple(SUBTASKS)}")
        return home_q(self.physics.layout_sample, SUBTASKS[task].home_object)

    def homing_path(self, task: str, peak_speed: float = HOMING_SPEED) -> list[np.ndarray]:
        """Base-frame TCP targets, one a tick, from the arm's joints now to ``home_q(task)``.

        A minimum-jerk path in joint space (no joint faster than ``peak_speed`` rad/s),
        seen through forward kinematics so the Cartesian controller tracks it, then
        ``HOMING_SETTLE_TICKS`` at the homed pose; empty if the arm is there already.
        """
        q0 = self.observe().q.copy()
        dq = self.home_q(task) - q0
        reach = float(np.abs(dq).max())
        if reach < 1e-3:
            return []
        ticks = int(np.ceil(1.875 * reach / peak_speed / CONTROL_DT))  # min-jerk peak: 1.875 x mean
        path = []
        for k in range(1, ticks + HOMING_SETTLE_TICKS + 1):
            s = min(1.0, k / ticks)
            path.append(dh_forward_kinematics(q0 + (10 * s**3 - 15 * s**4 + 6 * s**5) * dq))
        return path

    # ------------------------------------------------------------------ sub-tasks
    def begin_subtask(self, name: str):
        """Mark the start of sub-task ``name`` (events are attributed from here on)."""
        if name not in SUBTASKS:
            raise ValueError(f"unknown sub-task {name!r}; expected one of {tuple(SUBTASKS)}")
        self.current_task = name
        self._task_start[name] = self.physics.tick
        self.note_start(name)
        self._started = True

    def note_start(self, name: str) -> None:
        """Note, from the world as it is now, the direction sub-task ``name``'s predicate
        measures its turn from (its ``SubTask.note_start``, T1's and T3's): called by
        :meth:`begin_subtask`, and by ``SimRobot.home`` once a ``home_first`` sub-task's
        arm is homed."""
        s = SUBTASKS.get(name)
        if s is not None and s.note_start is not None:
            s.note_start(self.physics)

    def subtask_start_time(self, name: str) -> float | None:
        """Seconds from reset at which sub-task ``name`` began, or None if it has not."""
        tick = self._task_start.get(name)
        return None if tick is None else tick * CONTROL_DT

    def subtask_success(self, name: str) -> bool:
        """Whether sub-task ``name``'s success predicate (``SubTask.success``) holds in the
        current state."""
        if name not in SUBTASKS:
            raise ValueError(f"unknown sub-task {name!r}; expected one of {tuple(SUBTASKS)}")
        return bool(SUBTASKS[name].success(self.physics))

    def outcome(self, name: str) -> str:
        """The first failure event since ``name`` began (joint limit, drop, knock-over,
        table collision: a real robot would have faulted or the scene is spoiled, so it
        counts even if the end state looks right); otherwise 'success' if the predicate
        holds now, else 'timeout'."""
        start = self._task_start.get(name, 0)
        first = {}
        for e, ticks in self._events.items():
            later = [t for t in ticks if t > start]
            if later:
                first[e] = later[0]
        if first:
            return EVENT_OUTCOME[min(first, key=first.get)]
        return "success" if self.subtask_success(name) else "timeout"

    def measures(self) -> dict:
        """What an episode report shows of the tea and sugar."""
        p = self.physics
        return {"tea_in_cup_ml": round(p.tea_in_cup_ml, 2),
                "tea_spilled_ml": round(p.tea_spilled_ml, 2),
                "sugar_in_cup": p.sugar_in_cup, "stir_revolutions": p.stir_revolutions}

    # ------------------------------------------------------------------ step
    def observe(self, render: bool = False) -> Observation:
        return self.physics.observe(render, task=self.current_task)

    def step(self, X_WE_target, gripper_cmd, render: bool = False):
        """One 10 Hz control tick; returns ``(obs, info)`` (see docs/sim.md)."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        p = self.physics
        events = p.step(X_WE_target, gripper_cmd)
        for e, on in events.items():
            if on:
                self._events[e].append(p.tick)
        obs = self.observe(render)
        X = np.asarray(X_WE_target, dtype=np.float64)
        info = {
            "events": events,
            "tick": p.tick,
            "held": p.held,
            "tea_in_cup_ml": p.tea_in_cup_ml,
            "tea_spilled_ml": p.tea_spilled_ml,
            "sugar_loaded": p.sugar_loaded,
            "sugar_in_cup": p.sugar_in_cup,
            "stir_revolutions": p.stir_revolutions,
            "tracking_error_m": float(np.linalg.norm(X[:3, 3] - obs.X_WE[:3, 3])),
        }
        return obs, info
