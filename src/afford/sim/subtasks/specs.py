"""Task specs from the sub-task registry: the fields of one sub-task in a spec
(:func:`subtask_fields`, what ``afford.evaluation.make_spec`` builds on), and the shipped
specs' TOML text (:func:`render_spec`). ``src/afford/specs/*.toml`` and ``specs/*.toml``
are this module's output, one file per composite; a test checks they are, and
``python -m afford.sim.subtasks.specs`` writes them again after a sub-task changes.

Plain text and numbers: loads neither MuJoCo nor the composition stack."""

from __future__ import annotations

import dataclasses
import re
import sys
from pathlib import Path

from afford.sim.catalog import CONTROL_DT
from afford.sim.subtasks import COMPOSITES, MODULES, SUBTASKS, Composite, check_tasks

SPECS_DIR = Path(__file__).resolve().parent.parent.parent / "specs"  # src/afford/specs, shipped in the wheel
REPO_SPECS_DIR = SPECS_DIR.parent.parent.parent / "specs"  # specs/ of a source checkout, the same files
THRESHOLD_NOTE = "derived: afford sim thresholds --demos 10 --layout ind"
SYMMETRIC_NOTE = "round opening: shown at the demonstrations' handle bearing"
SAFETY = """[safety]
workspace_min = [-0.3, -0.9, -0.02]  # world frame, metres (table top at z = 0)
workspace_max = [1.1, 0.9, 0.9]
max_step = 0.05                     # metres between target and EE (demonstrations: <= 0.035)
max_turn = 0.35                     # radians between target and EE (demonstrations: <= 0.18)
"""
POLICIES_NOTE = """# Policies are looked up under {runs}/<sub-task> (afford run --runs DIR, default ./runs):
# train them with e.g. `afford train --data data/t1 --task T1 --repr oriented --out runs/T1`.
"""


def subtask_fields(task: str, first: bool) -> dict:
    """The spec fields of sub-task ``task`` (a ``[[subtask]]`` table less ``name`` and
    ``policy``), ``first`` when it opens the task: a later sub-task whose demonstrations
    began at the homed arm (T3, T6) starts there (``home_first``); the first one starts
    homed at reset."""
    s = SUBTASKS[task]
    return {"affordance": s.affordance, "tool": s.tool, "threshold": s.threshold,
            "time_limit": s.max_steps * CONTROL_DT, "gripper_changes": s.gripper_changes,
            "home_first": s.homed_start and not first, "restart_drop": s.restart_drop,
            "retarget_tool": s.retarget_tool, "symmetric_affordance": s.symmetric_affordance}


def _line(key: str, value: str, note: str | None = None) -> str:
    return f"{key} = {value}" + (f"  # {note}" if note else "") + "\n"


def _bool(x: bool) -> str:
    return "true" if x else "false"


def render_subtask(task: str, previous: str | None) -> str:
    """One ``[[subtask]]`` table of a shipped spec (``previous``: the sub-task before it)."""
    s = SUBTASKS[task]
    f = subtask_fields(task, previous is None)
    notes = s.spec_notes
    out = "[[subtask]]\n" + _line("name", f'"{task}"', notes.get("name", s.description))
    out += _line("policy", f'"{{runs}}/{task}"') + _line("affordance", f'"{f["affordance"]}"')
    if f["symmetric_affordance"]:
        out += _line("symmetric_affordance", "true", notes.get("symmetric_affordance", SYMMETRIC_NOTE))
    out += _line("tool", f'"{f["tool"]}"')
    out += _line("threshold", f"{f['threshold']:g}", notes.get("threshold", THRESHOLD_NOTE))
    out += _line("time_limit", f"{f['time_limit']:.1f}", notes.get("time_limit", "seconds"))
    if f["gripper_changes"] != 1:
        out += _line("gripper_changes", str(f["gripper_changes"]), notes.get("gripper_changes"))
    if f["home_first"]:
        out += _line("home_first", "true", notes.get(
            "home_first", f"its demonstrations began at the homed arm, not where {previous} leaves it"))
    if f["restart_drop"]:
        out += _line("restart_drop", f"{f['restart_drop']:g}", notes.get(
            "restart_drop", "progress this far below its peak: undone, begin again from the homed arm"))
    if not f["retarget_tool"]:
        out += _line("retarget_tool", _bool(False), notes.get("retarget_tool"))
    return out


def render_spec(composite: Composite | str, representation: str = "oriented") -> str:
    """The TOML text of a composite's shipped spec."""
    c = COMPOSITES[composite] if isinstance(composite, str) else composite
    tasks = check_tasks(c.tasks)
    head = (f"# {c.tag} {c.label}: {c.summary}\n" + POLICIES_NOTE + _line("name", f'"{c.name}"')
            + _line("representation", f'"{representation}"') + _line("rate_hz", "10"))
    tables = [render_subtask(t, tasks[i - 1] if i else None) for i, t in enumerate(tasks)]
    return "\n".join([head, SAFETY, *tables])


def shipped_specs() -> dict[str, str]:
    """``{file name: TOML text}`` of every composite's shipped spec."""
    return {f"{name}.toml": render_spec(c) for name, c in COMPOSITES.items()}


def stale_specs(dirs=(SPECS_DIR, REPO_SPECS_DIR)) -> list[str]:
    """The shipped spec files (in ``dirs`` that exist) that differ from the registry."""
    out = []
    for d in (Path(x) for x in dirs):
        if not d.is_dir():
            continue
        for name, text in shipped_specs().items():
            path = d / name
            if not path.is_file() or path.read_text() != text:
                out.append(str(path))
    return out


def write_specs(dirs=(SPECS_DIR, REPO_SPECS_DIR)) -> list[str]:
    """Write every composite's spec into ``dirs`` (those that exist); returns what changed."""
    changed = stale_specs(dirs)
    for d in (Path(x) for x in dirs):
        if d.is_dir():
            for name, text in shipped_specs().items():
                (d / name).write_text(text)
    return changed


_THRESHOLD_ARG = re.compile(r"^(\s*threshold=)([0-9.eE+-]+)(,)", re.M)


def write_thresholds(values: dict[str, float], modules=None, dirs=(SPECS_DIR, REPO_SPECS_DIR)) -> list[str]:
    """Set each named sub-task's ``threshold`` in its module (the one number after
    ``threshold=`` in its ``SubTask(...)``) and in the registry, then write the shipped
    specs again; returns the sub-tasks changed. ``afford sim thresholds --write``."""
    files = {m.SUBTASK.name: Path(m.__file__) for m in (MODULES if modules is None else modules)}
    edits = {}
    for task, value in values.items():
        value = float(value)
        if not 0.0 < value <= 1.0:
            raise ValueError(f"threshold of {task} must be in (0, 1], got {value}")
        if task not in files:
            raise ValueError(f"sub-task {task} has no module of its own to write its threshold into")
        text = files[task].read_text()
        if len(_THRESHOLD_ARG.findall(text)) != 1:
            raise ValueError(f"{files[task]}: expected one 'threshold=<number>,' line")
        edits[task] = (value, _THRESHOLD_ARG.sub(lambda m, v=value: f"{m.group(1)}{v:g}{m.group(3)}", text))
    changed = []
    for task, (value, text) in edits.items():
        if SUBTASKS[task].threshold != value:
            changed.append(task)
        files[task].write_text(text)
        SUBTASKS[task] = dataclasses.replace(SUBTASKS[task], threshold=value)
    write_specs(dirs)
    return changed


if __name__ == "__main__":  # python -m afford.sim.subtasks.specs: write the shipped specs
    for path in write_specs():
        print(f"wrote {path}", file=sys.stderr)
