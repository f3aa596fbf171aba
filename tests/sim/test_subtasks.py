"""The sub-task registry (afford.sim.subtasks) is the one home of what a sub-task is:
the shipped specs are its output, make_spec and the benches read it, and a new entry
alone makes ``afford sim demo``, ``afford collect``, ``afford train`` and a spec work."""

from __future__ import annotations

import dataclasses
import shutil
from types import SimpleNamespace

import numpy as np
import pytest

from afford.compose.spec import load_spec, spec_from_dict
from afford.data.recipe import DataRecipe
from afford.sim import predicates as pr
from afford.sim.demos import Phase, homed_over, operator_style, pause
from afford.sim.subtasks import COMPOSITES, MODULES, SUBTASKS, SubTask, check_tasks, task_groups
from afford.sim.subtasks import specs as registry_specs


def test_the_shipped_specs_are_the_registrys_rendering():
    """src/afford/specs and specs/ hold exactly what the registry renders (regenerate:
    ``python -m afford.sim.subtasks.specs``)."""
    assert registry_specs.stale_specs() == []
    assert sorted(p.name for p in registry_specs.SPECS_DIR.glob("*.toml")) == sorted(
        f"{c}.toml" for c in COMPOSITES)


def test_make_spec_and_the_shipped_specs_agree_field_by_field():
    from afford.evaluation import make_spec

    for name, c in COMPOSITES.items():
        shipped = load_spec(registry_specs.SPECS_DIR / f"{name}.toml", check_checkpoints=False)
        made = make_spec(c.tasks, {t: f"p{t}" for t in c.tasks}, "oriented")
        for a, b in zip(shipped.subtasks, made.subtasks, strict=True):
            da, db = dataclasses.asdict(a), dataclasses.asdict(b)
            da.pop("policy"), db.pop("policy")
            assert da.pop("time_limit") == pytest.approx(db.pop("time_limit"))
            # unset in a spec: the spec's safety default (1), which make_spec spells out
            assert shipped.gripper_changes(a) == made.gripper_changes(b) == SUBTASKS[a.name].gripper_changes
            da.pop("gripper_changes"), db.pop("gripper_changes")
            assert da == db, (name, a.name)


def test_every_entry_is_whole_and_consistent():
    recipe_fields = {f.name for f in dataclasses.fields(DataRecipe)}
    for name, s in SUBTASKS.items():
        assert callable(s.success) and callable(s.plan), name
        assert set(s.data) <= recipe_fields, name
        DataRecipe().replace(**s.data)  # the departures are valid recipe values
        assert all(w in SUBTASKS and list(SUBTASKS).index(w) < list(SUBTASKS).index(name) for w in s.warmup)
    assert [m.SUBTASK.name for m in MODULES] == list(SUBTASKS)
    for c in COMPOSITES.values():
        assert check_tasks(c.tasks) == c.tasks
    assert [t for t, s in SUBTASKS.items() if s.data.get("progress_input")] == ["T7"]


def test_the_benches_rows_come_from_the_registry():
    from afford.bench.common import TASK_GROUPS
    from afford.bench.table1 import DEFAULT_TASKS, PAPER

    assert TASK_GROUPS == task_groups()
    assert TASK_GROUPS["T1"] == ("(T1) rotate and grasp cup", ("T1",))
    assert TASK_GROUPS["serve_tea"] == ("(T1..T7) serve tea", tuple(f"T{i}" for i in range(1, 8)))
    assert list(DEFAULT_TASKS) == list(TASK_GROUPS)
    assert all(set(rows) <= set(TASK_GROUPS) for rows in PAPER.values())


def test_writing_thresholds_changes_one_number_in_the_module_and_the_specs(tmp_path, monkeypatch):
    module = tmp_path / "t2_place_cup.py"
    shutil.copy(MODULES[1].__file__, module)
    before = module.read_text()
    monkeypatch.setitem(SUBTASKS, "T2", SUBTASKS["T2"])  # restored afterwards
    changed = registry_specs.write_thresholds({"T2": 0.81}, modules=[SimpleNamespace(
        SUBTASK=SUBTASKS["T2"], __file__=str(module))], dirs=[tmp_path])
    assert changed == ["T2"] and SUBTASKS["T2"].threshold == 0.81
    diff = [(a, b) for a, b in zip(before.splitlines(), module.read_text().splitlines(), strict=True) if a != b]
    assert len(diff) == 1 and "threshold=0.81," in diff[0][1]
    assert load_spec(tmp_path / "cup_rearrangement.toml", check_checkpoints=False).subtasks[1].threshold == 0.81
    with pytest.raises(ValueError, match="must be in"):
        registry_specs.write_thresholds({"T2": 1.2}, modules=[], dirs=[tmp_path])


# ---------------------------------------------------------------- a new sub-task
# The worked example of docs/sim.md, "Adding a sub-task": one module's worth of code.
def _hover_success(world) -> bool:
    """The empty hand 10-20 cm above the cup's opening, within 2 cm of its axis."""
    X_T, X_C = world.site_pose("tcp"), world.site_pose("cup_center")
    dz = X_T[2, 3] - X_C[2, 3]
    return world.held is None and np.linalg.norm(X_T[:2, 3] - X_C[:2, 3]) < 0.02 and 0.10 < dz < 0.20 \
        and not pr.robot_touching(world, "cup", pr.contact_bodies(world))


