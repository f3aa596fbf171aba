"""Round trip of the on-disk format, readers other than ours, atomic writes and resume."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from afford.data import Dataset, DatasetWriter, make_synthetic_episode, write_episodes
from afford.data.check import check_dataset
from afford.data.storage import data_relpath
from afford.frames import make_representation

SRC = Path(__file__).resolve().parents[2] / "src"


def _assert_same(a, b):
    for name in ("timestamp", "X_WE", "X_WE_target", "gripper", "gripper_cmd", "q", "X_WB"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.tools.keys() == b.tools.keys() and a.affordances.keys() == b.affordances.keys()
    for k in a.tools:
        np.testing.assert_array_equal(a.tools[k], b.tools[k])
    for k in a.affordances:
        np.testing.assert_array_equal(a.affordances[k], b.affordances[k])
    assert list(a.subtask) == list(b.subtask)
    assert a.meta() == b.meta()


def test_round_trip_is_exact(tmp_path):
    eps = [make_synthetic_episode(i, tasks=("T1", "T2"), steps_per_task=(20, 30)) for i in range(3)]
    assert write_episodes(tmp_path, eps) == [0, 1, 2]
    ds = Dataset(tmp_path)
    assert len(ds) == 3 and ds.fps == 10.0
    for i, ep in enumerate(eps):
        back = ds.episode(i)
        assert back.index == i
        _assert_same(ep, back)
    info = json.loads((tmp_path / "meta/info.json").read_text())
    assert info["total_episodes"] == 3
    assert info["total_frames"] == sum(e.length for e in eps)
    assert info["features"]["X_WE"]["shape"] == [16]
    assert info["features"]["q"]["shape"] == [7]
    assert info["features"]["observation.state"]["shape"] == [make_representation("oriented").state_dim]
    assert info["features"]["action"]["shape"] == [11]
    assert info["total_tasks"] == 2
    afford = json.loads((tmp_path / "meta/afford.json").read_text())
    assert set(afford["subtasks"]) == {"T1", "T2"} and afford["representation"] == "oriented"
    # All three episodes packed in one data file, as LeRobot does.
    assert sorted(p.name for p in (tmp_path / "data").rglob("*.parquet")) == ["file-000.parquet"]
    assert check_dataset(tmp_path) == []


def test_episodes_pack_into_files_up_to_the_size_limit(tmp_path):
    eps = [make_synthetic_episode(i, steps_per_task=40) for i in range(5)]
    with DatasetWriter(tmp_path, data_files_size_in_mb=0.06) as w:  # two episodes per file
        for ep in eps:
            w.add_episode(ep)
    files = sorted(str(p.relative_to(tmp_path)) for p in (tmp_path / "data").rglob("*.parquet"))
    assert len(files) == 3
    ds = Dataset(tmp_path)
    assert [(r["data/file_index"], r["dataset_from_index"]) for r in ds.episodes][0] == (0, 0)
    for i, ep in enumerate(eps):
        _assert_same(ep, ds.episode(i))
    df = pd.read_parquet(tmp_path / "data")
    assert df["index"].tolist() == list(range(200))
    assert check_dataset(tmp_path) == []


def test_state_and_action_are_the_default_representation(tmp_path):
    from afford.data import load_training_windows

    ep = make_synthetic_episode(0, tasks=("T1", "T2"), steps_per_task=(20, 30))
    write_episodes(tmp_path, [ep])
    df = pd.read_parquet(tmp_path / "data")
    state = np.stack(df["observation.state"].to_numpy())
    action = np.stack(df["action"].to_numpy())
    assert state.dtype == np.float32 and state.shape == (ep.length, make_representation("oriented").state_dim) and action.shape == (ep.length, 11)
    # Same numbers as the training windows (obs of step t = its state; the window's action at
    # its latest observation step = that step's action, since the reference is that step's).
    w = load_training_windows(tmp_path, representation="oriented", task="T2", noise_copies=0)
    t = int(w.step_index[3])
    np.testing.assert_allclose(w.obs[3, -1], state[t], atol=1e-6)
    np.testing.assert_allclose(w.actions[3, 1], action[t], atol=1e-6)
    assert action[ep.segments("T2")[0][1], -1] == 0.0 and action[-1, -1] == 1.0  # progress


def test_environment_state_is_the_affordance_in_the_reference_frame(tmp_path):
    """``observation.environment_state``, where LeRobot's policies look for the object: the
    sub-task's affordance seen from the frame the state is in (p_RA, R_RA as 6D)."""
    from afford.frames import (
        invert_pose,
        make_representation,
        rot6d_from_matrix,
        seen_affordances,
        seen_tools,
    )

    ep = make_synthetic_episode(0, tasks=("T1", "T2"), steps_per_task=(20, 30))
    write_episodes(tmp_path, [ep])
    info = json.loads((tmp_path / "meta/info.json").read_text())
    assert info["features"]["observation.environment_state"]["shape"] == [9]
    env = np.stack(pd.read_parquet(tmp_path / "data")["observation.environment_state"].to_numpy())
    state = np.stack(pd.read_parquet(tmp_path / "data")["observation.state"].to_numpy())
    rep = make_representation("oriented")
    for label, s, e in ep.segments():
        spec = ep.subtasks[label]
        X_WA = seen_affordances(ep.affordances[spec["affordance"]][s:e], ep.X_WE[s:e], ep.gripper[s:e])
        X_WT = seen_tools(ep.tools[spec["tool"]][s:e], ep.X_WE[s:e], ep.gripper[s:e])
        anchor = rep.anchor(X_WA[0], X_WT[0, :3, 3])
        X_RA = invert_pose(rep.reference(anchor, X_WA, ep.X_WE[s:e])) @ X_WA
        np.testing.assert_allclose(env[s:e, :3], X_RA[:, :3, 3], atol=1e-6)
        np.testing.assert_allclose(env[s:e, 3:], rot6d_from_matrix(X_RA[:, :3, :3]), atol=1e-6)
    np.testing.assert_allclose(env[:, 3:], state[:, 10:16], atol=1e-6)  # R_RA, as the state has it
    assert np.abs(env[:, :3]).max() < 1e-6  # nothing carried here: the origin follows the affordance


