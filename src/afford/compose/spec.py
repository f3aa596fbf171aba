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
    on_jump = "clamp"                    # or "refuse": hold and re-plan instead
    gripper_changes = 1                  # gripper open/close changes allowed per sub-task
    relatch_drop = 0.3                   # a progress fall that allows them again (0: never)
    reversal_wait = 1.0                  # a change undoing the last waits this part of the demos' quickest
    progress_rise = 0.05                 # the most the switching progress rises a step (1: any)

    [[subtask]]
    name = "T1"
    policy = "runs/t1"                   # checkpoint folder, relative to the spec file
    affordance = "cup_handle"
    tool = "ee"
    threshold = 0.9
    time_limit = 40.0                    # seconds (optional)
    home_first = false                   # true: Robot.home(name) before it (optional)
    restart_drop = 0.0                   # progress fall below its peak that begins it again (optional)
    retarget_tool = true                 # a held tool goes where the demonstrations' did (optional)
    symmetric_affordance = false         # true: the affordance is round about its z (optional)

Paths are resolved relative to the spec file; a ``{runs}`` placeholder in a
policy path is replaced by the ``runs_dir`` argument of :func:`load_spec`, so a
shipped spec can point at wherever the user trained.
"""

from __future__ import annotations

import math
import numbers
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from afford.errors import InputError, did_you_mean
from afford.files import TOMLDecodeError, loads_toml, read_toml
from afford.frames import ALL_REPRESENTATIONS


class SpecError(InputError):
    """A task spec that cannot be run: the message names the file, the field and the fault."""


@dataclass(frozen=True)
class SubTaskStep:
    name: str
    policy: Path
    affordance: str
    tool: str
    threshold: float
    time_limit: float = 60.0
    debounce: int = 1  # consecutive executed steps above threshold before switching
    # Gripper open/close changes the runner lets through in this sub-task (the command is
    # binarised at 0.5 and latched, as the authors do); None: the spec's [safety] value.
    gripper_changes: int | None = None
    # Bring the arm to its homed pose (``Robot.home``) before this sub-task, where its
    # demonstrations began, instead of starting where the previous sub-task ended.
    home_first: bool = False
    # Predicted progress falling this far below its peak says the sub-task was undone (a
    # person turned the cup back): the runner opens the hand, lifts it, homes the arm
    # (``Robot.home``) and begins the sub-task again, with its time limit again, at most
    # ``runner.MAX_RESTARTS`` times. Only for a sub-task whose demonstrations began at the
    # homed arm; 0: never.
    restart_drop: float = 0.0
    # Where the tool is an object in the hand and the checkpoint records the demonstrations'
    # grasp of it, move each hand target so that the tool held now lands where the
    # demonstrations' grasp would have put it (another teapot's spout, a grasp a few mm off).
    retarget_tool: bool = True
    # The affordance is round about its own z axis for this sub-task (a cup's opening, for a
    # pour or a stir): its yaw means nothing, so the runner shows the policy the bearing its
    # demonstrations had (``Policy.affordance_bearing``) whatever way the object was left.
    symmetric_affordance: bool = False


@dataclass(frozen=True)
class SafetyLimits:
    workspace_min: np.ndarray = field(default_factory=lambda: np.array([-1.5, -1.5, -0.05]))
    workspace_max: np.ndarray = field(default_factory=lambda: np.array([1.5, 1.5, 1.5]))
    max_step: float = 0.05  # metres; the scripted demonstrations never exceed 0.035
    max_turn: float = 0.35  # radians between target and EE orientation (demonstrations: <= 0.18)
    max_refusals: int = 20  # consecutive refused actions before the run is stopped
    # What a target beyond max_step/max_turn gets: "clamp" (move at most max_step/max_turn
    # toward it, at a bounded speed, as a Cartesian impedance controller approaches a far
    # target; LeRobot's max_relative_target) or "refuse" (hold, re-plan).
    on_jump: str = "clamp"
    gripper_changes: int = 1  # per sub-task, unless the sub-task says otherwise
    # Predicted progress falling this far below its peak since the latch was last armed
    # re-arms it (the policy says its sub-task was partly undone, as after a disturbance,
    # so it may make its gripper changes again); 0: never.
    relatch_drop: float = 0.3
    # A gripper change that undoes the sub-task's last one (a close after a let-go) waits at
    # least this fraction of the shortest time the policy's demonstrations took for that
    # reversal (``Policy.quickest_reversal``): a policy whose let-go state looks like its
    # pinch state (T1) would otherwise close again a tick or two after opening. 1: never
    # sooner than any demonstration did; 0: no wait.
    reversal_wait: float = 1.0
    # The progress that decides a switch rises at most this much per executed step (it falls
    # freely): a chunk sampled in the "done" mode of an ambiguous state (a pour about to
    # start looks like one about to end) must keep its lead for several steps, i.e. over
    # more than one chunk, before it switches. 0.05 is 20 steps (2 s at 10 Hz) from 0 to 1;
    # T2's demonstrations, the shortest (71 steps on average), rise ~0.014 a step. 1: no
    # limit (the paper's plain threshold).
    progress_rise: float = 0.05

    def __post_init__(self):
        # Every way of building limits (a spec file, a bench, a robot adapter) is checked alike.
        for key in ("workspace_min", "workspace_max"):
            object.__setattr__(self, key, _vector3(getattr(self, key), f"safety.{key}", ""))
        _check_safety(self, "")


ON_JUMP = ("refuse", "clamp")
# Ranges a spec may choose from; outside them the spec is refused, never silently run.
MAX_STEP_RANGE = (1e-4, 0.5)  # metres per tick
MAX_TURN_RANGE = (1e-4, math.pi)  # radians per tick
MAX_REFUSALS_RANGE = (1, 10_000)
RATE_RANGE = (0.1, 1000.0)  # Hz
# The speed a spec lets a target lead the EE by, rate_hz * max_step: at most what the
# per-tick range allows at the default 10 Hz, whatever the rate (a real arm bounds it by
# its own published limit: afford.robots.franka.MAX_CARTESIAN_SPEED).
MAX_SPEED = 5.0  # m/s
TIME_LIMIT_RANGE = (0.01, 24 * 3600.0)  # seconds
DEBOUNCE_RANGE = (1, 1000)
GRIPPER_CHANGES_RANGE = (0, 1000)
WORKSPACE_LIMIT = 100.0  # metres from the world origin

TOP_KEYS = ("name", "representation", "rate_hz", "safety", "subtask")
SAFETY_KEYS = ("workspace_min", "workspace_max", "max_step", "max_turn", "max_refusals", "on_jump",
               "gripper_changes", "relatch_drop", "reversal_wait", "progress_rise")
SUBTASK_KEYS = ("name", "policy", "affordance", "tool", "threshold", "time_limit", "debounce",
                "gripper_changes", "home_first", "restart_drop", "retarget_tool", "symmetric_affordance")
SUBTASK_REQUIRED = ("name", "policy", "affordance", "tool", "threshold")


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

    @property
    def homing_subtasks(self) -> list[str]:
        """The sub-tasks that may home the arm (``Robot.home``): before they begin
        (``home_first``) or to begin them again (``restart_drop``)."""
        return [s.name for s in self.subtasks if s.home_first or s.restart_drop]

    @property
    def file_name(self) -> str:
        """The spec's name made safe for a file or folder name (no separators, no '..')."""
        return safe_file_name(self.name)

    def gripper_changes(self, step: SubTaskStep) -> int:
        return self.safety.gripper_changes if step.gripper_changes is None else step.gripper_changes

    def validate_frames(self, affordances, tools) -> None:
        """Raise :class:`SpecError` if a sub-task names an affordance or tool the robot lacks."""
        for step in self.subtasks:
            for what, name, known in (("affordance", step.affordance, affordances), ("tool", step.tool, tools)):
                if name not in known:
                    raise SpecError(f"{self._where()}sub-task {step.name!r}: unknown {what} {name!r}"
                                    f"{did_you_mean(name, known)}; known: {sorted(known)}")

    def _where(self) -> str:
        return f"{self.source}: " if self.source else ""


