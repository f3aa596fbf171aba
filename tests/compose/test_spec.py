from pathlib import Path

import pytest

from afford.compose import load_spec, spec_from_dict
from afford.compose.spec import SpecError

GOOD = """
name = "two"
representation = "oriented"
[safety]
max_step = 0.07
[[subtask]]
name = "T1"
policy = "{runs}/t1"
affordance = "cup_handle"
tool = "ee"
threshold = 0.9
[[subtask]]
name = "T2"
policy = "ckpt/t2"
affordance = "saucer_center"
tool = "ee"
threshold = 0.85
time_limit = 30
home_first = true
restart_drop = 0.25
"""


def test_load_resolves_paths_and_reads_fields(tmp_path):
    path = tmp_path / "two.toml"
    path.write_text(GOOD)
    spec = load_spec(path, runs_dir=tmp_path / "runs", check_checkpoints=False)
    assert spec.subtask_names == ("T1", "T2")
    assert spec.subtasks[0].policy == tmp_path / "runs" / "t1"
    assert spec.subtasks[1].policy == tmp_path / "ckpt" / "t2"
    # values the file sets differ from the defaults, so a parser that dropped them would fail here
    defaults = spec_from_dict({"name": "d", "subtask": [{"name": "T1", "policy": "p", "affordance": "a",
                                                         "tool": "ee", "threshold": 0.9}]})
    assert defaults.subtasks[0].time_limit == 60.0 and defaults.safety.max_step == 0.05
    assert spec.subtasks[1].time_limit == 30 and spec.safety.max_step == 0.07
    assert spec.subtasks[0].time_limit == 60.0 and spec.safety.max_turn == 0.35  # unset: the defaults
    assert [s.threshold for s in spec.subtasks] == [0.9, 0.85]
    assert [s.home_first for s in spec.subtasks] == [False, True]  # unset: start where the last ended
    assert [s.restart_drop for s in spec.subtasks] == [0.0, 0.25]  # unset: never begun again
    assert [s.retarget_tool for s in spec.subtasks] == [True, True]  # unset: a held tool is retargeted
    assert [s.symmetric_affordance for s in spec.subtasks] == [False, False]  # unset: shown as it is
    spec.validate_frames({"cup_handle": 0, "saucer_center": 0}, {"ee": 0})
    with pytest.raises(ValueError, match="unknown affordance 'saucer_center'"):
        spec.validate_frames({"cup_handle": 0}, {"ee": 0})
    with pytest.raises(ValueError, match="unknown tool 'ee'"):
        spec.validate_frames({"cup_handle": 0, "saucer_center": 0}, {"spout": 0})


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda d: d.update(representation="pixels"), "unknown representation 'pixels'"),
        (lambda d: d.update(subtask=[]), "at least one"),
        (lambda d: d["subtask"][0].pop("affordance"), "missing affordance"),
        (lambda d: d["subtask"][0].update(threshold=1.5), "threshold must be in"),
        (lambda d: d["subtask"][0].update(colour="red"), "unknown key .colour."),
        (lambda d: d["subtask"][0].update(home_first="yes"), "home_first must be true or false"),
        (lambda d: d["subtask"][0].update(restart_drop=1.5), r"restart_drop \(progress\) must be a number in \[0, 1\]"),
        (lambda d: d["subtask"][0].update(retarget_tool=1), "retarget_tool must be true or false"),
        (lambda d: d["subtask"][0].update(symmetric_affordance="z"), "symmetric_affordance must be true or false"),
        (lambda d: d["subtask"].append(dict(d["subtask"][0])), "names repeat"),
        (lambda d: d.update(safety={"workspace_min": [0, 0, 0], "workspace_max": [1, -1, 1]}), "below"),
        (lambda d: d.update(safety={"workspace_min": [0, 0]}), "three finite numbers"),
    ],
)
def test_bad_specs_fail_with_a_clear_error(mutate, match):
    data = {
        "name": "x",
        "subtask": [{"name": "T1", "policy": "p", "affordance": "a", "tool": "ee", "threshold": 0.9}],
    }
    mutate(data)
    with pytest.raises(ValueError, match=match):
        spec_from_dict(data, source=Path("x.toml"))


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(SpecError, match="task spec not found"):
        load_spec(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = ")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_spec(bad)