def test_task_strings_are_the_sub_tasks_instructions(tmp_path):
    ep = make_synthetic_episode(0, tasks=("T1", "T2"), steps_per_task=(20, 30))
    ep.subtasks["T1"]["instruction"] = "Pick up the mug by its handle."
    write_episodes(tmp_path, [ep])
    tasks = pd.read_parquet(tmp_path / "meta/tasks.parquet")
    assert tasks.index.tolist() == ["Pick up the mug by its handle.", "T2"]  # no instruction: the label
    rows = pd.read_parquet(tmp_path / "data")
    assert [tasks.index[i] for i in rows["task_index"]] == [
        "Pick up the mug by its handle." if s == "T1" else "T2" for s in rows["subtask"]]
    assert pd.read_parquet(tmp_path / "meta/episodes")["tasks"][0].tolist() == ["Pick up the mug by its handle.", "T2"]
    back = Dataset(tmp_path).episode(0)
    assert list(back.subtask) == list(ep.subtask) and back.subtasks["T1"]["instruction"].startswith("Pick up")
    assert check_dataset(tmp_path) == []


def test_plain_pandas_reads_steps_and_metadata(tmp_path):
    eps = [make_synthetic_episode(i, steps_per_task=12) for i in range(2)]
    write_episodes(tmp_path, eps)
    df = pd.read_parquet(tmp_path / "data")
    assert len(df) == 24
    assert df["episode_index"].tolist() == [0] * 12 + [1] * 12
    assert df["frame_index"].tolist() == list(range(12)) * 2
    assert df["index"].tolist() == list(range(24))
    X = np.stack(df["X_WE"].to_numpy()).reshape(-1, 4, 4)
    np.testing.assert_array_equal(X[12:], eps[1].X_WE)
    meta = pd.read_parquet(tmp_path / "meta/episodes")
    assert meta["length"].tolist() == [12, 12]
    assert meta["dataset_from_index"].tolist() == [0, 12]


def test_hf_datasets_reads_steps(tmp_path):
    datasets = pytest.importorskip("datasets")
    write_episodes(tmp_path, [make_synthetic_episode(0, steps_per_task=9)])
    files = sorted(str(p) for p in (tmp_path / "data").rglob("*.parquet"))
    d = datasets.load_dataset("parquet", data_files=files, split="train")
    assert len(d) == 9 and len(d[0]["X_WE"]) == 16


