"""`afford dataset check` catches each staged corruption with a line naming where."""

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from afford.cli.main import main
from afford.data import make_synthetic_episode, write_episodes
from afford.data.check import check_dataset
from afford.data.storage import data_relpath

DATA = "data/chunk-000/file-000.parquet"  # all three episodes are packed in it


@pytest.fixture
def ds(tmp_path):
    root = tmp_path / "ds"
    write_episodes(root, [make_synthetic_episode(i, tasks=("T1", "T2"), steps_per_task=10) for i in range(3)])
    return root


def _rewrite(root, episode, fn):
    """Apply ``fn`` to one episode's rows of the packed data file and write it back."""
    path = root / data_relpath(0)
    table = pq.read_table(path)
    ep = table.column("episode_index").to_numpy()
    parts = [table.filter(pa.array(ep == e)) for e in sorted(set(ep.tolist()))]
    parts[episode] = fn(parts[episode])
    new = pa.concat_tables(parts, promote_options="permissive")
    pq.write_table(new.replace_schema_metadata(table.schema.metadata), path)


def _set_pose(table, column, step, fn):
    flat = table.column(column).combine_chunks().flatten().to_numpy().copy().reshape(-1, 4, 4)
    flat[step] = fn(flat[step])
    arr = pa.FixedSizeListArray.from_arrays(pa.array(flat.reshape(-1)), 16)
    return table.set_column(table.column_names.index(column), column, arr)


def _lines(root):
    return [str(p) for p in check_dataset(root)]


def test_clean_dataset_passes_and_cli_exits_zero(ds, capsys):
    assert check_dataset(ds) == []
    assert main(["dataset", "check", str(ds)]) == 0
    assert "OK (3 episodes" in capsys.readouterr().out


def test_truncated_parquet(ds, capsys):
    path = ds / data_relpath(0)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    lines = _lines(ds)
    assert len(lines) == 3
    assert lines[1].startswith("episode 1: cannot read data file data/chunk-000/file-000.parquet")
    assert main(["dataset", "check", str(ds)]) == 1
    assert "episode 1: cannot read data file" in capsys.readouterr().out


def test_nan_pose(ds):
    _rewrite(ds, 2, lambda t: _set_pose(t, "X_WE", 5, lambda X: X * np.nan))
    lines = _lines(ds)
    assert len(lines) == 1
    assert lines[0].startswith(f"{DATA}: episode 2, step 5, field X_WE: pose contains NaN or inf")


def test_non_orthonormal_rotation(ds):
    def squash(X):
        X = X.copy()
        X[:3, 0] *= 1.1
        return X
    _rewrite(ds, 0, lambda t: _set_pose(t, "tool.spout", 3, squash))
    _rewrite(ds, 0, lambda t: _set_pose(t, "affordance.cup_rim", 7, lambda X: X @ np.diag([1, 1, -1, 1.0])))
    lines = _lines(ds)
    assert len(lines) == 2
    assert lines[0].startswith(f"{DATA}: episode 0, step 3, field tool.spout: rotation is not orthonormal")
    assert lines[1] == f"{DATA}: episode 0, step 7, field affordance.cup_rim: rotation is a reflection (det -1)"


def test_missing_field(ds):
    path = ds / DATA
    table = pq.read_table(path)
    pq.write_table(table.drop_columns(["affordance.mug_handle"]), path)
    lines = _lines(ds)
    assert f"{DATA}: field affordance.mug_handle: missing field (declared in meta/info.json features)" in lines


def test_shape_mismatch(ds):
    def shorter_q(t):
        q = t.column("q").combine_chunks().flatten().to_numpy().reshape(-1, 7)[:, :6]
        arr = pa.FixedSizeListArray.from_arrays(pa.array(q.reshape(-1)), 6)
        return t.set_column(t.column_names.index("q"), "q", arr)
    _rewrite(ds, 2, shorter_q)
    lines = _lines(ds)
    assert lines == [f"{DATA}: episode 2, step 0, field q: shape mismatch: expected [7] (7 values), got 6 values"]


def test_time_and_label_problems(ds):
    def bad(t):
        ts = t.column("timestamp").to_numpy().copy()
        ts[4] = ts[2]
        labels = t.column("subtask").to_pylist()
        labels[6] = "T9"
        t = t.set_column(t.column_names.index("timestamp"), "timestamp", pa.array(ts))
        return t.set_column(t.column_names.index("subtask"), "subtask", pa.array(labels))
    _rewrite(ds, 1, bad)
    lines = _lines(ds)
    assert f"{DATA}: episode 1, step 4, field timestamp: time is not increasing: 0.3 -> 0.2" in lines
    assert f"{DATA}: episode 1, step 6, field subtask: sub-task label 'T9' is not one of ['T1', 'T2']" in lines
    assert f"{DATA}: episode 1, step 4, field timestamp: timestamp 0.2 s is off the 1/fps grid by -0.2 s " \
           "(expected 0.4 s at 10 fps; LeRobot's tolerance is 0.0001 s)" in lines
    assert len(lines) == 3


