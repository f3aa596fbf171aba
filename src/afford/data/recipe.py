"""The data recipe: how recorded demonstrations become training windows.

One typed value, :class:`DataRecipe`, holds every choice that changes the windows a
policy learns from (noisy copies, their sigma, temporal subsampling, observation
history, chunk length, executed steps, the position margin of the normaliser, whether
the policy also sees its own progress). It
lives inside the training config (``TrainConfig.data``), so it is written into every
checkpoint, enters the windows' data hash and is compared field by field when a run
resumes. Its defaults are the only defaults: ``afford train``, ``afford demo``, the
benches and :func:`afford.data.load_training_windows` all read them from here, and so
are the measured departures of single sub-tasks, each in its own module's ``data``
(``afford.sim.subtasks``: T7 sees its progress; T3's and T7's copies are noisy by
:data:`CONTACT_NOISE_SIGMA`, the scale of their contacts), which ``afford train --task``
and the benches apply beneath what a caller sets. The data layer knows no sub-task.

Default ``noise_copies = 5`` (sigma 0.01 m / rad on the observed poses): what the
authors' code does, and what every result reported in the README used before T3 and T7
took 3 mm. Measured on T1 with the ``cpu`` preset (10 demos, 10 ind episodes): 3/10
grasps without the copies, 7/10 with them (docs/bench.md).

Imports only the frames' constants (numpy), so the command line can show these
defaults without importing the data stack.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import asdict, dataclass

from afford.frames.representations import ACTION_EXECUTE, ACTION_HORIZON, OBS_HISTORY

NOISE_COPIES = 5
NOISE_SIGMA = 0.01
POSITION_MARGIN = 0.2  # afford.data.normalize.DEFAULT_POSITION_MARGIN
PROGRESS_NOISE = 0.05


# Copy noise at the scale of a contact (docs/policy.md, "Copies noisy at the scale of the
# contact"): T7's stir draws a 10-12 mm circle and T3's open fingers drag a 1 cm bar; the
# default 1 cm of copy noise on the hand (or tool) and on the target hid where the scoop was
# on the circle and whether the fingers straddled the bar; 3 mm does not. The sub-tasks
# that use it say so in their ``data`` (afford.sim.subtasks).
CONTACT_NOISE_SIGMA = 0.003


@dataclass(frozen=True)
class DataRecipe:
    """How windows are cut from demonstrations (see the module doc)."""

    noise_copies: int = NOISE_COPIES  # noisy copies of each demonstration, besides the clean one
    noise_sigma: float = NOISE_SIGMA  # metres / radians of the copies' pose noise
    subsample: int = 1  # keep every k-th step (each phase becomes its own sequence)
    obs_horizon: int = OBS_HISTORY  # observations the policy is conditioned on
    action_horizon: int = ACTION_HORIZON  # actions predicted per chunk
    action_execute: int = ACTION_EXECUTE  # actions executed per chunk
    position_margin: float = POSITION_MARGIN  # normaliser room around the demonstrated positions
    # Condition the policy on its own progress too: each observed step carries its progress
    # label (at run time, what the policy predicted for it), noisy copies with Gaussian noise
    # of ``progress_noise`` on it, so the state can correct a drifting estimate.
    progress_input: bool = False
    progress_noise: float = PROGRESS_NOISE
    # Windows past Diffusion Policy's last start (``action_execute - 1`` padded steps): each
    # observes a later step of the demonstration's end, up to its last, with a chunk that
    # holds the final pose at progress 1, so the finished state is one the policy has seen.
    end_windows: int = 0

    def __post_init__(self):
        for name, lo in (("noise_copies", 0), ("subsample", 1), ("obs_horizon", 1),
                         ("action_horizon", 1), ("action_execute", 1), ("end_windows", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < lo:
                raise ValueError(f"data {name} must be an integer >= {lo}, got {value!r}")
        if not isinstance(self.progress_input, bool):
            raise ValueError(f"data progress_input must be true or false, got {self.progress_input!r}")
        for name in ("noise_sigma", "position_margin", "progress_noise"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or value < 0:
                raise ValueError(f"data {name} must be a number >= 0, got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.obs_horizon > self.action_horizon:
            raise ValueError(f"data obs_horizon ({self.obs_horizon}) must not exceed action_horizon "
                             f"({self.action_horizon})")
        if self.action_execute > self.action_horizon - self.obs_horizon + 1:
            raise ValueError(
                f"data action_execute ({self.action_execute}) does not fit action_horizon "
                f"({self.action_horizon}) after obs_horizon ({self.obs_horizon})")
        if self.end_windows > self.max_end_windows:
            raise ValueError(
                f"data end_windows ({self.end_windows}) runs past the demonstration's last step: at "
                f"most {self.max_end_windows} with action_horizon {self.action_horizon}, "
                f"action_execute {self.action_execute} and obs_horizon {self.obs_horizon}")

    @property
    def max_end_windows(self) -> int:
        """The ``end_windows`` whose last window observes the demonstration's last step."""
        return self.action_horizon - self.action_execute - self.obs_horizon + 1

    def replace(self, **changes) -> DataRecipe:
        unknown = sorted(set(changes) - {f.name for f in dataclasses.fields(self)})
        if unknown:
            raise ValueError(f"data recipe has no fields {unknown}")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d) -> DataRecipe:
        if not isinstance(d, dict):
            raise ValueError(f"data recipe must be a mapping, got {type(d).__name__}")
        return cls().replace(**d)

    def differences(self, other: DataRecipe) -> list[str]:
        """``"field: mine != other's"`` for every field that differs."""
        a, b = self.to_dict(), other.to_dict()
        return [f"{k} {a[k]!r} != {b[k]!r}" for k in a if a[k] != b[k]]