def _hover_plan(obs, rng, ctx):
    st = operator_style(rng)

    def over(o):
        X_WA = o.affordances["cup_center"]
        return homed_over(X_WA, z=X_WA[2, 3] + 0.15)

    return [Phase(over, 0.0, speed=st["v"], ang_speed=st["w"], noise=st["noise"], min_ticks=10),
            pause(ctx, rng, st, 0.0)]


T8 = SubTask(
    name="T8", description="hover the open hand over the cup", label="hover over cup",
    instruction="Hold the open hand over the cup.", affordance="cup_center", tool="ee", target_object="cup", max_steps=150, threshold=0.9,
    home_object="cup", success=_hover_success, plan=_hover_plan,
)


def test_a_registry_entry_alone_makes_demo_collect_train_and_a_spec_work(tmp_path, monkeypatch, capsys):
    import json

    from afford.cli.main import main
    from afford.evaluation import make_spec

    monkeypatch.setitem(SUBTASKS, "T8", T8)  # what naming a new module in MODULES does
    assert main(["sim", "demo", "--task", "T8", "--episodes", "2", "--json"]) == 0
    demo = json.loads(capsys.readouterr().out)
    assert demo["successes"] == 2, demo
    data, run = tmp_path / "t8", tmp_path / "runs" / "T8"
    assert main(["collect", "--task", "T8", "--demos", "2", "--out", str(data)]) == 0
    assert "2/2 in total" in capsys.readouterr().out
    assert main(["train", "--data", str(data), "--task", "T8", "--repr", "oriented", "--preset", "fast",
                 "--epochs", "1", "--noise-copies", "0", "--out", str(run), "--quiet"]) == 0
    spec = make_spec(["T8"], {"T8": run}, "oriented")
    assert [(s.name, s.affordance, s.tool, s.threshold) for s in spec.subtasks] == [("T8", "cup_center", "ee", 0.9)]
    assert spec.subtasks[0].time_limit == pytest.approx(15.0)
    text = registry_specs.render_spec(SimpleNamespace(name="hover", tag="T8", label="hover", summary="hover.",
                                                      tasks=("T8",)))
    from afford.files import loads_toml

    loaded = spec_from_dict(loads_toml(text.replace("{runs}", str(tmp_path / "runs"))))
    assert loaded.subtasks[0].policy == run and loaded.subtasks[0].threshold == 0.9


def _at(hand_xy, handle_xy=(0.5, 0.0)):
    """An observation with the hand and the cup's handle at these table positions."""
    X_WE, X_WA = np.eye(4), np.eye(4)
    X_WE[:2, 3], X_WA[:2, 3] = hand_xy, handle_xy
    return SimpleNamespace(X_WE=X_WE, affordances={"cup_handle": X_WA}, gripper=0.0)


def test_a_turn_made_again_keeps_the_goal_its_subtask_began_with():
    from afford.sim.demos import TURNED_FROM, turn_goal

    start, over_the_cup = _at((0.3, 0.0)), _at((0.5, 0.05))  # homed short of the cup; then above it
    ctx = {}
    goal = turn_goal(start, "cup_handle", "cup", np.random.default_rng(0), ctx)
    assert ctx[TURNED_FROM] == pytest.approx(np.pi)  # from the handle back toward the hand
    again = turn_goal(over_the_cup, "cup_handle", "cup", np.random.default_rng(0), ctx)
    fresh = turn_goal(over_the_cup, "cup_handle", "cup", np.random.default_rng(0))
    assert again == goal and abs(fresh - goal) > 1.0  # measured from the hand above the cup it would differ


def test_replan_plans_from_the_next_observation_and_keeps_only_the_turns_start():
    from afford.sim.demos import TURNED_FROM, Demonstrator, const_goal

    seen = []

    def planner(obs, rng, ctx):
        seen.append((obs, dict(ctx)))
        ctx.setdefault(TURNED_FROM, 1.0)
        ctx["goal"] = len(seen)
        return [Phase(const_goal(obs.X_WE), 0.0, duration=0.2, min_ticks=1)]

    d = Demonstrator("T1", np.random.default_rng(0), planner)
    first, second = _at((0.3, 0.0)), _at((0.5, 0.05))
    while not d.done:
        d.act(first)
    d.replan()
    assert not d.done
    X, _ = d.act(second)
    assert [obs for obs, _ in seen] == [first, second]
    assert seen[1][1] == {TURNED_FROM: 1.0}  # what the plan made of the first start is forgotten
    assert np.allclose(X[:3, 3], second.X_WE[:3, 3])  # from where the hand is now


def test_a_restart_needs_a_homed_start_and_reaches_the_specs():
    from dataclasses import replace

    assert SUBTASKS["T1"].restart_drop == 0.2
    assert [t for t, s in SUBTASKS.items() if s.restart_drop] == ["T1"]  # the only one measured
    assert registry_specs.subtask_fields("T1", first=True)["restart_drop"] == 0.2
    with pytest.raises(ValueError, match="T2: restart_drop must be in .0, 1. and needs a homed start"):
        replace(SUBTASKS["T2"], restart_drop=0.2)  # T2 begins holding T1's cup
    with pytest.raises(ValueError, match="restart_drop must be in"):
        replace(SUBTASKS["T1"], restart_drop=1.5)
