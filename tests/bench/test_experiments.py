import importlib.util

import pytest

from afford.bench.experiments import Cell, _pool, run_cells
from afford.bench.intra_category import parse_variants


def test_cell_keys_name_everything_that_changes_the_result():
    a = Cell(("T1", "T2"), "oriented", 10, "ind", 20)
    variants = [
        Cell(("T1", "T2"), "global", 10, "ind", 20),
        Cell(("T1", "T2"), "oriented", 20, "ind", 20),
        Cell(("T1", "T2"), "oriented", 10, "ood", 20),
        Cell(("T1", "T2"), "oriented", 10, "ind", 5),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, cup=3),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, mobile_base=True),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, tags=("keep_steps",)),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, disturbance=(3.0, 0.03, -0.03, 0.87, "world", "T1")),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, disturbance=(4.0, 0.03, -0.03, 0.87, "world", "T1")),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, disturbance=(4.0, 0.03, -0.03, 0.87, "approach", "T1")),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, disturbance=(4.0, 0.03, -0.03, 0.87, "approach", "T2")),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, on_jump="clamp"),
        Cell(("T1", "T2"), "oriented", 10, "ind", 20, threshold=0.95),
        Cell(("T1",), "oriented", 10, "ind", 20),
    ]
    keys = {a.key} | {c.key for c in variants}
    assert len(keys) == len(variants) + 1
    assert "/" not in a.key and " " not in a.key
    # T1 in the world frame, the first disturbance offered, keeps the keys cells were cached under
    assert variants[7].key.endswith("dist3s3x-3cm50deg")
    assert "distT24s" in variants[10].key


def test_a_cell_spec_carries_its_threshold_and_safety_mode(tmp_path):
    from afford.bench.experiments import cell_spec

    dirs = {"T1": tmp_path / "T1", "T2": tmp_path / "T2"}
    spec = cell_spec(Cell(("T1", "T2"), "oriented", threshold=0.95, on_jump="clamp"), dirs)
    assert [s.threshold for s in spec.subtasks] == [0.95, 0.95]
    assert spec.safety.on_jump == "clamp" and spec.subtasks[1].policy == tmp_path / "T2"
    # Without one, each sub-task switches at the shipped specs' threshold (derived from the demos).
    from afford.compose.thresholds import shipped_thresholds

    assert [s.threshold for s in cell_spec(Cell(("T1",), "oriented"), dirs).subtasks] == \
        [shipped_thresholds()["T1"]]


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
            _pool(2, "ray")


def test_variant_lists():
    assert parse_variants("1-3,7", 12, "cup") == [1, 2, 3, 7]
    with pytest.raises(ValueError, match="cup variants must be in 0..11"):
        parse_variants("10-12", 12, "cup")
    with pytest.raises(ValueError, match="bad cup variant list"):
        parse_variants("a-b", 12, "cup")


def test_failure_reason_names_the_failed_sub_task_and_its_outcome():
    from afford.bench.pipeline import failure_reason

    assert failure_reason({"T1": "success", "T2": "success"}, "completed") is None
    assert failure_reason({"T1": "success", "T2": "knocked_over"}, "completed") == "T2: knocked_over"
    assert failure_reason({"T1": "joint_limit"}, "T1: time_limit") == "T1: joint_limit"
    assert failure_reason({"T1": "timeout"}, "T1: stopped: 20 consecutive refused actions (x)") == (
        "T1: timeout (stopped after refused actions)")
