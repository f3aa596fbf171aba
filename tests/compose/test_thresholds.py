"""Switch thresholds: derived from when success starts to hold, written into specs in place."""

import shutil

import pytest

from afford.compose.spec import load_spec
from afford.compose.thresholds import (
    SPECS_DIR,
    shipped_thresholds,
    spec_thresholds,
    write_thresholds,
)
from afford.sim.thresholds import threshold_from_holds


def test_threshold_is_the_latest_hold_plus_margin_within_bounds():
    assert threshold_from_holds([0.80, 0.86, 0.84]) == 0.88
    assert threshold_from_holds([0.86, None]) == 0.95  # held only after the end: the top bound
    assert threshold_from_holds([0.2]) == 0.5
    assert threshold_from_holds([0.80], margin=0.0, bounds=(0.5, 0.99)) == 0.8
    with pytest.raises(ValueError, match="no successful demonstration"):
        threshold_from_holds([])
    with pytest.raises(ValueError, match=r"must lie in \[0, 1\]"):
        threshold_from_holds([1.5])


def test_shipped_specs_agree_and_every_subtask_has_one():
    shipped = shipped_thresholds()
    assert sorted(shipped) == [f"T{i}" for i in range(1, 8)]
    assert all(0.5 <= v <= 0.95 for v in shipped.values())


def test_shipped_specs_let_through_the_gripper_changes_the_demonstrations_make():
    from afford.sim.subtasks import SUBTASKS

    for path in sorted(SPECS_DIR.glob("*.toml")):
        spec = load_spec(path, check_checkpoints=False)
        for step in spec.subtasks:
            assert spec.gripper_changes(step) == SUBTASKS[step.name].gripper_changes, (path.name, step.name)


def test_shipped_specs_retarget_a_held_tool_and_treat_the_cup_as_round_where_the_catalog_does():
    from afford.evaluation import make_spec
    from afford.sim.subtasks import SUBTASKS

    for path in sorted(SPECS_DIR.glob("*.toml")):
        spec = load_spec(path, check_checkpoints=False)
        for step in spec.subtasks:
            assert step.retarget_tool == SUBTASKS[step.name].retarget_tool, (path.name, step.name)
            assert step.symmetric_affordance == SUBTASKS[step.name].symmetric_affordance, (path.name, step.name)
    made = make_spec(["T6", "T7"], {"T6": "p6", "T7": "p7"}, "oriented")  # what every bench runs
    assert [s.retarget_tool for s in made.subtasks] == [True, True]
    assert [s.symmetric_affordance for s in made.subtasks] == [False, True]
    # the cup's centre for the pour and the stir; the saucer's demonstrations span every yaw
    assert [t for t, s in SUBTASKS.items() if s.symmetric_affordance] == ["T4", "T7"]


def test_shipped_specs_home_the_arm_before_a_later_subtask_demonstrated_from_home():
    from afford.sim.subtasks import homed_start

    for path in sorted(SPECS_DIR.glob("*.toml")):
        spec = load_spec(path, check_checkpoints=False)
        for i, step in enumerate(spec.subtasks):
            assert step.home_first == (i > 0 and homed_start(step.name)), (path.name, step.name)


def test_write_changes_only_the_numbers_and_the_spec_still_loads(tmp_path):
    path = tmp_path / "cup.toml"
    shutil.copy(SPECS_DIR / "cup_rearrangement.toml", path)
    before = path.read_text()
    assert write_thresholds(path, {"T2": 0.83, "T5": 0.9}, note="derived: test") == ["T2"]
    after = path.read_text()
    assert spec_thresholds(path)["T2"] == 0.83
    assert spec_thresholds(path)["T1"] == spec_thresholds(SPECS_DIR / "cup_rearrangement.toml")["T1"]
    assert "threshold = 0.83  # derived: test" in after
    changed = [(a, b) for a, b in zip(before.splitlines(), after.splitlines(), strict=True) if a != b]
    assert len(changed) == 1  # every comment and every other line kept
    assert load_spec(path, check_checkpoints=False).subtasks[1].threshold == 0.83
    with pytest.raises(ValueError, match="threshold of T1 must be in"):
        write_thresholds(path, {"T1": 1.5})


def test_disagreeing_specs_are_reported(tmp_path):
    for name in ("cup_rearrangement", "serve_tea"):
        shutil.copy(SPECS_DIR / f"{name}.toml", tmp_path / f"{name}.toml")
    write_thresholds(tmp_path / "serve_tea.toml", {"T1": 0.61})
    with pytest.raises(ValueError, match="disagree on T1"):
        shipped_thresholds(tmp_path)
