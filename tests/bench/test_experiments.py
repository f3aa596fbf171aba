import importlib.util
from dataclasses import fields, replace

import pytest

from afford.bench.engine.cells import Cell, _ray, run_cells
from afford.bench.engine.hooks import BaseMotion, Disturbance
from afford.bench.intra_category import objects_solved
from afford.cli.bench import parse_variants
from afford.errors import InputError
from afford.evaluation import EVAL_SEED0


def test_cell_keys_name_everything_that_changes_the_result():
    a = Cell(("T1", "T2"), "oriented", 10, "ind", 20)
    t1 = Disturbance.default("T1")
    variants = [
        Cell(("T1", "T2"), "global", 10, "ind", 20),
        Cell(("T1", "T2"), "oriented", 20, "ind", 20),
        Cell(("T1", "T2"), "oriented", 10, "ood", 20),
        Cell(("T1", "T2"), "oriented", 10, "ind", 5),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, cup=3),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, teapot=1),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, train_cup=2),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, mobile_base=True),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, mobile_base=True, base_motion=BaseMotion()),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, mobile_base=True, base_motion=BaseMotion(speed=0.02)),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, keep_steps=True),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, perception="markers"),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, seed0=200_000),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, train_seed=1),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, preset="paper"),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, epochs=3),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, epochs_share=0.5),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, noise_copies=0),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, overrides=(("n_groups", 4),)),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, disturbance=t1),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, disturbance=replace(t1, at_s=4.0)),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, disturbance=replace(t1, frame="approach")),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, disturbance=replace(t1, shift=(0.03, 0.0))),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, disturbance=replace(t1, turn_rad=0.3, undo=False)),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, disturbance=replace(t1, undo=False)),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, disturbance=Disturbance.default("T2")),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, on_jump="refuse"),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, threshold=0.95),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, time_limits=(("T1", 60.0),)),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, redo_every=3),
        Cell(("T1",), "oriented", 10, "ind", 20),
    ]
    keys = {a.key} | {c.key for c in variants}
    assert len(keys) == len(variants) + 1
    assert "/" not in a.key and " " not in a.key and a.key.startswith("T1+T2-oriented-10d-ind-20ep-")
    # every field of the cell is part of its identity, so a new field cannot be left out of the key;
    # training seed 0, no time limits, no redos and no epochs share are left out, so cells
    # measured before they were fields keep their keys
    assert set(a.identity()) == {f.name for f in fields(Cell)} - {"train_seed", "time_limits", "redo_every",
                                                                  "epochs_share"}
    assert set(replace(a, train_seed=2, time_limits=(("T2", 5),), redo_every=2, epochs_share=0.5).identity()) == {
        f.name for f in fields(Cell)}
    # equal settings give equal keys, however they were spelt
    assert Cell(["T1"], "oriented", threshold=1).key == Cell(("T1",), "oriented", threshold=1.0).key
    assert replace(t1, shift=list(t1.shift)) == t1  # a list from JSON equals the tuple


def test_the_first_evaluation_seed_changes_the_key_and_the_episodes_run():
    base, later = Cell(("T1",), "oriented"), Cell(("T1",), "oriented", seed0=EVAL_SEED0 + 7)
    assert base.key != later.key
    assert base.seed0 == EVAL_SEED0 and later.seed0 == EVAL_SEED0 + 7  # _eval_job passes it to evaluate()


def test_the_training_seed_reaches_every_sub_policy_and_names_it_apart():
    seed0, seed2 = Cell(("T1", "T2"), "oriented"), Cell(("T1", "T2"), "oriented", train_seed=2)
    assert {r.seed for r in seed0.recipes().values()} == {0} and {r.seed for r in seed2.recipes().values()} == {2}
    assert seed0.recipes()["T1"].name.endswith("-s0") and seed2.recipes()["T1"].name.endswith("-s2")
    with pytest.raises(InputError, match="training seed"):
        Cell(("T1",), "oriented", train_seed=-1)