def test_writer_rejects_mismatched_episodes(tmp_path):
    write_episodes(tmp_path, [make_synthetic_episode(0, steps_per_task=5)])
    other = make_synthetic_episode(1, steps_per_task=5, fps=20.0)
    with pytest.raises(ValueError, match="fps"):
        write_episodes(tmp_path, [other])
    fewer = make_synthetic_episode(2, steps_per_task=5)
    fewer.q = None
    with pytest.raises(ValueError, match="features differ.*'q'"):
        write_episodes(tmp_path, [fewer])
    bad = make_synthetic_episode(3, steps_per_task=5)
    bad.X_WE[2, 0, 0] = np.nan
    with pytest.raises(ValueError, match="X_WE at step 2 contains NaN"):
        write_episodes(tmp_path, [bad])
    assert len(Dataset(tmp_path)) == 1


def test_second_writer_is_refused_while_one_is_open(tmp_path):
    with DatasetWriter(tmp_path):
        with pytest.raises(ValueError, match="another process"):
            DatasetWriter(tmp_path)
    DatasetWriter(tmp_path).close()  # released


def test_landed_but_unlisted_episode_is_adopted_and_temp_files_dropped(tmp_path):
    eps = [make_synthetic_episode(i, steps_per_task=8) for i in range(3)]
    write_episodes(tmp_path, eps)
    # Simulate a crash after episode 2's data landed but before the metadata update,
    # with a half-written temporary file of a next episode lying around.
    meta = pq.read_table(tmp_path / "meta/episodes/chunk-000/file-000.parquet")
    pq.write_table(meta.slice(0, 2), tmp_path / "meta/episodes/chunk-000/file-000.parquet")
    tmp = tmp_path / (data_relpath(3) + ".tmp")
    tmp.write_bytes(b"PAR1 half")
    assert len(Dataset(tmp_path)) == 2
    with DatasetWriter(tmp_path) as w:
        assert [r["episode_index"] for r in w.episodes] == [0, 1, 2]
    assert not tmp.exists()
    ds = Dataset(tmp_path)
    assert len(ds) == 3
    _assert_same(eps[2], ds.episode(2))
    assert check_dataset(tmp_path) == []


_KILL_SCRIPT = """
import sys
sys.path[:0] = [{src!r}, {tests!r}]
import numpy as np
from afford.data.record import record_demonstrations
from _data_fakeworld import FakeWorld, SUBTASKS, make_demonstrator
record_demonstrations({out!r}, FakeWorld(fail_seeds={fail!r}, step_delay=0.01), make_demonstrator,
                      SUBTASKS, ["T1"], 6, fps=10.0, seed=3, layout="ind", progress=False)
"""


def test_killed_recording_keeps_finished_episodes_and_resumes_with_same_seeds(tmp_path):
    sys.path.insert(0, str(Path(__file__).parent))
    from _data_fakeworld import SUBTASKS, FakeWorld, make_demonstrator

    from afford.data.record import record_demonstrations

    fail = (5,)
    ref = tmp_path / "ref"
    res = record_demonstrations(ref, FakeWorld(fail_seeds=fail), make_demonstrator, SUBTASKS,
                                ["T1"], 6, fps=10.0, seed=3, layout="ind", progress=False)
    assert res.recorded == [3, 4, 6, 7, 8, 9] and [s for s, _ in res.failed] == [5]

    out = tmp_path / "killed"
    script = _KILL_SCRIPT.format(src=str(SRC), tests=str(Path(__file__).parent), out=str(out), fail=fail)
    proc = subprocess.Popen([sys.executable, "-c", script], stderr=subprocess.PIPE)
    info = out / "meta/info.json"
    deadline = time.time() + 60
    try:
        while time.time() < deadline:
            if info.exists() and json.loads(info.read_text())["total_episodes"] >= 3:
                break
            assert proc.poll() is None, proc.stderr.read().decode()
            time.sleep(0.02)
        else:
            pytest.fail("recording did not reach 3 episodes")
        os.kill(proc.pid, signal.SIGKILL)  # mid-way through the 4th or 5th episode
    finally:
        proc.wait()
    ds = Dataset(out)
    n_done = len(ds)
    assert 3 <= n_done < 6
    assert [e.seed for e in ds] == res.recorded[:n_done]
    refds = Dataset(ref)
    for i in range(n_done):
        _assert_same(refds.episode(i), ds.episode(i))
    # Resume: records only what is missing, with the seeds an uninterrupted run used.
    res2 = record_demonstrations(out, FakeWorld(fail_seeds=fail), make_demonstrator, SUBTASKS,
                                 ["T1"], 6, fps=10.0, seed=3, layout="ind", progress=False)
    assert res2.existing == n_done and res2.total == 6
    assert res2.recorded == res.recorded[n_done:]
    ds = Dataset(out)
    assert [e.seed for e in ds] == res.recorded
    for i in range(6):
        _assert_same(refds.episode(i), ds.episode(i))
    assert check_dataset(out) == []


