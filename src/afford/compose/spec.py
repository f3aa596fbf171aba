"""Task specs: ordered sub-tasks, each with its policy, target and threshold.

A spec is a TOML file::

    name = "cup_rearrangement"
    representation = "oriented"          # every checkpoint must have been trained so
    rate_hz = 10

    [safety]
    workspace_min = [-0.2, -0.8, -0.05]  # world frame, metres
    workspace_max = [1.0, 0.8, 0.9]
    max_step = 0.05                      # largest target-to-EE distance, metres
    max_turn = 0.35                      # largest target-to-EE rotation, radians
    on_jump = "refuse"                   # or "clamp": move max_step/max_turn toward it

    [[subtask]]
    name = "T1"
    policy = "runs/t1"                   # checkpoint folder, relative to the spec file
    affordance = "cup_handle"
    tool = "ee"
    threshold = 0.9
    time_limit = 40.0                    # seconds (optional)

Paths are resolved relative to the spec file; a ``{runs}`` placeholder in a
policy path is replaced by the ``runs_dir`` argument of :func:`load_spec`, so a
shipped spec can point at wherever the user trained.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

from afford.frames import ALL_REPRESENTATIONS


@dataclass(frozen=True)
class SubTaskStep:
    name: str
    policy: Path
    affordance: str
    tool: str
    threshold: float
    time_limit: float = 60.0
    debounce: int = 1  # consecutive executed steps above threshold before switching


@dataclass(frozen=True)
class SafetyLimits:
    workspace_min: np.ndarray = field(default_factory=lambda: np.array([-1.5, -1.5, -0.05]))
    workspace_max: np.ndarray = field(default_factory=lambda: np.array([1.5, 1.5, 1.5]))
    max_step: float = 0.05  # metres; the scripted demonstrations never exceed 0.035
    max_turn: float = 0.35  # radians between target and EE orientation (demonstrations: <= 0.18)
    max_refusals: int = 20  # consecutive refused actions before the run is stopped
    # What a target beyond max_step/max_turn gets: "refuse" (hold, re-plan) or "clamp"
    # (move at most max_step/max_turn toward it, like LeRobot's max_relative_target).
    on_jump: str = "refuse"


ON_JUMP = ("refuse", "clamp")


@dataclass(frozen=True)
class TaskSpec:
    name: str
    subtasks: tuple[SubTaskStep, ...]
    representation: str = "oriented"
    rate_hz: float = 10.0
    safety: SafetyLimits = field(default_factory=SafetyLimits)
    source: Path | None = None

    @property
    def subtask_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.subtasks)

    def validate_frames(self, affordances, tools) -> None:
        """Raise if a sub-task names an affordance or tool the robot does not provide."""
        for step in self.subtasks:
            if step.affordance not in affordances:
                raise ValueError(
                    f"{self._where()}sub-task {step.name!r}: unknown affordance {step.affordance!r}; "
                    f"known: {sorted(affordances)}"
                )
            if step.tool not in tools:
                raise ValueError(
                    f"{self._where()}sub-task {step.name!r}: unknown tool {step.tool!r}; known: {sorted(tools)}"
                )

    def _where(self) -> str:
        return f"{self.source}: " if self.source else ""


def _vector3(value, what: str, where: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{where}{what} must be three finite numbers, got {value!r}")
    return arr


def spec_from_dict(data: dict, source: Path | None = None, runs_dir: Path | None = None) -> TaskSpec:
    where = f"{source}: " if source else ""
    base = source.parent if source else Path.cwd()
    rep = data.get("representation", "oriented")
    if rep not in ALL_REPRESENTATIONS:
        raise ValueError(f"{where}unknown representation {rep!r}; choose one of {ALL_REPRESENTATIONS}")
    raw_steps = data.get("subtask")
    if not raw_steps or not isinstance(raw_steps, list):
        raise ValueError(f"{where}a spec needs at least one [[subtask]] table")
    steps = []
    for i, raw in enumerate(raw_steps):
        missing = [k for k in ("name", "policy", "affordance", "tool", "threshold") if k not in raw]
        if missing:
            raise ValueError(f"{where}subtask #{i + 1} is missing {', '.join(missing)}")
        unknown = set(raw) - {"name", "policy", "affordance", "tool", "threshold", "time_limit", "debounce"}
        if unknown:
            raise ValueError(f"{where}subtask {raw['name']!r} has unknown keys {sorted(unknown)}")
        threshold = float(raw["threshold"])
        if not 0.0 < threshold <= 1.0:
            raise ValueError(f"{where}subtask {raw['name']!r}: threshold must be in (0, 1], got {threshold}")
        policy = str(raw["policy"])
        if "{runs}" in policy:  # relative to runs_dir (or ./runs), not to the spec file
            policy_path = Path(policy.replace("{runs}", str(runs_dir if runs_dir is not None else "runs")))
        else:
            policy_path = Path(policy) if Path(policy).is_absolute() else base / policy
        time_limit = float(raw.get("time_limit", 60.0))
        debounce = int(raw.get("debounce", 1))
        if time_limit <= 0 or debounce < 1:
            raise ValueError(f"{where}subtask {raw['name']!r}: time_limit must be > 0 and debounce >= 1")
        steps.append(
            SubTaskStep(
                name=str(raw["name"]),
                policy=policy_path,
                affordance=str(raw["affordance"]),
                tool=str(raw["tool"]),
                threshold=threshold,
                time_limit=time_limit,
                debounce=debounce,
            )
        )
    names = [s.name for s in steps]
    if len(set(names)) != len(names):
        raise ValueError(f"{where}sub-task names repeat: {names}")
    raw_safety = data.get("safety", {})
    defaults = SafetyLimits()
    safety = SafetyLimits(
        workspace_min=_vector3(raw_safety.get("workspace_min", defaults.workspace_min), "workspace_min", where),
        workspace_max=_vector3(raw_safety.get("workspace_max", defaults.workspace_max), "workspace_max", where),
        max_step=float(raw_safety.get("max_step", defaults.max_step)),
        max_turn=float(raw_safety.get("max_turn", defaults.max_turn)),
        max_refusals=int(raw_safety.get("max_refusals", defaults.max_refusals)),
        on_jump=str(raw_safety.get("on_jump", defaults.on_jump)),
    )
    if safety.on_jump not in ON_JUMP:
        raise ValueError(f"{where}safety.on_jump must be one of {ON_JUMP}, got {safety.on_jump!r}")
    if np.any(safety.workspace_min >= safety.workspace_max):
        raise ValueError(f"{where}workspace_min must be below workspace_max in every axis")
    rate = float(data.get("rate_hz", 10.0))
    if rate <= 0:
        raise ValueError(f"{where}rate_hz must be positive, got {rate}")
    return TaskSpec(
        name=str(data.get("name", source.stem if source else "task")),
        subtasks=tuple(steps),
        representation=rep,
        rate_hz=rate,
        safety=safety,
        source=source,
    )


def load_spec(path, runs_dir=None, check_checkpoints: bool = True) -> TaskSpec:
    """Read and validate a TOML spec.

    With ``check_checkpoints`` every sub-task's checkpoint must exist and have
    been trained for the spec's representation (only its JSON config is read).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"task spec not found: {path}")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML: {exc}") from exc
    spec = spec_from_dict(data, source=path, runs_dir=Path(runs_dir) if runs_dir else None)
    if check_checkpoints:
        from afford.policy.checkpoint import read_config, resolve_checkpoint

        for step in spec.subtasks:
            config = read_config(resolve_checkpoint(step.policy))
            rep = config.get("representation")
            if rep != spec.representation:
                raise ValueError(
                    f"{path}: sub-task {step.name!r}: checkpoint {step.policy} was trained for "
                    f"representation {rep!r}, but the spec runs {spec.representation!r}"
                )
    return spec


def builtin_spec_path(name: str) -> Path:
    """Path of a spec shipped with afford (``cup_rearrangement``, ``serve_tea``, ...)."""
    root = Path(__file__).resolve().parent.parent / "specs"
    path = root / f"{name}.toml"
    if not path.is_file():
        known = sorted(p.stem for p in root.glob("*.toml"))
        raise ValueError(f"no built-in spec {name!r}; built-in specs: {known}")
    return path