@pytest.mark.parametrize("change, expect", [
    # jitter above LeRobot's 1e-4 s at one step only
    (lambda ts: ts + np.where(np.arange(len(ts)) == 7, 3e-4, 0.0),
     ["step 7, field timestamp: timestamp 0.7003 s is off the 1/fps grid by +0.0003 s (expected 0.7 s"]),
    # a dropped frame: every later step is off the grid (capped at 5 + a summary line)
    (lambda ts: ts + np.where(np.arange(len(ts)) >= 12, 0.1, 0.0),
     ["step 12, field timestamp: timestamp 1.3 s is off the 1/fps grid by +0.1 s", "step 16, field timestamp",
      "field timestamp: ... and 3 more steps with this problem"]),
    # regular but not starting at 0
    (lambda ts: ts + 0.5, ["step 0, field timestamp: timestamp starts at 0.5 s, not 0"]),
])
def test_timestamps_off_lerobots_grid(ds, change, expect):
    def shift(t):
        ts = change(t.column("timestamp").to_numpy().copy())
        return t.set_column(t.column_names.index("timestamp"), "timestamp", pa.array(ts))
    _rewrite(ds, 2, shift)
    lines = _lines(ds)
    for e in expect:
        assert any(line.startswith(f"{DATA}: episode 2, {e}") for line in lines), (e, lines)
    assert all(line.startswith(f"{DATA}: episode 2, ") for line in lines), lines
    # within the tolerance is fine
    _rewrite(ds, 2, lambda t: t.set_column(t.column_names.index("timestamp"), "timestamp",
                                           pa.array(np.arange(t.num_rows) / 10 + 5e-5)))
    assert _lines(ds) == []


def test_video_span_inconsistent_with_episode_length(tmp_path):
    root = _video_dataset(tmp_path)
    assert _lines(root) == []
    path = root / "meta/episodes/chunk-000/file-000.parquet"
    table = pq.read_table(path)
    col = "videos/observation.images.front/to_timestamp"
    table = table.set_column(table.column_names.index(col), col, pa.array([0.6, 0.55]))
    col = "videos/observation.images.front/from_timestamp"
    table = table.set_column(table.column_names.index(col), col, pa.array([0.03, 0.0]))
    pq.write_table(table, path)
    lines = _lines(root)
    name = "meta/episodes/chunk-000/file-000.parquet"
    assert f"{name}: episode 0, field videos/observation.images.front/from_timestamp: from_timestamp 0.03 s " \
           "is not the time of a frame (k / fps at 10 fps, within 0.0001 s)" in lines
    assert f"{name}: episode 0, field videos/observation.images.front/to_timestamp: from_timestamp..to_timestamp " \
           "0.03..0.6 s spans 0.57 s, but 6 steps at 10 fps take 0.6 s" in lines
    assert f"{name}: episode 1, field videos/observation.images.front/to_timestamp: from_timestamp..to_timestamp " \
           "0..0.55 s spans 0.55 s, but 6 steps at 10 fps take 0.6 s" in lines


def test_many_bad_steps_are_capped(ds):
    def all_nan(t):
        for s in range(20):
            t = _set_pose(t, "X_WE_target", s, lambda X: X * np.nan)
        return t
    _rewrite(ds, 0, all_nan)
    lines = _lines(ds)
    assert len(lines) == 6
    assert lines[-1] == f"{DATA}: episode 0, field X_WE_target: ... and 15 more steps with this problem"


def test_missing_metadata_and_counts(ds):
    info = json.loads((ds / "meta/info.json").read_text())
    info["total_frames"] = 5
    (ds / "meta/info.json").write_text(json.dumps(info))
    assert _lines(ds) == ["meta/info.json: field total_frames: is 5, but the dataset holds 60"]
    (ds / "meta/info.json").unlink()
    assert _lines(ds)[0] == "meta/info.json: missing: not a dataset directory"


def test_unlisted_file_unexpected_field_and_corrupt_episode_table(ds):
    import shutil

    shutil.copy(ds / data_relpath(0), ds / data_relpath(9))
    path = ds / DATA
    table = pq.read_table(path)
    pq.write_table(table.append_column("extra_col", pa.array(np.zeros(table.num_rows))), path)
    lines = _lines(ds)
    assert f"{DATA}: field extra_col: unexpected field (not in meta/info.json features)" in lines
    assert "data/chunk-000/file-009.parquet: data file with episodes [0, 1, 2] that the episode table " \
        "does not list (an interrupted recording; `afford collect` adopts it on resume)" in lines
    meta = ds / "meta/episodes/chunk-000/file-000.parquet"
    meta.write_bytes(meta.read_bytes()[:100])
    assert _lines(ds)[0].startswith("meta/episodes/chunk-000/file-000.parquet: cannot read (truncated or corrupt?)")


