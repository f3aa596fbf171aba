

import pytest

from afford.cli.main import main
from afford.data import load_training_windows, make_synthetic_episode, write_episodes
from afford.frames import make_representation
from afford.policy import Policy


def test_afford_train_end_to_end(tmp_path, capsys):
    data = tmp_path / "data"
    write_episodes(data, [make_synthetic_episode(i, tasks=("T1",), steps_per_task=30)
                          for i in range(3)])
    out = tmp_path / "run"
    args = ["train", "--data", str(data), "--repr", "oriented", "--preset", "cpu",
            "--out", str(out), "--task", "T1", "--epochs", "2", "--quiet"]
    assert main(args) == 0
    assert "2 epochs" in capsys.readouterr().out
    policy = Policy.load(out, expect_representation="oriented")
    w = load_training_windows(data, representation="oriented", task="T1")
    assert policy.config["data_hash"] == w.data_hash
    assert policy.config["affordance"] == w.affordance and policy.task == "T1"
    assert policy.act(w.obs[:3]).shape == (3, 8, 11)
    # Same command again: refuses to overwrite; --resume of a finished run is a no-op.
    assert main(args) == 2
    assert "already holds a checkpoint" in capsys.readouterr().err
    assert main(args + ["--resume"]) == 0
    assert "already complete" in capsys.readouterr().err
    assert main(args[:-2] + ["5", "--quiet", "--resume"]) == 2
    assert "train.epochs 2 != 5" in capsys.readouterr().err
    # Another data recipe is refused by name (issue 16), and so are windows of another recipe.
    assert main(args + ["--resume", "--noise-copies", "0"]) == 2
    assert "train.data.noise_copies 5 != 0" in capsys.readouterr().err


def test_afford_train_bad_input(tmp_path, capsys):
    assert main(["train", "--data", str(tmp_path / "none"), "--out", str(tmp_path / "r")]) == 2
    assert "afford train: error: --data " in (err := capsys.readouterr().err) and "is not a directory" in err
    assert main(["train", "--data", str(tmp_path), "--out", str(tmp_path / "r"),
                 "--preset", "huge"]) == 2
    assert "unknown preset 'huge'" in capsys.readouterr().err


def test_afford_train_gives_a_sub_task_its_own_recipe_unless_told_otherwise(tmp_path, capsys, monkeypatch):
    import dataclasses

    from afford.sim import subtasks as registry

    t7 = {"progress_input": True, "noise_sigma": 0.003}  # measured: docs/policy.md
    assert registry.subtask_data("T7") == t7
    assert registry.subtask_data("T3") == {"noise_sigma": 0.003}
    assert registry.subtask_data("T1") == registry.subtask_data(None) == {}
    registry.subtask_data("T7")["progress_input"] = False  # a copy: the entry stays as it is
    assert dict(registry.SUBTASKS["T7"].data) == registry.SUBTASK_DATA["T7"] == t7
    # The synthetic episodes have T1 and T2 only: give T1 the data T7 has.
    monkeypatch.setitem(registry.SUBTASKS, "T1", dataclasses.replace(registry.SUBTASKS["T1"], data=t7))
    data = tmp_path / "data"
    write_episodes(data, [make_synthetic_episode(i, tasks=("T1",), steps_per_task=24) for i in range(2)])
    base = ["train", "--data", str(data), "--repr", "oriented", "--preset", "cpu", "--task", "T1",
            "--epochs", "1", "--noise-copies", "1", "--quiet"]
    assert main(base + ["--out", str(tmp_path / "default")]) == 0
    assert main(base + ["--out", str(tmp_path / "off"), "--no-progress-input", "--noise-sigma", "0.01"]) == 0
    capsys.readouterr()
    on, off = Policy.load(tmp_path / "default"), Policy.load(tmp_path / "off")
    state = make_representation("oriented").state_dim
    assert on.progress_input and on.state_dim == state + 1
    assert not off.progress_input and off.state_dim == state

    from afford.policy.checkpoint import read_config, resolve_checkpoint

    def sigma(run):  # the recipe the checkpoint was trained with
        return read_config(resolve_checkpoint(tmp_path / run))["train"]["data"]["noise_sigma"]

    assert sigma("default") == 0.003 and sigma("off") == 0.01