def safe_file_name(name: str) -> str:
    """``name`` with everything but letters, digits, '.', '_' and '-' replaced by '_', never
    empty, '.' or '..': safe to join under an output folder."""
    cleaned = re.sub(r"[^A-Za-z0-9._-]", "_", str(name)).strip(".") or "task"
    return cleaned[:100]


def _reject_unknown(table: dict, allowed, what: str, where: str) -> None:
    for key in table:
        if key not in allowed:
            raise SpecError(f"{where}unknown key {key!r} in {what}{did_you_mean(key, allowed)}; "
                            f"allowed: {', '.join(allowed)}")


def _number(value, what: str, where: str, lo: float, hi: float, integer: bool = False):
    """``value`` as a finite float (or int) in [lo, hi], else a SpecError naming ``what``."""
    kind = "a whole number" if integer else "a number"
    ok_type = isinstance(value, numbers.Integral if integer else numbers.Real)
    if isinstance(value, bool) or not ok_type:
        raise SpecError(f"{where}{what} must be {kind} in [{lo:g}, {hi:g}], got {value!r}")
    if not (math.isfinite(value) and lo <= value <= hi):
        raise SpecError(f"{where}{what} must be {kind} in [{lo:g}, {hi:g}], got {value!r}")
    return int(value) if integer else float(value)