def _video_dataset(tmp_path):
    root = tmp_path / "vid"
    eps = [make_synthetic_episode(i, tasks=("T1",), steps_per_task=6) for i in range(2)]
    for ep in eps:
        ep.images = {"front": np.full((ep.length, 16, 16, 3), 60 + 40 * ep.seed, np.uint8)}
    write_episodes(root, eps)
    return root


def _edit_json(path, fn):
    value = json.loads(path.read_text())
    fn(value)
    path.write_text(json.dumps(value))


def _set_episode_column(root, column, values):
    path = root / "meta/episodes/chunk-000/file-000.parquet"
    table = pq.read_table(path)
    table = table.set_column(table.column_names.index(column), column, pa.array(values, type=pa.int64()))
    pq.write_table(table, path)


@pytest.mark.parametrize("fps", [0, None, -10])
def test_a_bad_fps_with_videos_is_a_problem_not_a_crash(fps, tmp_path):
    """Issue 61.9: fps 0 or null with videos raised (ZeroDivisionError, TypeError)."""
    root = _video_dataset(tmp_path)
    _edit_json(root / "meta/info.json", lambda i: i.update(fps=fps))
    lines = _lines(root)
    assert f"meta/info.json: field fps: must be a positive number, got {fps!r}" in lines, lines


def test_malformed_metadata_is_a_problem_not_a_crash(ds, capsys):
    """Issue 61.9: a ragged stats mean, a null data/chunk_index, info.json as a directory."""
    stats = ds / "meta/stats.json"
    _edit_json(stats, lambda s: s["observation.state"].update(mean=[[1.0], [2.0, 3.0]]))
    assert any("field observation.state: mean is not a regular array of numbers" in line for line in _lines(ds))
    _set_episode_column(ds, "data/chunk_index", [0, None, 0])
    lines = _lines(ds)
    assert "meta/episodes/chunk-000/file-000.parquet: episode 1, field data/chunk_index: row 1: must be a whole " \
           "number >= 0, got None" in lines, lines
    (ds / "meta/info.json").unlink()
    (ds / "meta/info.json").mkdir()
    assert _lines(ds) == ["meta/info.json: cannot read it (Is a directory)"]
    assert main(["dataset", "check", str(ds)]) == 1 and "Is a directory" in capsys.readouterr().out


def test_a_collect_log_that_is_not_one_is_refused_in_one_line(ds, capsys):
    """Issue 61.9: meta/collect.json holding a list crashed `dataset info` and a resumed collect."""
    from afford.data.record import _read_log

    (ds / "meta/collect.json").write_text("[1, 2]")
    assert main(["dataset", "info", str(ds)]) == 2
    err = capsys.readouterr().err
    assert "collect.json: must hold a JSON object, got list" in err and len(err.strip().splitlines()) == 1, err
    with pytest.raises(ValueError, match="collect.json: must hold a JSON object, got list"):
        _read_log(ds)
    (ds / "meta/collect.json").write_text('{"attempts": [{"seed": "one"}]}')
    with pytest.raises(ValueError, match="attempt #1 must be an object with a whole-number seed"):
        _read_log(ds)


def test_data_path_is_the_one_training_reads(ds, tmp_path):
    """Issue 61.10: info.json's data_path could point outside the dataset at a clean copy, so
    the check read files that training (which reads the fixed layout) never reads."""
    import shutil

    shutil.copytree(ds, tmp_path / "clean")
    (ds / DATA).write_bytes((ds / DATA).read_bytes()[:100])  # the file training reads: corrupt
    _edit_json(ds / "meta/info.json",
               lambda i: i.update(data_path="../clean/data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"))
    lines = _lines(ds)
    assert any(line.startswith("meta/info.json: field data_path: is '../clean/") for line in lines), lines
    assert any(f"cannot read data file {DATA}" in line for line in lines), lines


def test_a_gap_in_the_episode_indices_is_a_problem(ds):
    """Issue 61.10: episodes 0, 1, 3 checked OK."""
    path = ds / "meta/episodes/chunk-000/file-000.parquet"
    table = pq.read_table(path)
    table = table.set_column(table.column_names.index("episode_index"), "episode_index",
                             pa.array([0, 1, 3], type=table.schema.field("episode_index").type))
    pq.write_table(table, path)
    _rewrite(ds, 2, lambda t: t.set_column(t.column_names.index("episode_index"), "episode_index",
                                           pa.array([3] * t.num_rows, type=t.schema.field("episode_index").type)))
    lines = _lines(ds)
    assert any("episode indices must run 0..2 (LeRobot reads episode k at row k), but [2] is missing" in line
               for line in lines), lines