def test_a_sub_task_trains_its_own_share_of_the_preset_s_epochs_and_its_policy_is_named_for_them():
    from afford.bench.engine.pipeline import PolicyRecipe, recipe_config
    from afford.policy import get_preset

    fast, paper = get_preset("fast").epochs, get_preset("paper").epochs
    t2, t4 = (Cell(("T2", "T4"), "oriented").recipes()[t] for t in ("T2", "T4"))
    assert t2.train_epochs == recipe_config(t2).epochs == fast and "-e" not in t2.name
    # T4 (SubTask.epochs_scale = 2) trains twice the preset's, under a name that says so, so a
    # policy trained for the preset's epochs is never reused for it
    assert t4.train_epochs == recipe_config(t4).epochs == 2 * fast and t4.name == f"T4-oriented-10demos-fast-e{2 * fast}-s0"
    assert PolicyRecipe("T4", "oriented", 10, "paper").train_epochs == 2 * paper
    # epochs a caller names stand as given, for every sub-task
    told = Cell(("T4",), "oriented", epochs=fast).recipes()["T4"]
    assert told.train_epochs == recipe_config(told).epochs == fast and told.name == f"T4-oriented-10demos-fast-e{fast}-s0"


def test_a_sub_task_trains_with_its_own_preset_unless_one_is_named_and_its_policy_is_named_for_it():
    from afford.bench.common import Settings
    from afford.bench.engine.pipeline import PolicyRecipe, preset_label, recipe_config
    from afford.policy import PRESETS, get_preset
    from afford.sim import SUBTASKS

    assert all(s.preset in PRESETS for s in SUBTASKS.values() if s.preset)  # every own preset exists
    own = Cell(("T1", "T2"), "oriented").recipes()
    # T1 (SubTask.preset = "cpu") trains cpu's network for cpu's epochs, T2 the default
    assert recipe_config(own["T1"]) == replace(get_preset("cpu"), data=recipe_config(own["T1"]).data)
    assert own["T1"].name == "T1-oriented-10demos-cpu-s0" and own["T2"].name == "T2-oriented-10demos-fast-s0"
    # a preset a caller names holds for every sub-task, T1's included
    named = Cell(("T1", "T2"), "oriented", preset="fast").recipes()
    assert {r.preset for r in named.values()} == {"fast"} and recipe_config(named["T1"]).down_dims == (32, 64)
    assert PolicyRecipe("T1", "image", 10).preset == "image"  # an image policy's own preset comes first
    assert preset_label(None, ("T1", "T2")) == "fast (T1: cpu)" and preset_label(None, ("T2",)) == "fast"
    assert preset_label("mlp", ("T1",)) == "mlp"
    assert Settings().preset is None
    with pytest.raises(InputError, match="unknown preset 'quick'"):
        Settings(preset="quick")
    with pytest.raises(ValueError, match="preset must be a preset's name or None"):
        replace(SUBTASKS["T1"], preset="")


def test_an_epochs_share_cuts_each_sub_task_s_own_epochs_and_sample_efficiency_uses_it():
    from afford.bench.sample_efficiency import SampleEfficiencyConfig, cells
    from afford.policy import get_preset

    own = {t: r.train_epochs for t, r in Cell(("T1", "T2", "T4"), "oriented").recipes().items()}
    assert own == {"T1": get_preset("cpu").epochs, "T2": get_preset("fast").epochs, "T4": 2 * get_preset("fast").epochs}
    half = Cell(("T1", "T2", "T4"), "oriented", epochs_share=0.5)
    assert {t: r.train_epochs for t, r in half.recipes().items()} == {t: round(e / 2) for t, e in own.items()}
    assert half.epochs_shown() == "60/45/90" and Cell(("T2",), "oriented").epochs_shown() == 90
    assert half.key != Cell(("T1", "T2", "T4"), "oriented").key
    assert "epochs_share" not in Cell(("T1",), "oriented").identity()  # keys of cells before it kept
    for bad in ({"epochs_share": 0}, {"epochs_share": 1.5}, {"epochs_share": 0.5, "epochs": 10}):
        with pytest.raises(InputError, match="epochs share"):
            Cell(("T1",), "oriented", **bad)
    # the equal-step budget: the smallest count trains each sub-task's own epochs, 5x the demos a fifth
    by_demos = {c.demos: c for c in cells(SampleEfficiencyConfig(demos=(10, 50), reprs=("oriented",), layouts=("ind",)))}
    assert by_demos[10] == Cell(("T1", "T2"), "oriented", 10, "ind", 20)  # Table 1's cell, shared
    assert by_demos[50].epochs_share == 0.2 and by_demos[50].epochs is None


def test_redo_demonstrations_are_a_recording_and_policies_of_their_own_for_the_sub_tasks_that_redo():
    plain, redo = Cell(("T1", "T2"), "oriented"), Cell(("T1", "T2"), "oriented", redo_every=3)
    assert redo.datasets()["T1"] == (("T1",), 0, 0, (), 3) and redo.datasets()["T2"] == plain.datasets()["T2"]
    assert redo.recipes()["T1"].name == plain.recipes()["T1"].name.replace("10demos", "10demos-redo3")
    assert redo.recipes()["T2"] == plain.recipes()["T2"]  # T2 has no redo: its policy is shared
    assert Cell(("T1",), "oriented", train_cup=2, redo_every=3).recipes()["T1"].data_tag == "c2p0-redo3"
    with pytest.raises(InputError, match="redo_every"):
        Cell(("T1",), "oriented", redo_every=-1)