def _flag(raw: dict, key: str, default: bool, at: str, where: str) -> bool:
    value = raw.get(key, default)
    if not isinstance(value, bool):
        raise SpecError(f"{where}{at} {key} must be true or false, got {value!r}")
    return value


def _text(value, what: str, where: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise SpecError(f"{where}{what} must be a non-empty string, got {value!r}")
    return value


def _vector3(value, what: str, where: str) -> np.ndarray:
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not (isinstance(value, (list, tuple)) and len(value) == 3
            and all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in value)):
        raise SpecError(f"{where}{what} must be three finite numbers, got {value!r}")
    arr = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(arr)) or np.any(np.abs(arr) > WORKSPACE_LIMIT):
        raise SpecError(f"{where}{what} must be three finite numbers within {WORKSPACE_LIMIT:g} m, "
                        f"got {value!r}")
    return arr


def _check_safety(limits: SafetyLimits, where: str) -> None:
    if np.any(np.asarray(limits.workspace_min) >= np.asarray(limits.workspace_max)):
        raise SpecError(f"{where}safety.workspace_min must be below workspace_max in every axis")
    _number(limits.max_step, "safety.max_step (metres)", where, *MAX_STEP_RANGE)
    _number(limits.max_turn, "safety.max_turn (radians)", where, *MAX_TURN_RANGE)
    _number(limits.max_refusals, "safety.max_refusals", where, *MAX_REFUSALS_RANGE, integer=True)
    _number(limits.gripper_changes, "safety.gripper_changes", where, *GRIPPER_CHANGES_RANGE, integer=True)
    _number(limits.relatch_drop, "safety.relatch_drop (progress)", where, 0.0, 1.0)
    _number(limits.reversal_wait, "safety.reversal_wait (a fraction of the demonstrations' quickest reversal)",
            where, 0.0, 1.0)
    _number(limits.progress_rise, "safety.progress_rise (progress per step)", where, 1e-3, 1.0)
    if limits.on_jump not in ON_JUMP:
        raise SpecError(f"{where}safety.on_jump must be one of {ON_JUMP}, got {limits.on_jump!r}"
                        f"{did_you_mean(limits.on_jump, ON_JUMP)}")