def test_afford_train_gives_a_sub_task_its_own_share_of_the_preset_s_epochs_unless_told(tmp_path, capsys, monkeypatch):
    import dataclasses

    import pytest

    from afford.policy import get_preset
    from afford.policy.checkpoint import read_config, resolve_checkpoint
    from afford.sim import subtasks as registry

    assert registry.SUBTASKS["T4"].epochs_scale == 2.0 and registry.SUBTASKS["T1"].epochs_scale == 1.0
    assert registry.subtask_epochs("T4", 90) == 180 and registry.subtask_epochs(None, 90) == 90
    with pytest.raises(ValueError, match="epochs_scale must be a positive number"):
        dataclasses.replace(registry.SUBTASKS["T4"], epochs_scale=0)
    # The synthetic episodes have T1 and T2 only: give T1 a scale that leaves cpu 2 epochs.
    scale = 2 / get_preset("cpu").epochs
    monkeypatch.setitem(registry.SUBTASKS, "T1", dataclasses.replace(registry.SUBTASKS["T1"], epochs_scale=scale))
    data = tmp_path / "data"
    write_episodes(data, [make_synthetic_episode(i, tasks=("T1",), steps_per_task=24) for i in range(2)])
    base = ["train", "--data", str(data), "--repr", "oriented", "--preset", "cpu", "--task", "T1",
            "--noise-copies", "0", "--quiet"]
    assert main(base + ["--out", str(tmp_path / "own")]) == 0
    assert "2 epochs" in capsys.readouterr().err
    assert main(base + ["--out", str(tmp_path / "told"), "--epochs", "1"]) == 0
    capsys.readouterr()

    def epochs(run):
        return read_config(resolve_checkpoint(tmp_path / run))["epoch"]

    assert epochs("own") == 2 and epochs("told") == 1


def test_afford_train_takes_the_task_s_own_preset_unless_one_is_named(tmp_path, capsys):
    from afford.policy.checkpoint import read_config, resolve_checkpoint

    data = tmp_path / "data"
    write_episodes(data, [make_synthetic_episode(i, tasks=("T1", "T2"), steps_per_task=24) for i in range(2)])
    base = ["train", "--data", str(data), "--repr", "oriented", "--epochs", "1", "--noise-copies", "0", "--quiet"]
    runs = {"T1": ["--task", "T1"], "T2": ["--task", "T2"], "T1 named": ["--task", "T1", "--preset", "fast"]}
    said = {}
    for run, extra in runs.items():
        assert main(base + extra + ["--out", str(tmp_path / run.replace(" ", "_"))]) == 0
        said[run] = capsys.readouterr().err
    assert "preset 'cpu'" in said["T1"] and "preset 'fast'" in said["T2"] and "preset 'fast'" in said["T1 named"]

    def widths(run):
        return tuple(read_config(resolve_checkpoint(tmp_path / run))["train"]["down_dims"])

    assert widths("T1") == (64, 128) and widths("T2") == widths("T1_named") == (32, 64)
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    assert "own: T1 cpu" in " ".join(capsys.readouterr().out.split())  # the help names the default


def test_afford_train_repr_image_trains_the_image_preset_on_a_recording_with_frames(tmp_path, capsys):
    data = tmp_path / "img"
    assert main(["collect", "--task", "T2", "--demos", "1", "--out", str(data), "--image-size", "48x64"]) == 2
    assert "--image-size needs --images" in capsys.readouterr().err
    assert main(["collect", "--task", "T2", "--demos", "1", "--out", str(data), "--images",
                 "--image-size", "48x64"]) == 0
    out = tmp_path / "run"
    assert main(["train", "--data", str(data), "--repr", "image", "--task", "T2", "--out", str(out),
                 "--epochs", "1", "--quiet"]) == 0
    assert "preset 'image'" in capsys.readouterr().err
    policy = Policy.load(out, expect_representation="image")
    assert policy.cameras == ("front", "wrist") and policy.image_size == (48, 64)
    plain = tmp_path / "plain"
    write_episodes(plain, [make_synthetic_episode(0, tasks=("T1",), steps_per_task=30)])
    assert main(["train", "--data", str(plain), "--repr", "image", "--out", str(tmp_path / "r2"), "--quiet"]) == 2
    assert "has no images of camera(s) ['front', 'wrist']" in capsys.readouterr().err
    assert main(["train", "--data", str(data), "--repr", "image", "--preset", "fast", "--task", "T2",
                 "--out", str(tmp_path / "r3"), "--quiet"]) == 2
    assert "train it with a preset that has an image encoder (--preset image)" in capsys.readouterr().err


def test_afford_collect_refuses_an_image_size_that_is_not_height_by_width(tmp_path, capsys):
    import pytest

    for bad, message in (("48", "must be HEIGHTxWIDTH"), ("8x64", "each side must be >= 16 pixels")):
        with pytest.raises(SystemExit) as exit_:
            main(["collect", "--task", "T2", "--out", str(tmp_path / "d"), "--images", "--image-size", bad])
        assert exit_.value.code == 2 and message in capsys.readouterr().err