def test_cells_refuse_settings_that_cannot_run():
    with pytest.raises(ValueError, match="perception must be one of"):
        Cell(("T1",), "oriented", perception="lidar")
    with pytest.raises(ValueError, match="on_jump must be one of"):
        Cell(("T1",), "oriented", on_jump="ignore")
    with pytest.raises(ValueError, match="base_motion needs mobile_base"):
        Cell(("T1",), "oriented", base_motion=BaseMotion())
    with pytest.raises(ValueError, match="disturbance of T2 needs it among the tasks"):
        Cell(("T1",), "oriented", disturbance=Disturbance.default("T2"))
    with pytest.raises(ValueError, match="no disturbance for sub-task 'T5'"):
        Disturbance.default("T5")
    with pytest.raises(ValueError, match=">= 0 seconds"):
        Disturbance.default("T1", at_s=-1.0)
    for limits in ((("T2", 30.0),), (("T1", 0.0),), (("T1", float("nan")),)):
        with pytest.raises(InputError, match="a time limit is a sub-task among"):
            Cell(("T1",), "oriented", time_limits=limits)


def test_a_cell_spec_carries_its_threshold_and_safety_mode(tmp_path):
    from afford.bench.engine.cells import cell_spec

    dirs = {"T1": tmp_path / "T1", "T2": tmp_path / "T2"}
    spec = cell_spec(Cell(("T1", "T2"), "oriented", threshold=0.95, on_jump="clamp"), dirs)
    assert [s.threshold for s in spec.subtasks] == [0.95, 0.95]
    assert spec.safety.on_jump == "clamp" and spec.subtasks[1].policy == tmp_path / "T2"
    # Without one, each sub-task switches at its own threshold (derived from the demos).
    from afford.sim.subtasks import SUBTASKS

    assert [s.threshold for s in cell_spec(Cell(("T1",), "oriented"), dirs).subtasks] == \
        [SUBTASKS["T1"].threshold]


def test_a_cell_spec_gives_a_sub_task_the_time_the_cell_names_and_the_others_their_own(tmp_path):
    from afford.bench.engine.cells import cell_spec
    from afford.sim import CONTROL_DT
    from afford.sim.subtasks import SUBTASKS

    dirs = {"T1": tmp_path / "T1", "T2": tmp_path / "T2"}
    own = [s.time_limit for s in cell_spec(Cell(("T1", "T2"), "oriented"), dirs).subtasks]
    assert own == [SUBTASKS["T1"].max_steps * CONTROL_DT, SUBTASKS["T2"].max_steps * CONTROL_DT]
    longer = cell_spec(Cell(("T1", "T2"), "oriented", time_limits=(("T1", 90),)), dirs)
    assert [s.time_limit for s in longer.subtasks] == [90.0, own[1]]


def test_policies_are_shared_between_cells_that_need_the_same_training():
    ind = Cell(("T1", "T2"), "oriented", 10, "ind")
    ood = Cell(("T1", "T2"), "oriented", 10, "ood")
    t1 = Cell(("T1",), "oriented", 10, "ood")
    assert ind.recipes() == ood.recipes()
    assert ind.recipes()["T1"] == t1.recipes()["T1"]
    assert Cell(("T1",), "oriented", 20).recipes()["T1"] != t1.recipes()["T1"]
    # one recording per sub-task and object set, whatever the demo count
    assert Cell(("T1",), "oriented", 50).datasets() == t1.datasets()
    assert Cell(("T1",), "oriented", 10, train_cup=2).datasets() != t1.datasets()


def test_backends(tmp_path, monkeypatch):
    monkeypatch.setenv("AFFORD_BENCH_BACKEND", "slurm")
    with pytest.raises(ValueError, match="unknown bench backend 'slurm'"):
        run_cells(tmp_path, [])
    if importlib.util.find_spec("ray") is None:
        with pytest.raises(ValueError, match=r"pip install 'afford\[ray\]'"):
            _ray()