def spec_from_dict(data: dict, source: Path | None = None, runs_dir: Path | None = None) -> TaskSpec:
    """Validate a spec's parsed TOML (or an equivalent dict) into a :class:`TaskSpec`.

    Every field is type- and range-checked, unknown keys are refused with the nearest
    valid name suggested; any fault raises :class:`SpecError` naming the field.
    """
    where = f"{source}: " if source else ""
    base = source.parent if source else Path.cwd()
    if not isinstance(data, dict):
        raise SpecError(f"{where}a spec must be a table of keys, got {type(data).__name__}")
    _reject_unknown(data, TOP_KEYS, "the spec", where)
    rep = _text(data.get("representation", "oriented"), "representation", where)
    if rep not in ALL_REPRESENTATIONS:
        raise SpecError(f"{where}unknown representation {rep!r}{did_you_mean(rep, ALL_REPRESENTATIONS)}; "
                        f"choose one of {ALL_REPRESENTATIONS}")
    raw_steps = data.get("subtask")
    if not raw_steps or not isinstance(raw_steps, list):
        raise SpecError(f"{where}a spec needs at least one [[subtask]] table")
    steps = []
    for i, raw in enumerate(raw_steps):
        if not isinstance(raw, dict):
            raise SpecError(f"{where}subtask #{i + 1} must be a [[subtask]] table, got {raw!r}")
        missing = [k for k in SUBTASK_REQUIRED if k not in raw]
        if missing:
            raise SpecError(f"{where}subtask #{i + 1} is missing {', '.join(missing)}")
        name = _text(raw["name"], f"subtask #{i + 1} name", where)
        at = f"subtask {name!r}"
        _reject_unknown(raw, SUBTASK_KEYS, at, where)
        threshold = raw["threshold"]
        if not (isinstance(threshold, numbers.Real) and not isinstance(threshold, bool) and 0.0 < threshold <= 1.0):
            raise SpecError(f"{where}{at} threshold must be in (0, 1], got {threshold!r}")
        policy = _text(raw["policy"], f"{at} policy", where)
        if "{runs}" in policy:  # relative to runs_dir (or ./runs), not to the spec file
            policy_path = Path(policy.replace("{runs}", str(runs_dir if runs_dir is not None else "runs")))
        else:
            policy_path = Path(policy) if Path(policy).is_absolute() else base / policy
        changes = raw.get("gripper_changes")
        steps.append(
            SubTaskStep(
                name=name,
                policy=policy_path,
                affordance=_text(raw["affordance"], f"{at} affordance", where),
                tool=_text(raw["tool"], f"{at} tool", where),
                threshold=float(threshold),
                time_limit=_number(raw.get("time_limit", 60.0), f"{at} time_limit (seconds)", where,
                                   *TIME_LIMIT_RANGE),
                debounce=_number(raw.get("debounce", 1), f"{at} debounce", where, *DEBOUNCE_RANGE, integer=True),
                gripper_changes=None if changes is None else _number(
                    changes, f"{at} gripper_changes", where, *GRIPPER_CHANGES_RANGE, integer=True),
                home_first=_flag(raw, "home_first", False, at, where),
                restart_drop=_number(raw.get("restart_drop", 0.0), f"{at} restart_drop (progress)", where, 0.0, 1.0),
                retarget_tool=_flag(raw, "retarget_tool", True, at, where),
                symmetric_affordance=_flag(raw, "symmetric_affordance", False, at, where),
            )
        )
    names = [s.name for s in steps]
    if len(set(names)) != len(names):
        raise SpecError(f"{where}sub-task names repeat: {names}")
    raw_safety = data.get("safety", {})
    if not isinstance(raw_safety, dict):
        raise SpecError(f"{where}safety must be a [safety] table, got {raw_safety!r}")
    _reject_unknown(raw_safety, SAFETY_KEYS, "[safety]", where)
    defaults = SafetyLimits()
    try:
        safety = SafetyLimits(**{k: raw_safety.get(k, getattr(defaults, k)) for k in SAFETY_KEYS})
    except SpecError as exc:
        raise SpecError(f"{where}{exc}") from None
    name = _text(data.get("name", source.stem if source else "task"), "name", where)
    rate_hz = _number(data.get("rate_hz", 10.0), "rate_hz", where, *RATE_RANGE)
    if rate_hz * safety.max_step > MAX_SPEED * (1 + 1e-9):
        raise SpecError(f"{where}rate_hz = {rate_hz:g} with safety.max_step = {safety.max_step:g} m lets a target "
                        f"lead the arm by {rate_hz * safety.max_step:g} m/s, above {MAX_SPEED:g} m/s: lower max_step "
                        f"to {MAX_SPEED / rate_hz:.4g} m or less")
    return TaskSpec(
        name=name,
        subtasks=tuple(steps),
        representation=rep,
        rate_hz=rate_hz,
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
        raise SpecError(f"task spec not found: {path}")
    data = read_toml(path, SpecError)
    spec = spec_from_dict(data, source=path, runs_dir=Path(runs_dir) if runs_dir else None)
    if check_checkpoints:
        from afford.policy.checkpoint import read_config, resolve_checkpoint

        for step in spec.subtasks:
            config = read_config(resolve_checkpoint(step.policy))
            rep = config.get("representation")
            if rep != spec.representation:
                raise SpecError(
                    f"{path}: sub-task {step.name!r}: checkpoint {step.policy} was trained for "
                    f"representation {rep!r}, but the spec runs {spec.representation!r}"
                )
            # The policy sees the world in its affordance's frame, moving its tool: it cannot
            # serve another (a checkpoint from before they were recorded has neither).
            for what in ("affordance", "tool"):
                trained, wanted = config.get(what), getattr(step, what)
                if trained is not None and trained != wanted:
                    raise SpecError(
                        f"{path}: sub-task {step.name!r}: checkpoint {step.policy} was trained with "
                        f"{what} {trained!r}, but the spec gives {wanted!r}"
                    )
    return spec


def builtin_spec_path(name: str) -> Path:
    """Path of a spec shipped with afford (``cup_rearrangement``, ``serve_tea``, ...)."""
    root = Path(__file__).resolve().parent.parent / "specs"
    path = root / f"{name}.toml"
    if not path.is_file():
        known = sorted(p.stem for p in root.glob("*.toml"))
        raise SpecError(f"no built-in spec {name!r}{did_you_mean(name, known)}; built-in specs: {known}")
    return path


def resolve_spec_path(arg: str) -> Path:
    """A spec argument as a path: a ``.toml`` file or an existing path as given, else
    the name of a built-in spec (``cup_rearrangement``, ``serve_tea``, ...)."""
    path = Path(arg)
    if path.suffix == ".toml" or path.exists():
        return path
    return builtin_spec_path(arg)


# ---------------------------------------------------------------- a spec file's thresholds
# ``afford sim thresholds --write --specs FILES`` rewrites the ``threshold`` values of a
# spec of one's own in place through tomlkit, keeping every comment. The shipped specs are
# generated from the sub-task registry instead (afford.sim.subtasks.specs), where the
# thresholds live.


def spec_thresholds(path) -> dict[str, float]:
    """``{sub-task: threshold}`` of one spec file."""
    data = read_toml(path, InputError)
    return {s["name"]: float(s["threshold"]) for s in data.get("subtask", []) if "threshold" in s}


def write_thresholds(path, thresholds: dict[str, float], note: str = "") -> list[str]:
    """Rewrite the ``threshold`` of each ``[[subtask]]`` of ``path`` named in ``thresholds``.

    The spec is edited through a style-preserving TOML library (tomlkit), so however its
    tables are written (``[[ subtask ]]``, keys in any order, an inline array of tables)
    the right sub-task changes; only the number changes (and its trailing comment, set to
    ``note`` when given), every other line and comment stays. Returns the sub-tasks
    changed; a spec that is not valid TOML is refused (:class:`InputError`), untouched.
    """
    import tomlkit
    from tomlkit.exceptions import TOMLKitError

    path = Path(path)
    for name, value in thresholds.items():
        if not 0.0 < float(value) <= 1.0:
            raise ValueError(f"threshold of {name} must be in (0, 1], got {value}")
    try:
        text = path.read_text()
        loads_toml(text)
        doc = tomlkit.parse(text)
    except OSError as exc:
        raise InputError(f"spec {str(path)!r}: {exc.strerror or exc}") from None
    except (TOMLDecodeError, TOMLKitError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not valid TOML: {exc}") from None
    subtasks = doc.get("subtask")
    changed = []
    for table in subtasks if isinstance(subtasks, list) else ():
        name = table.get("name") if isinstance(table, dict) else None
        if name not in thresholds or "threshold" not in table:
            continue
        old = table["threshold"]
        new = tomlkit.item(float(f"{float(thresholds[name]):g}"))
        trivia = getattr(old, "trivia", None)
        if note:
            new.comment(note)
            new.trivia.comment_ws = "  "
        elif trivia is not None:
            new.trivia.comment_ws, new.trivia.comment = trivia.comment_ws, trivia.comment
        table["threshold"] = new
        changed.append(str(name))
    text = tomlkit.dumps(doc)
    loads_toml(text)  # never leave a spec that does not parse
    path.write_text(text)
    return changed
