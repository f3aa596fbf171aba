"""Switch thresholds: derived from when success starts to hold; the shipped specs carry
each sub-task's own (afford.sim.subtasks); a spec of one's own is rewritten in place."""

import shutil

import pytest

from afford.compose.spec import load_spec, spec_thresholds, write_thresholds
from afford.sim.subtasks import SUBTASKS, homed_start
from afford.sim.subtasks.specs import SPECS_DIR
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


def test_shipped_specs_switch_each_subtask_at_its_own_threshold():
    seen = set()
    for path in sorted(SPECS_DIR.glob("*.toml")):
        for name, value in spec_thresholds(path).items():
            assert value == SUBTASKS[name].threshold, (path.name, name)
            seen.add(name)
    assert sorted(seen) == [f"T{i}" for i in range(1, 8)]
    assert all(0.5 <= s.threshold <= 0.95 for s in SUBTASKS.values())


def test_shipped_specs_let_through_the_gripper_changes_the_demonstrations_make():
    for path in sorted(SPECS_DIR.glob("*.toml")):
        spec = load_spec(path, check_checkpoints=False)
        for step in spec.subtasks:
            assert spec.gripper_changes(step) == SUBTASKS[step.name].gripper_changes, (path.name, step.name)


def test_shipped_specs_retarget_a_held_tool_and_treat_the_cup_as_round_where_the_registry_does():
    from afford.evaluation import make_spec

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


@pytest.mark.parametrize("text", [
    # the header with spaces (valid TOML), keys after the threshold, single quotes, an inline array
    'name = "x"\n[[ subtask ]]\nname = "T1"\nthreshold = 0.9\n\n[[ subtask ]]  # two\nname = "T2"\nthreshold = 0.8\n',
    'name = "x"\n[[subtask]]\nthreshold = 0.9\nname = \'T1\'\n\n[[subtask]]\nthreshold = 0.8  # keep\nname = "T2"\n',
    'name = "x"\nsubtask = [{name = "T1", threshold = 0.9}, {name = "T2", threshold = 0.8}]\n',
])
def test_write_edits_the_named_subtask_however_the_toml_is_written(text, tmp_path):
    """Issue 61.7: with `[[ subtask ]]` headers the regex edit changed the wrong sub-task."""
    path = tmp_path / "spec.toml"
    path.write_text(text)
    assert write_thresholds(path, {"T2": 0.55}) == ["T2"]
    assert spec_thresholds(path) == {"T1": 0.9, "T2": 0.55}
    assert ("# keep" in path.read_text()) == ("# keep" in text) and ("# two" in path.read_text()) == ("# two" in text)
    path.write_text("name = [\n")
    with pytest.raises(ValueError, match="not valid TOML"):
        write_thresholds(path, {"T2": 0.55})
    assert path.read_text() == "name = [\n"