def test_variant_lists():
    assert parse_variants("1-3,7", 12, "cup") == [1, 2, 3, 7]
    with pytest.raises(ValueError, match="cup variants must be in 0..11"):
        parse_variants("10-12", 12, "cup")
    with pytest.raises(ValueError, match="bad cup variant list"):
        parse_variants("a-b", 12, "cup")


def test_failure_reason_names_the_failed_sub_task_and_its_outcome():
    from afford.evaluation import failure_reason

    assert failure_reason({"T1": "success", "T2": "success"}, "completed") is None
    assert failure_reason({"T1": "success", "T2": "knocked_over"}, "completed") == "T2: knocked_over"
    assert failure_reason({"T1": "joint_limit"}, "T1: time_limit") == "T1: joint_limit"
    assert failure_reason({"T1": "timeout"}, "T1: stopped: 20 consecutive refused actions (x)") == (
        "T1: timeout (stopped after refused actions)")
    # issue 61.15: judged a success, but its progress never crossed the switch: not "not reached"
    assert failure_reason({"T1": "success"}, "T1: time_limit") == "T1: succeeded but never switched (time_limit)"
    assert failure_reason({}, "T1: time_limit") == "T1: not reached"


def _record(k, n, *failures):
    """A cell record with ``k`` successes of ``n`` and the given (outcomes, stop_reason) failures."""
    outcomes = [{"success": True, "outcomes": {}, "stop_reason": "completed"}] * k
    outcomes += [{"success": False, "outcomes": o, "stop_reason": r} for o, r in failures]
    assert len(outcomes) == n
    return {"successes": k, "episodes": n, "outcomes": outcomes}


def test_failure_modes_class_safety_stops_apart_from_stagnation():
    from afford.bench.failure_modes import LABELS, classify, failure_shares, share_cells

    refused = "T1: stopped: 20 consecutive refused actions (x)"
    records = [
        _record(1, 4, ({"T1": "joint_limit"}, "T1: time_limit"), ({"T1": "timeout"}, "T1: time_limit"),
                ({"T1": "timeout"}, refused)),
        _record(0, 2, ({"T1": "success", "T2": "knocked_over"}, "completed"), ({"T1": "timeout"}, refused)),
    ]
    assert classify("T1: timeout (stopped after refused actions)") == "safety stop"
    assert classify("T1: timeout") == "out of distribution" and classify("T2: joint_limit") == "joint limit"
    wins, n, classes = failure_shares(records)
    assert (wins, n) == (1, 6)
    assert classes == {"joint limit": 1, "out of distribution": 1, "safety stop": 2, "knocked_over": 1}
    cells = share_cells(wins, n, classes)
    assert dict(zip(LABELS, cells, strict=False)) == {
        "joint limit": "20.0%", "out of distribution": "20.0%", "tracking error": "0.0%", "safety stop": "40.0%"}
    assert cells[-1] == "knocked_over: 1"


def test_failure_counts_name_the_failed_subtask_when_asked():
    from afford.bench.common import failure_counts

    record = _record(1, 4, ({"T3": "success", "T4": "joint_limit"}, "T4: time_limit"),
                     ({"T3": "success", "T4": "timeout", "T5": "success"}, "completed"),
                     ({"T3": "timeout"}, "T3: time_limit"))
    assert failure_counts(record) == {"joint_limit": 1, "timeout": 2}
    assert failure_counts(record, by_subtask=True) == {"T4: joint_limit": 1, "T4: timeout": 1,
                                                       "T3: timeout": 1}


def test_intra_category_counts_objects_solved_in_at_least_half_their_episodes():
    records = [_record(k, 5, *[({"T1": "timeout"}, "T1: time_limit")] * (5 - k)) for k in (3, 2, 0, 5)]
    tasks = ["cup_rearrangement", "cup_rearrangement", "cup_rearrangement", "utilise_teapot"]
    assert objects_solved(tasks, records) == {"cup_rearrangement": (1, 3), "utilise_teapot": (1, 1)}
    assert objects_solved(["add_sugar"], [_record(1, 2, ({"T6": "timeout"}, "T6: time_limit"))]) == {
        "add_sugar": (1, 1)}  # exactly half counts


