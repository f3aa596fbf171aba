"""Both directions with LeRobot: its own writer's fixture imported and checked, afford's
first layout upgraded losslessly, and (with LeRobot installed) LeRobot reading afford's."""

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from afford.cli.main import main
from afford.data import Dataset, DatasetWriter, make_synthetic_episode, write_episodes
from afford.data.check import check_dataset
from afford.data.lerobot import read_lerobot

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
LEROBOT_FIXTURE = FIXTURES / "lerobot_v3_tiny"  # written by LeRobot 0.6.1 (make_lerobot_fixture.py)
FORMAT1_FIXTURE = FIXTURES / "afford_format1"  # afford's first layout (make_format1_fixture.py)
MAP = ["ee=observation.state[0:7]", "ee_target=action[0:7]", "gripper=observation.state[7]",
       "gripper_cmd=action[7]", "affordance.cup_handle=const:0.5,0,0.1,0,0,0,1"]
SUBTASKS = {"T1": {"affordance": "cup_handle", "tool": "ee"}, "T2": {"affordance": "saucer", "tool": "ee"}}
TASK_LABELS = ["pick up the cup by its handle=T1", "put the cup on the saucer=T2"]


def _import_args(out, *extra, maps=MAP, task_labels=TASK_LABELS):
    args = ["dataset", "import", str(LEROBOT_FIXTURE), "--out", str(out),
            "--subtask", "T1=cup_handle:ee", "--subtask", "T2=saucer:ee"]
    for m in maps:
        args += ["--map", m]
    for t in task_labels:
        args += ["--task-label", t]
    return args + list(extra)


def test_lerobot_written_fixture_passes_check(capsys):
    assert check_dataset(LEROBOT_FIXTURE) == []
    assert main(["dataset", "check", str(LEROBOT_FIXTURE)]) == 0
    assert "OK (2 episodes, 21 steps; a LeRobot dataset, not an afford one" in capsys.readouterr().out