def test_camera_frames_are_stored_as_video(tmp_path):
    ep = make_synthetic_episode(0, steps_per_task=12)
    yy, xx = np.mgrid[0:48, 0:64]
    frames = np.stack([np.stack([(xx * 4 + 10 * t) % 256, yy * 5, np.full_like(xx, 128)], -1)
                       for t in range(12)]).astype(np.uint8)
    ep.images = {"front": frames}
    write_episodes(tmp_path, [ep])
    video = "videos/observation.images.front/chunk-000/file-000.mp4"
    assert (tmp_path / video).exists()
    assert "image" not in " ".join(pq.read_table(tmp_path / data_relpath(0)).column_names)
    ds = Dataset(tmp_path)
    assert ds.episode(0).images == {}
    back = ds.episode(0, images=True).images["front"]
    assert back.shape == frames.shape and back.dtype == np.uint8
    assert np.abs(back.astype(int) - frames).mean() < 4.0
    assert check_dataset(tmp_path) == []
    assert _keyframe_gap(tmp_path / video) <= 2  # LeRobot's g=2: a seek decodes at most one frame more
    (tmp_path / video).unlink()
    assert [str(p) for p in check_dataset(tmp_path)] == [
        f"episode 0, field observation.images.front: video {video} is missing"]


def _keyframe_gap(path) -> int:
    """The most frames from one keyframe to the next (or to the end), by ffmpeg's showinfo."""
    import re

    import imageio_ffmpeg

    run = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(path), "-vf", "showinfo",
                          "-f", "null", "-"], capture_output=True, text=True, check=True)
    keys = [k == "1" for k in re.findall(r"iskey:(\d)", run.stderr)]
    assert keys, run.stderr[-2000:]
    at = [i for i, k in enumerate(keys) if k] + [len(keys)]
    return max(b - a for a, b in zip(at, at[1:], strict=False))


@pytest.mark.parametrize("images", [False, True])
def test_a_lost_info_json_is_rebuilt_when_the_writer_resumes(tmp_path, images):
    """A crash after the episodes landed but before info.json did: the next writer rebuilds it."""
    root = tmp_path / "ds"
    eps = [make_synthetic_episode(i, tasks=("T1",), steps_per_task=(30, 40)) for i in range(2)]
    if images:
        for i, ep in enumerate(eps):
            ep.images = {"front": np.full((ep.length, 8, 8, 3), 90 + 20 * i, np.uint8)}
    write_episodes(root, eps)
    before = json.loads((root / "meta/info.json").read_text())
    (root / "meta/info.json").unlink()
    with DatasetWriter(root) as w:
        assert len(w.episodes) == 2
    after = json.loads((root / "meta/info.json").read_text())
    assert after["features"].keys() == before["features"].keys()
    assert after["total_frames"] == before["total_frames"]
    assert check_dataset(root) == []
    _assert_same(eps[1], Dataset(root).episode(1))


def test_a_video_key_from_info_json_cannot_leave_the_dataset():
    from afford.data.storage import video_relpath

    assert video_relpath("observation.images.front", 3).startswith("videos/observation.images.front/")
    for key in ("../../outside", "a/b", "..", ""):
        with pytest.raises(ValueError, match="not a safe file name"):
            video_relpath(key, 0)


def test_image_stats_from_histograms_equal_the_stats_over_every_pixel():
    from afford.data.storage import array_stats, image_stats

    rng = np.random.default_rng(3)
    frames = rng.integers(0, 256, (4, 9, 11, 3)).astype(np.uint8)
    frames[..., 2] = frames[..., 2] // 4 + 100  # channels with different ranges
    got = image_stats(frames)
    want = array_stats(frames.reshape(-1, 3).astype(np.float64) / 255.0)
    for k in ("min", "max", "mean", "std", "q01", "q10", "q50", "q90", "q99"):
        np.testing.assert_allclose(np.ravel(got[k]), want[k], atol=1e-12, err_msg=k)
    assert got["count"] == [4] and np.shape(got["mean"]) == (3, 1, 1)