def test_intra_category_pools_every_unseen_object_of_a_category_in_one_row(tmp_path, monkeypatch):
    from afford.bench import intra_category
    from afford.bench.common import Settings

    timeout = ({"T1": "timeout"}, "T1: time_limit")
    records = [_record(3, 5, *[timeout] * 2), _record(1, 5, *[timeout] * 4), _record(5, 5)]
    monkeypatch.setattr(Settings, "run_cells", lambda self, cells: records[:len(cells)])
    config = intra_category.IntraCategoryConfig(cups=(1, 2), teapots=(1,), settings=Settings(
        episodes=5, out=str(tmp_path), allow_dirty=True))
    md = intra_category.run(config)
    rows = {(r[0], r[1]): r[2] for r in _csv_rows(md.with_suffix(".csv"))}
    assert rows[("(T1+T2) cup rearrangement", "all unseen cups")].endswith("(4/10)")
    assert rows[("(T3+T4+T5) utilise teapot", "all unseen teapots")].endswith("(5/5)")


def _csv_rows(path):
    import csv

    with path.open(newline="") as f:
        return list(csv.reader(f))[1:]


def test_a_cell_another_bench_finished_meanwhile_is_taken_not_evaluated_again(tmp_path, monkeypatch):
    # Two benches on one cache: this one listed the cell as to do, then trained while the
    # other evaluated it. Its evaluation job must take that record, not run it again.
    import json

    from afford.bench.engine import provenance
    from afford.bench.engine.cells import _eval_job
    from afford.policy.checkpoint import CheckpointError

    cell = Cell(("T1",), "oriented", 2, "ind", 1)
    finished = {"cell": cell.identity(), "key": cell.key, "episodes": 1, "successes": 1, "outcomes": [],
                "wall_s": 1.0, "provenance": provenance.stamp("evaluation", wall_s=1.0)}
    (tmp_path / "cells").mkdir()
    (tmp_path / "cells" / f"{cell.key}.json").write_text(json.dumps(finished))
    no_policy = {"T1": str(tmp_path / "no-policy")}  # evaluating would have to load it
    assert _eval_job((str(tmp_path), cell, no_policy, False)) == finished

    # made by other evaluation code: evaluated again, unless stale records may be reused
    monkeypatch.setattr(provenance, "source_hash", lambda scope: "other code")
    assert _eval_job((str(tmp_path), cell, no_policy, True)) == finished
    with pytest.raises(CheckpointError, match="no-policy"):
        _eval_job((str(tmp_path), cell, no_policy, False))


def test_the_training_bar_counts_no_epochs_of_a_stale_policy_waiting_to_be_set_aside(tmp_path):
    import json

    from afford.bench.engine import provenance
    from afford.bench.engine.cells import _epochs_done
    from afford.bench.engine.pipeline import write_stamp

    folder = tmp_path / "T2-oriented-10demos-fast-s0"
    (folder / "checkpoint").mkdir(parents=True)
    (folder / "checkpoint" / "config.json").write_text(json.dumps({"epoch": 90, "complete": True}))
    write_stamp(folder / "provenance.json", provenance.stamp("training"))
    assert _epochs_done(folder) == 90
    stale = {**provenance.stamp("training"), "source_sha256": "0" * 16}  # trained by other code
    write_stamp(folder / "provenance.json", stale)
    assert _epochs_done(folder) == 0


def test_a_cell_pairs_the_image_representation_with_an_image_preset_only():
    with pytest.raises(InputError, match="representation 'image' and preset 'fast' do not go together"):
        Cell(("T1",), "image", 10, preset="fast")
    assert Cell(("T1",), "image", 10).recipes()["T1"].preset == "image"  # named none: the image preset
    with pytest.raises(InputError, match="representation 'oriented' and preset 'image' do not go together"):
        Cell(("T1",), "oriented", 10, preset="image")
    image = Cell(("T1",), "image", 10, preset="image")
    assert image.datasets() == {"T1": (("T1",), 0, 0, (48, 64), 0)}  # its recording has camera frames
    assert Cell(("T1",), "oriented", 10).datasets() == {"T1": (("T1",), 0, 0, (), 0)}


@pytest.mark.parametrize("workers", [1, 2])
def test_a_failing_job_does_not_stop_the_others_and_its_error_comes_out_as_it_is(workers):
    import math

    from afford.bench.engine.cells import _map

    ran = []

    def job(x):  # in this process: it can say which jobs ran
        ran.append(x)
        return math.sqrt(x)

    fn = job if workers == 1 else math.sqrt  # a pool needs a function it can send to its workers
    with pytest.raises(ValueError, match="math domain error") as info:
        _map(fn, [4.0, -1.0, -2.0, 9.0], workers, "evaluate", False)
    assert "2 of 4 evaluate jobs failed; the others finished" in info.value.__notes__
    if workers == 1:
        assert ran == [4.0, -1.0, -2.0, 9.0]
    assert _map(fn, [4.0, 9.0], workers, "evaluate", False) == [2.0, 3.0]