def test_import_lerobot_fixture_with_mapping_and_images(tmp_path, capsys):
    out = tmp_path / "imported"
    assert main(_import_args(out, "--map", "affordance.saucer=episodes:" + str(_per_episode(tmp_path)),
                             "--images")) == 0
    assert "imported 2 episode(s)" in capsys.readouterr().out
    assert check_dataset(out) == []
    ds = Dataset(out)
    src = pd.read_parquet(LEROBOT_FIXTURE / "data")
    for i, length in enumerate((12, 9)):
        ep = ds.episode(i, images=True)
        rows = src[src["episode_index"] == i]
        state = np.stack(rows["observation.state"].to_numpy()).astype(np.float64)
        action = np.stack(rows["action"].to_numpy()).astype(np.float64)
        assert ep.length == length and ep.fps == 10.0
        np.testing.assert_array_equal(ep.X_WE[:, :3, 3], state[:, :3])
        np.testing.assert_array_equal(ep.X_WE_target[:, :3, 3], action[:, :3])
        np.testing.assert_array_equal(ep.gripper, state[:, 7])
        np.testing.assert_array_equal(ep.gripper_cmd, action[:, 7])
        # The end effector's rotation: the quaternion of the row, normalised.
        from scipy.spatial.transform import Rotation

        q = Rotation.from_matrix(ep.X_WE[:, :3, :3]).as_quat()
        np.testing.assert_allclose(np.abs(np.sum(q * state[:, 3:7], axis=1)), 1.0, atol=1e-6)
        assert list(ep.subtask) == ["T1"] * (length // 2) + ["T2"] * (length - length // 2)
        np.testing.assert_array_equal(ep.affordances["saucer"][:, 0, 3], [0.3 + 0.1 * i] * length)
        assert ep.images["front"].shape == (length, 24, 32, 3)
        # The fixture paints 2k+2 columns of frame k; the decoded video shows it.
        assert ep.images["front"][3, :, :6, 2].mean() > 150 and ep.images["front"][3, :, 12:, 2].mean() < 40


def _per_episode(tmp_path):
    path = tmp_path / "saucer.json"
    path.write_text(json.dumps({"0": [0.3, 0.2, 0.02, 0, 0, 0, 1], "1": [0.4, 0.2, 0.02, 0, 0, 0, 1]}))
    return path


@pytest.mark.parametrize("drop, expect", [
    ("", "the sub-tasks need ['affordance.saucer']: map each to a constant pose"),
    ("ee=", "the mapping lacks ['ee']: say which LeRobot feature holds each"),
    ("tasks", "LeRobot task(s) ['pick up the cup by its handle', 'put the cup on the saucer'] are no declared "
              "sub-task ['T1', 'T2']; map each with --task-label"),
])
def test_import_says_what_is_missing(tmp_path, capsys, drop, expect):
    saucer = ["affordance.saucer=const:0.3,0.2,0.02,0,0,0,1"]
    if drop == "ee=":
        args = _import_args(tmp_path / "out", maps=[m for m in MAP if not m.startswith("ee=")] + saucer)
    elif drop == "tasks":
        args = _import_args(tmp_path / "out", maps=MAP + saucer, task_labels=[])
    else:
        args = _import_args(tmp_path / "out")
    assert main(args) == 2
    assert expect in capsys.readouterr().err
    assert not (tmp_path / "out" / "meta" / "info.json").exists()


def test_pose_layouts_and_bad_sources():
    m = dict(a.split("=", 1) for a in MAP) | {"affordance.saucer": "const:" + ",".join(map(str, np.eye(4).reshape(-1)))}
    eps = read_lerobot(LEROBOT_FIXTURE, m, SUBTASKS, task_labels=dict(t.rsplit("=", 1) for t in TASK_LABELS))
    np.testing.assert_array_equal(eps[0].affordances["saucer"][0], np.eye(4))
    with pytest.raises(ValueError, match=r"no feature 'observation\.pose'"):
        read_lerobot(LEROBOT_FIXTURE, m | {"ee": "observation.pose[0:7]"}, SUBTASKS)
    with pytest.raises(ValueError, match="a pose needs 7 .* got 5"):
        read_lerobot(LEROBOT_FIXTURE, m | {"ee": "observation.state[0:5]"}, SUBTASKS,
                     task_labels=dict(t.rsplit("=", 1) for t in TASK_LABELS))
    with pytest.raises(ValueError, match="say how the rotation is given"):
        read_lerobot(LEROBOT_FIXTURE, m | {"ee": "observation.state[0:6]"}, SUBTASKS,
                     task_labels=dict(t.rsplit("=", 1) for t in TASK_LABELS))


def test_upgrade_is_lossless_at_float64(tmp_path, capsys):
    old = tmp_path / "old"
    shutil.copytree(FORMAT1_FIXTURE, old)
    before = Dataset(old)  # format 1 still reads
    assert before.format_version == 1
    eps = [before.episode(i, images=True) for i in range(len(before))]
    assert [str(p) for p in check_dataset(old)][0].endswith(f"convert it with `afford dataset upgrade {old}`")
    with pytest.raises(ValueError, match="afford dataset upgrade"):
        DatasetWriter(old)
    video = (old / "videos/image.front/chunk-000/file-001.mp4").read_bytes()
    assert main(["dataset", "upgrade", str(old)]) == 0
    assert "original is kept as" in capsys.readouterr().out
    assert (tmp_path / "old.format1" / "meta/info.json").exists()
    after = Dataset(old)
    assert after.format_version == 2 and len(after) == len(eps)
    assert check_dataset(old) == []
    for i, ep in enumerate(eps):
        back = after.episode(i, images=True)
        for name in ("timestamp", "X_WE", "X_WE_target", "gripper", "gripper_cmd", "q", "X_WB"):
            a, b = getattr(ep, name), getattr(back, name)
            assert b.dtype == np.float64
            np.testing.assert_array_equal(a, b, err_msg=name)  # bit for bit
        for pool in ("tools", "affordances"):
            for k, X in getattr(ep, pool).items():
                np.testing.assert_array_equal(X, getattr(back, pool)[k])
        assert ep.meta() == back.meta() and list(ep.subtask) == list(back.subtask)
        np.testing.assert_array_equal(ep.images["front"], back.images["front"])
    assert (old / "videos/observation.images.front/chunk-000/file-001.mp4").read_bytes() == video
    assert main(["dataset", "upgrade", str(old)]) == 2
    assert "already in format 2" in capsys.readouterr().err


# -- LeRobot itself, in its own Python >= 3.12 environment ------------------------------
LEROBOT_PYTHON = os.environ.get("AFFORD_LEROBOT_PYTHON")


needs_lerobot = pytest.mark.skipif(
    not LEROBOT_PYTHON, reason="set AFFORD_LEROBOT_PYTHON to the Python of `make lerobot-venv` (LeRobot in "
    "its own Python 3.12 environment; `make test` does both)")


@pytest.mark.lerobot
@needs_lerobot
def test_lerobot_opens_an_afford_dataset(tmp_path):
    root = tmp_path / "afford_ds"
    eps = [make_synthetic_episode(i, tasks=("T1", "T2"), steps_per_task=(14, 18)) for i in range(2)]
    yy, xx = np.mgrid[0:24, 0:32]
    for ep in eps:
        ep.images = {"front": np.stack([np.stack([(xx * 8 + 9 * t) % 256, yy * 10, np.full_like(xx, 128)], -1)
                                        for t in range(ep.length)]).astype(np.uint8)}
    write_episodes(root, eps)
    out = tmp_path / "probe.npz"
    env = dict(os.environ, HF_HUB_OFFLINE="1", HF_LEROBOT_HOME=str(tmp_path / "hf"))
    run = subprocess.run([LEROBOT_PYTHON, str(Path(__file__).with_name("lerobot_probe.py")), str(root), str(out)],
                         capture_output=True, text=True, env=env, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    got = np.load(out)
    meta = json.loads(str(got["meta"]))
    assert meta["warnings"] == []
    assert meta["tasks"] == ["T1", "T2"]  # synthetic sub-tasks give no instruction: the label
    # A keyframe every other frame, as LeRobot's own encoder: no sample decodes far.
    assert meta["keyframe_gaps"] and max(meta["keyframe_gaps"].values()) <= 2, meta["keyframe_gaps"]
    assert meta["num_episodes"] == 2 and meta["num_frames"] == sum(e.length for e in eps)
    assert {"observation.state", "action", "X_WE", "observation.images.front"} <= set(meta["stats_keys"])
    ds = Dataset(root)
    mine = pd.concat([ds.rows(i).to_pandas() for i in range(len(ds))], ignore_index=True)
    X_WE = np.concatenate([e.X_WE for e in eps]).reshape(-1, 16)
    np.testing.assert_allclose(got["frame/X_WE"], X_WE, atol=1e-7)  # LeRobot hands out float32
    state = np.stack(mine["observation.state"].to_numpy())
    action = np.stack(mine["action"].to_numpy())
    np.testing.assert_array_equal(got["frame/observation.state"], state)
    np.testing.assert_array_equal(got["frame/action"], action)
    np.testing.assert_array_equal(got["frame/index"], np.arange(len(mine)))
    assert list(got["subtask"]) == list(mine["subtask"]) == list(got["task"])
    # A delta_timestamps window: 2 observations, 16 actions, padded at the episode's end.
    t = int(got["window/index"])
    ep_end = int(ds.episodes[0]["dataset_to_index"]) if t < ds.episodes[0]["dataset_to_index"] else len(mine)
    idx = np.minimum(t + np.arange(16), ep_end - 1)
    np.testing.assert_array_equal(got["window/action"], action[idx])
    np.testing.assert_array_equal(got["window/observation.state"], state[[max(t - 1, 0), t]])
    np.testing.assert_array_equal(got["window/action_is_pad"], t + np.arange(16) >= ep_end)
    assert got["batch/action_shape"].tolist() == [4, 16, 11]
    # Its decoder gives afford's frames (float in [0, 1], channels first).
    frames = np.concatenate([ds.episode(i, images=True).images["front"] for i in range(len(ds))])
    theirs = np.round(got["image/observation.images.front"] * 255).astype(int).transpose(0, 2, 3, 1)
    assert np.abs(theirs - frames).max() <= 1


def _lerobot_train(root: Path, out: Path, steps: int, *extra: str) -> list[float]:
    """``lerobot-train`` of LeRobot's diffusion policy, as a LeRobot user runs it on a dataset
    afford recorded (only sizes shrunk for the CPU); the loss of each step it logged."""
    import re

    cmd = [LEROBOT_PYTHON, "-m", "lerobot.scripts.lerobot_train", "--dataset.repo_id=afford/recorded",
           f"--dataset.root={root}", "--dataset.video_backend=pyav", "--policy.type=diffusion",
           "--policy.device=cpu", "--policy.push_to_hub=false", "--trackio.enable=false",
           f"--output_dir={out}", f"--steps={steps}", "--batch_size=2", "--num_workers=0", "--log_freq=1",
           "--save_checkpoint=false", "--policy.down_dims=[64,128]", *extra]
    env = dict(os.environ, HF_HUB_OFFLINE="1", HF_LEROBOT_HOME=str(out.parent / "hf"), OMP_NUM_THREADS="2")
    run = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    log = run.stdout + run.stderr
    assert run.returncode == 0, log[-4000:]
    assert "End of training" in log, log[-4000:]
    return [float(x) for x in re.findall(r"step:\d+ .*? loss:([0-9.]+)", log)]


@pytest.mark.lerobot
@needs_lerobot
def test_lerobot_trains_its_diffusion_policy_on_what_afford_recorded(tmp_path, capsys):
    """A few ``lerobot-train`` steps on a state-only and on a camera recording of ``afford
    collect``, nothing edited: the affordance as ``observation.environment_state`` (LeRobot's
    diffusion and ACT policies refuse a dataset with neither it nor a camera), the sub-task's
    instruction as the task string, videos it seeks in."""
    from afford.sim import SUBTASKS

    state_only, images = tmp_path / "t1", tmp_path / "t1_images"
    assert main(["collect", "--task", "T1", "--demos", "1", "--out", str(state_only), "--seed", "0"]) == 0
    assert main(["collect", "--task", "T1", "--demos", "1", "--out", str(images), "--seed", "0", "--images"]) == 0
    capsys.readouterr()
    info = json.loads((state_only / "meta/info.json").read_text())
    assert info["features"]["observation.environment_state"]["shape"] == [9]
    assert pd.read_parquet(state_only / "meta/tasks.parquet").index.tolist() == [SUBTASKS["T1"].instruction]
    losses = _lerobot_train(state_only, tmp_path / "train_state", 2)
    assert len(losses) == 2 and all(np.isfinite(losses)), losses
    losses = _lerobot_train(images, tmp_path / "train_images", 1, "--policy.pretrained_backbone_weights=null",
                            "--policy.use_group_norm=true")
    assert len(losses) == 1 and all(np.isfinite(losses)), losses


def test_check_names_file_and_field_of_lerobot_layout_problems(tmp_path):
    root = tmp_path / "broken"
    shutil.copytree(LEROBOT_FIXTURE, root)
    info = json.loads((root / "meta/info.json").read_text())
    info["pose_layout"] = "row-major"
    info["features"]["observation.state"]["shape"] = [4, 2]
    (root / "meta/info.json").write_text(json.dumps(info))
    stats = json.loads((root / "meta/stats.json").read_text())
    del stats["action"]
    (root / "meta/stats.json").write_text(json.dumps(stats))
    (root / "meta/tasks.parquet").unlink()
    lines = [str(p) for p in check_dataset(root)]
    assert "meta/info.json: field pose_layout: unknown field: LeRobot warns about it (afford's own metadata " \
           "goes in meta/afford.json)" in lines
    assert "meta/tasks.parquet: missing (LeRobot maps task_index to a task through it)" in lines
    assert "meta/stats.json: field action: no statistics for this feature (LeRobot's normalisation needs them)" \
        in lines
    assert "meta/stats.json: field observation.state: mean has shape [8], expected [8]" not in lines
    assert any(line.startswith("data/chunk-000/file-000.parquet: episode 0, step 0, field observation.state: "
                               "shape mismatch") for line in lines)


def test_import_refuses_timestamps_and_video_spans_off_lerobots_grid(tmp_path, capsys):
    import pyarrow as pa
    import pyarrow.parquet as pq

    root = tmp_path / "jittery"
    shutil.copytree(LEROBOT_FIXTURE, root)
    path = root / "data/chunk-000/file-000.parquet"
    table = pq.read_table(path)
    ts = table.column("timestamp").to_numpy().copy()
    ts[12 + 4] += 0.002  # episode 1, step 4 (rows 0..11 are episode 0)
    pq.write_table(table.set_column(table.column_names.index("timestamp"), "timestamp",
                                    pa.array(ts, type=table.schema.field("timestamp").type)), path)
    saucer = ["affordance.saucer=const:0.3,0.2,0.02,0,0,0,1"]
    line = ("data/chunk-000/file-000.parquet: episode 1, step 4, field timestamp: timestamp 0.402 s is off the "
            "1/fps grid by +0.002 s (expected 0.4 s at 10 fps; LeRobot's tolerance is 0.0001 s)")
    assert f"{root}: {line}" in [f"{root}: {p}" for p in check_dataset(root)]
    args = _import_args(tmp_path / "out", maps=MAP + saucer)
    args[2] = str(root)
    assert main(args) == 2
    assert line + "; pass --timestamps regrid" in capsys.readouterr().err
    assert main(args + ["--timestamps", "regrid"]) == 0
    back = Dataset(tmp_path / "out").episode(1)
    np.testing.assert_allclose(back.timestamp, np.arange(9) / 10)
    assert back.extra["regridded_max_shift_s"] == pytest.approx(0.002, abs=1e-6)
    # A video span that does not match the episode's length is refused where the frames are used.
    pq.write_table(table, path)
    eps_path = root / "meta/episodes/chunk-000/file-000.parquet"
    eps = pq.read_table(eps_path)
    col = "videos/observation.images.front/to_timestamp"
    eps = eps.set_column(eps.column_names.index(col), col, pa.array([1.2, 2.0]))
    pq.write_table(eps, eps_path)
    assert any(str(p) == "meta/episodes/chunk-000/file-000.parquet: episode 1, field "
               f"{col}: from_timestamp..to_timestamp 1.2..2 s spans 0.8 s, but 9 steps at 10 fps take 0.9 s"
               for p in check_dataset(root))
    args[4] = str(tmp_path / "out2")
    assert main(args + ["--images"]) == 2
    assert f"episode 1, field {col}: from_timestamp..to_timestamp 1.2..2 s spans 0.8 s" in capsys.readouterr().err
    assert main(args + ["--images", "--timestamps", "accept"]) == 0
