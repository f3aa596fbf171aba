"""What one sub-task is: :class:`SubTask`, the value each module of this package defines,
and :class:`Composite`, a named run of consecutive sub-tasks. Numbers and callables
only; nothing here loads MuJoCo."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType


def _frozen(d) -> Mapping:
    return MappingProxyType(dict(d or {}))


@dataclass(frozen=True)
class SubTask:
    """One sub-task, whole: what a spec, the simulator, the demonstrator, the data recipe
    and the benches need to know of it (docs/sim.md, "Adding a sub-task")."""

    name: str
    description: str
    label: str  # the benches' row label: "(T1) <label>"
    # What a person would be told to do, in plain language: the task string its recorded
    # episodes carry (LeRobot's ``task``, what a language-conditioned policy reads).
    instruction: str
    affordance: str  # key of Observation.affordances the sub-task acts on
    tool: str  # key of Observation.tools
    target_object: str
    max_steps: int  # 10 Hz ticks a policy gets before the attempt counts as a timeout
    # The progress threshold that switches to the next sub-task in a composition: the one
    # default every spec, ``evaluation.make_spec`` and bench reads. Derived from the
    # demonstrations (``afford sim thresholds``, afford.sim.thresholds); a spec's own
    # ``threshold`` or a bench's ``--threshold`` overrides it.
    threshold: float
    # the object the homed arm faces at its start: its target, or the object of the
    # sub-task whose demonstration stages it (T2 starts from T1's grasp, and so on)
    home_object: str
    # Held prerequisites: its demonstrations (and its start when run alone) begin where
    # these sub-tasks' demonstrations leave the arm, holding what they grasped.
    warmup: tuple = ()
    # open/close changes the runner lets through (its gripper latch): as many as the
    # demonstrations make (T1 pinches the cup's wall to turn it, lets go, grasps the handle)
    gripper_changes: int = 1
    # Predicted progress falling this far below its peak begins it again from the homed arm
    # (the spec's ``restart_drop``, afford.compose.runner): only a sub-task whose
    # demonstrations begin there (``homed_start``); 0: never. Measured on T1's disturbance
    # (docs/compose.md, "Beginning again"): undisturbed episodes fell at most 0.10 below their
    # peaks, turned-back cups 0.22-0.46.
    restart_drop: float = 0.0
    # Whether the runner maps its hand actions through the demonstrations' grasp of a held
    # tool (docs/compose.md, "Tool retargeting"): on for both tools; it carries the pour
    # (T4) to unseen teapots and the stir (T7) through the learned T6's grasp of the spoon.
    retarget_tool: bool = True
    # Whether the runner treats the affordance as round about its z axis (docs/compose.md,
    # "Round affordances"): the cup's centre for the pour and the stir, which do not care
    # where the handle points; earlier sub-tasks leave it turned 5-25 deg from where the
    # staged demonstrations had it. The saucer's demonstrations already span every yaw.
    symmetric_affordance: bool = False
    # The object whose yaw a recording of the sub-task spreads over its demonstrations
    # (afford.sim.layouts.spread_yaw), as a person showing the task would, instead of n
    # independent draws that leave wide gaps (T3's ten seeds turned the teapot only from
    # -117 to +142 deg, and the learned T3 failed most starts beyond that; docs/policy.md).
    spread_yaw: str | None = None
    # Where a redo demonstration (``afford collect --redo-every``, sim.demos.RedoDemonstrator)
    # turns the object back to its starting yaw: (object, phase of the plan just reached);
    # None: the sub-task has no redo
    redo_at: tuple | None = None
    # Where a slip demonstration (``afford collect --slip``, sim.demos.SlipDemonstrator)
    # turns the object about its axis as the hand takes it: (object, phase of the plan just
    # reached); None: the sub-task has no slip
    slip_at: tuple | None = None
    # Data-recipe fields (afford.data.DataRecipe) it trains with by default, beneath what
    # a caller sets: its measured departures from the defaults (docs/policy.md).
    data: Mapping = field(default_factory=dict)
    # Its training runs the preset's epochs times this (a caller's explicit epochs stand as
    # given): a sub-task whose short demonstrations cut few windows gets few optimiser steps
    # an epoch (docs/policy.md, "Epochs a sub-task trains").
    epochs_scale: float = 1.0
    # The training preset (afford.policy.config.PRESETS) it takes where the caller names
    # none (a named one stands as given); None: the default preset. Its measured departure
    # from the default (docs/policy.md, "Presets").
    preset: str | None = None
    # Comments the shipped specs carry on its lines: {"name": ..., "time_limit": ...}.
    spec_notes: Mapping = field(default_factory=dict)
    success: Callable | None = None  # success(TeaPhysics) -> bool: the simulator's predicate
    plan: Callable | None = None  # plan(obs, rng, ctx) -> [Phase]: the scripted demonstrator
    # note_start(TeaPhysics): remember what the predicate measures against from the start
    note_start: Callable | None = None
    # stage_done(TeaPhysics, layout sample): put the world where the sub-task leaves it at
    # rest (the cup on the saucer), for the staged start of a later sub-task
    stage_done: Callable | None = None

    def __post_init__(self):
        object.__setattr__(self, "warmup", tuple(self.warmup))
        object.__setattr__(self, "data", _frozen(self.data))
        object.__setattr__(self, "spec_notes", _frozen(self.spec_notes))
        if not isinstance(self.instruction, str) or not self.instruction.strip():
            raise ValueError(f"sub-task {self.name}: instruction must be a non-empty sentence, got {self.instruction!r}")
        if not 0.0 < float(self.threshold) <= 1.0:
            raise ValueError(f"sub-task {self.name}: threshold must be in (0, 1], got {self.threshold!r}")
        if isinstance(self.epochs_scale, bool) or not isinstance(self.epochs_scale, (int, float)) \
                or not self.epochs_scale > 0:
            raise ValueError(f"sub-task {self.name}: epochs_scale must be a positive number, got {self.epochs_scale!r}")
        if self.preset is not None and (not isinstance(self.preset, str) or not self.preset.strip()):
            raise ValueError(f"sub-task {self.name}: preset must be a preset's name or None, got {self.preset!r}")
        if self.slip_at is not None and len(self.slip_at) != 2:
            raise ValueError(f"sub-task {self.name}: slip_at must be (object, phase), got {self.slip_at!r}")
        if not 0.0 <= float(self.restart_drop) < 1.0 or (self.restart_drop and self.warmup):
            raise ValueError(f"sub-task {self.name}: restart_drop must be in [0, 1) and needs a homed start "
                             f"(no warmup), got {self.restart_drop!r} with warmup {self.warmup}")
        if not isinstance(self.max_steps, int) or self.max_steps < 1:
            raise ValueError(f"sub-task {self.name}: max_steps must be a positive int, got {self.max_steps!r}")

    @property
    def homed_start(self) -> bool:
        """Whether its demonstrations begin at the homed arm with an empty hand (T1, T3,
        T6): in a composite the runner homes the arm before it (``home_first``)."""
        return not self.warmup


@dataclass(frozen=True)
class Composite:
    """A named task of consecutive sub-tasks (a shipped spec and a Table 1 row)."""

    name: str
    tag: str  # how its rows and spec name the sub-tasks: "T1+T2", "T1..T7"
    label: str  # "cup rearrangement"
    summary: str  # what it does, the first line of its shipped spec
    tasks: tuple

    def __post_init__(self):
        object.__setattr__(self, "tasks", tuple(self.tasks))
