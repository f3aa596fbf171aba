import json
import shutil

import numpy as np
import pytest
import torch

from afford.frames import make_representation
from afford.policy import CheckpointError, Policy

STATE = make_representation("oriented").state_dim  # the oriented state's dimensions
BASELINE = make_representation("global").state_dim  # a baseline's: the target's position too


def test_checkpoint_holds_config_weights_and_training_state(tiny_run):
    out, result, obs, actions = tiny_run
    ckpt = out / "checkpoint"
    assert {p.name for p in ckpt.iterdir()} >= {"config.json", "weights.safetensors",
                                                 "train_state.safetensors", "train_state.json"}
    cfg = json.loads((ckpt / "config.json").read_text())
    assert cfg["representation"] == "oriented" and cfg["task"] == "T1"
    assert (cfg["state_dim"], cfg["action_dim"], cfg["obs_horizon"]) == (STATE, 11, 2)
    assert cfg["epoch"] == 4 and cfg["complete"] is True
    assert cfg["step"] == result.steps
    assert len(cfg["data_hash"]) >= 8
    # The normaliser: positions with the recipe's margin, 6D rotations unscaled, gripper and
    # progress on [0, 1]; the data recipe travels with the training config.
    act = cfg["normalizer"]["actions"]
    assert act["kinds"] == ["position"] * 3 + ["rot6d"] * 6 + ["unit"] * 2 and act["margin"] == 0.2
    span = actions[..., :3].reshape(-1, 3).max(0) - actions[..., :3].reshape(-1, 3).min(0)
    assert np.allclose(act["high"][:3], actions[..., :3].reshape(-1, 3).max(0) + 0.2 * span)
    assert act["low"][3:] == [-1.0] * 6 + [0.0] * 2 and act["high"][3:] == [1.0] * 8
    assert cfg["normalizer"]["obs"]["kinds"][9] == "unit"
    assert cfg["train"]["data"]["noise_copies"] == 5 and cfg["train"]["data"]["obs_horizon"] == 2
    from safetensors.torch import load_file

    w = load_file(str(ckpt / "weights.safetensors"))
    ema = {k for k in w if k.startswith("ema.")}
    raw = {k for k in w if k.startswith("model.")}
    assert {k[4:] for k in ema} == {k[6:] for k in raw} and ema
    # After a few steps the EMA differs from the raw weights.
    assert any(not torch.equal(w[k], w["model." + k[4:]]) for k in ema)


def test_load_and_act_shapes(tiny_run):
    out, _, obs, _ = tiny_run
    policy = Policy.load(out, expect_representation="oriented")
    assert policy.representation == "oriented" and policy.state_dim == STATE
    assert policy.act(obs[0]).shape == (8, 11)
    assert policy.act(obs).shape == (len(obs), 8, 11)
    chunk = policy.predict_chunk(obs, seed=3)
    assert chunk.shape == (len(obs), 16, 11)
    # act returns the executed steps [obs_horizon - 1, +8) of the same chunk.
    np.testing.assert_array_equal(policy.act(obs, seed=3), chunk[:, 1:9])
    # Gripper and progress are clipped to [0, 1].
    for k in (9, 10):
        assert chunk[..., k].min() >= 0.0 and chunk[..., k].max() <= 1.0
    # One act is one network forward per denoising step (the policy bench's arithmetic).
    net, calls = policy._net, []
    policy._net = lambda *a: calls.append(1) or net(*a)
    policy.act(obs[0], seed=3)
    assert policy.denoising_steps == len(calls) == 8  # the tiny run's DDIM-8


def test_save_load_gives_identical_outputs_under_a_fixed_seed(tiny_run, tmp_path):
    out, _, obs, _ = tiny_run
    copy = tmp_path / "copy"
    shutil.copytree(out / "checkpoint", copy)
    a = Policy.load(out).predict_chunk(obs, seed=7)
    b = Policy.load(copy).predict_chunk(obs, seed=7)
    np.testing.assert_array_equal(a, b)
    # Eager and TorchScript paths agree; another seed gives another sample.
    eager = Policy.load(copy, jit=False).predict_chunk(obs, seed=7)
    np.testing.assert_allclose(a, eager, atol=1e-5)
    assert not np.allclose(a, Policy.load(copy).predict_chunk(obs, seed=8))
    # A torch.Generator works like a seed; DDPM sampling is reproducible too.
    g = torch.Generator().manual_seed(7)
    np.testing.assert_array_equal(a, Policy.load(copy).predict_chunk(obs, generator=g))
    np.testing.assert_array_equal(
        Policy.load(out).predict_chunk(obs[:2], seed=1, sampler="ddpm"),
        Policy.load(copy).predict_chunk(obs[:2], seed=1, sampler="ddpm"),
    )


def test_batched_call_matches_its_rows(tiny_run):
    """One call for B environments: each row depends only on its own observation."""
    out, _, obs, _ = tiny_run
    policy = Policy.load(out)
    both = policy.predict_chunk(np.stack([obs[0], obs[1]]), seed=0)
    swapped = policy.predict_chunk(np.stack([obs[1], obs[1]]), seed=0)
    np.testing.assert_allclose(both[1], swapped[1], atol=1e-5)
    assert not np.allclose(both[0], swapped[0])


def test_wrong_inputs_to_act_name_the_problem(tiny_run):
    out, _, obs, _ = tiny_run
    policy = Policy.load(out)
    with pytest.raises(ValueError, match=f"state dimension must be {STATE}.*got {BASELINE}"):
        policy.act(np.zeros((2, BASELINE)))
    with pytest.raises(ValueError, match=rf"obs_history must have shape.*got \(3, {STATE}\)"):
        policy.act(np.zeros((3, STATE)))
    bad = obs[0].copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        policy.act(bad)
    with pytest.raises(ValueError, match="sampler"):
        policy.act(obs[0], sampler="euler")


def test_expect_representation_mismatch(tiny_run):
    out, *_ = tiny_run
    with pytest.raises(CheckpointError, match="'oriented', expected 'global'"):
        Policy.load(out, expect_representation="global")


def test_missing_checkpoint(tmp_path):
    with pytest.raises(CheckpointError, match="does not exist"):
        Policy.load(tmp_path / "nope")
    with pytest.raises(CheckpointError, match="no checkpoint"):
        Policy.load(tmp_path)


def _copy(tiny_run, tmp_path):
    out, *_ = tiny_run
    dst = tmp_path / "ckpt"
    shutil.copytree(out / "checkpoint", dst)
    return dst


def test_corrupt_weights_file(tiny_run, tmp_path):
    ckpt = _copy(tiny_run, tmp_path)
    data = (ckpt / "weights.safetensors").read_bytes()
    (ckpt / "weights.safetensors").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="corrupt"):
        Policy.load(ckpt)
    (ckpt / "weights.safetensors").unlink()
    with pytest.raises(CheckpointError, match="missing"):
        Policy.load(ckpt)


def test_corrupt_config(tiny_run, tmp_path):
    ckpt = _copy(tiny_run, tmp_path)
    (ckpt / "config.json").write_text("{ not json")
    with pytest.raises(CheckpointError, match="not valid JSON"):
        Policy.load(ckpt)


def _edit_config(ckpt, fn):
    cfg = json.loads((ckpt / "config.json").read_text())
    fn(cfg)
    (ckpt / "config.json").write_text(json.dumps(cfg))


def test_config_that_does_not_match_the_weights(tiny_run, tmp_path):
    ckpt = _copy(tiny_run, tmp_path)
    _edit_config(ckpt, lambda c: c["network"].update(down_dims=[16, 64]))
    with pytest.raises(CheckpointError, match="config.json was changed after the checkpoint was written"):
        Policy.load(ckpt)
    _reseal(ckpt)  # a config sealed with the weights, but for another network
    with pytest.raises(CheckpointError, match="do not match the network"):
        Policy.load(ckpt)


def test_config_with_inconsistent_dims(tiny_run, tmp_path):
    ckpt = _copy(tiny_run, tmp_path)

    def wrong_state_dim(c):
        c["state_dim"] = BASELINE

    _edit_config(ckpt, wrong_state_dim)
    with pytest.raises(CheckpointError, match="cond_dim"):
        Policy.load(ckpt)


def test_mismatched_or_old_normaliser_is_refused_on_load(tiny_run, tmp_path):
    ckpt = _copy(tiny_run, tmp_path)

    def scale_rotations(c):  # a normaliser that min-max scales the 6D rotation of the actions
        c["normalizer"]["actions"]["kinds"][3:9] = ["range"] * 6

    _edit_config(ckpt, scale_rotations)
    with pytest.raises(CheckpointError, match="mismatched normaliser.*3: 'range' \\(expected 'rot6d'\\)"):
        Policy.load(ckpt)
    ckpt = _copy(tiny_run, tmp_path / "b")
    _edit_config(ckpt, lambda c: [c["normalizer"][k].pop("kinds") for k in ("obs", "actions")])
    with pytest.raises(CheckpointError, match="no 'kinds'.*retrain"):
        Policy.load(ckpt)


def test_nan_weights_are_refused(tiny_run, tmp_path):
    from safetensors.torch import load_file, save_file

    ckpt = _copy(tiny_run, tmp_path)
    w = load_file(str(ckpt / "weights.safetensors"))
    key = next(k for k in w if k.startswith("ema."))
    w[key] = torch.full_like(w[key], float("nan"))
    save_file(w, str(ckpt / "weights.safetensors"))
    with pytest.raises(CheckpointError, match="SHA-256 does not match"):
        Policy.load(ckpt)
    _reseal(ckpt)  # hashes that match the NaN weights
    with pytest.raises(CheckpointError, match="NaN"):
        Policy.load(ckpt)
    Policy.load(ckpt, weights="model")  # the raw weights are still fine


def _reseal(ckpt):
    """Record the current weights' hash and the current config's seal, as write_checkpoint does."""
    from safetensors.torch import load_file, save_file

    from afford.policy.checkpoint import config_sha256, file_sha256

    config = json.loads((ckpt / "config.json").read_text())
    weights = ckpt / "weights.safetensors"
    save_file(load_file(str(weights)), str(weights),
              metadata={"format": "afford.policy.checkpoint", "config_sha256": config_sha256(config)})
    config["sha256"]["weights.safetensors"] = file_sha256(weights)
    (ckpt / "config.json").write_text(json.dumps(config))


@pytest.mark.parametrize("edit, message", [
    (lambda c: c.pop("sha256"), "records no SHA-256 for weights.safetensors"),
    (lambda c: c.update(sha256="deadbeef"), '"sha256" must map file names to 64-digit hex SHA-256 digests'),
    (lambda c: c.update(sha256={"weights.safetensors": "deadbeef"}), '"sha256" must map file names'),
    (lambda c: c["normalizer"]["actions"]["low"].__setitem__(0, -1.5), "changed after the checkpoint was written"),
    (lambda c: c.update(epoch=c["epoch"] + 1), "changed after the checkpoint was written"),
])
def test_a_config_without_hashes_or_edited_after_writing_is_refused(edit, message, tiny_run, tmp_path):
    """Issue 61.4: no "sha256" loaded unchecked weights, "deadbeef" was a traceback, and the
    config itself (normaliser bounds, quickest_reversal) was not covered by any hash."""
    ckpt = _copy(tiny_run, tmp_path)
    _edit_config(ckpt, edit)
    with pytest.raises(CheckpointError, match=message):
        Policy.load(ckpt)


@pytest.mark.parametrize("edit, message", [
    (lambda c: c["normalizer"]["actions"]["low"].__setitem__(0, c["normalizer"]["actions"]["low"][0] - 5),
     "position bounds must lie within 5 m"),
    (lambda c: c["normalizer"]["actions"].update(low=c["normalizer"]["actions"]["high"],
                                                 high=c["normalizer"]["actions"]["low"]), "is below low"),
    (lambda c: c["normalizer"]["obs"]["high"].__setitem__(c["normalizer"]["obs"]["kinds"].index("unit"), 2.0),
     r"unit dimensions must span \[0, 1\]"),
    (lambda c: c["normalizer"]["obs"].update(margin=1e9), r"margin must be in \[0, 10\]"),
    (lambda c: c.update(quickest_reversal={"open": 1e308}), "quickest_reversal must map"),
])
def test_a_sealed_config_whose_values_no_training_writes_is_refused(edit, message, tiny_run, tmp_path):
    """Issue 61.4: even resealed (or from before sealing), an inverted or 5 m-shifted
    normaliser, or a reversal wait of 1e308 s, is refused by value."""
    ckpt = _copy(tiny_run, tmp_path)
    _edit_config(ckpt, edit)
    _reseal(ckpt)
    with pytest.raises(CheckpointError, match=message):
        Policy.load(ckpt)


def test_flipped_bytes_in_the_weights_are_refused_by_their_hash(tiny_run, tmp_path):
    ckpt = _copy(tiny_run, tmp_path)
    file = ckpt / "weights.safetensors"
    data = bytearray(file.read_bytes())
    mid = len(data) // 2
    data[mid:mid + 64] = bytes(b ^ 0xFF for b in data[mid:mid + 64])  # still a loadable file
    file.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="weights.safetensors.*SHA-256 does not match"):
        Policy.load(ckpt)


def test_loading_needs_no_training_code(tiny_run):
    """Policy.load + act in a fresh interpreter import neither accelerate nor the trainer."""
    import subprocess
    import sys

    out, *_ = tiny_run
    code = (
        "import sys, numpy as np\n"
        "from afford.policy import Policy\n"
        f"p = Policy.load({str(out)!r})\n"
        f"p.act(np.zeros((2, {STATE})))\n"
        "print(sorted(m for m in ('accelerate', 'afford.policy.train') if m in sys.modules))\n"
    )
    import os
    from pathlib import Path

    import afford

    env = dict(os.environ)
    src = str(Path(afford.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join([src, env.get("PYTHONPATH", "")])
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True, env=env)
    assert res.stdout.strip().splitlines()[-1] == "[]"


def test_kill_between_renames_leaves_a_loadable_checkpoint(tiny_run, tmp_path):
    """``checkpoint`` moved to ``checkpoint.old`` and not yet replaced: readers use the old one."""
    out, *_ = tiny_run
    run = tmp_path / "run"
    shutil.copytree(out / "checkpoint", run / "checkpoint.old")
    (run / "checkpoint.tmp").mkdir()  # a half-written new checkpoint is ignored
    policy = Policy.load(run)
    assert policy.config["epoch"] == 4


def test_coherent_choice_takes_the_candidate_nearest_the_plan():
    from afford.data.normalize import Normalizer
    from afford.policy.inference import coherent_choice

    identity = Normalizer(low=-np.ones(11), high=np.ones(11))
    rng = np.random.default_rng(0)
    plan = rng.uniform(0, 1, size=(7, 11))
    candidates = rng.uniform(0, 1, size=(8, 15, 11))
    candidates[5, :7] = plan + 0.01  # continues the plan; its later steps are free
    assert coherent_choice(candidates, plan, identity) == 5
    assert coherent_choice(candidates, None, identity) == 0  # no plan yet: the first, as plain sampling
    assert coherent_choice(candidates, plan[:0], identity) == 0
    # distances are taken in normalised units: a dimension with a wide range counts less
    wide = Normalizer(low=np.r_[-100.0, -np.ones(10)], high=np.r_[100.0, np.ones(10)])
    two = np.zeros((2, 1, 11))
    two[0, 0, 0], two[1, 0, 1] = 5.0, 0.5  # 5 units off in the wide dimension, 0.5 in a narrow one
    assert coherent_choice(two, np.zeros((1, 11)), identity) == 1
    assert coherent_choice(two, np.zeros((1, 11)), wide) == 0


def test_one_environment_keeps_to_its_plan_until_reset(tiny_run):
    """act samples ``candidates`` chunks at once and executes the one nearest the plan the
    last call left; reset() forgets it; a batch, or candidates=1, samples plainly."""
    out, _, obs, _ = tiny_run
    policy = Policy.load(out, candidates=4)
    first = policy.act(obs[0], seed=1)
    many = policy.predict_chunk(np.repeat(obs[0][None], 4, axis=0), seed=1)
    np.testing.assert_array_equal(first, many[0, 1:9])  # no plan yet: the first candidate
    np.testing.assert_array_equal(policy._plan, many[0, 9:])
    second = policy.act(obs[1], seed=2)
    chunks = policy.predict_chunk(np.repeat(obs[1][None], 4, axis=0), seed=2)
    norm = policy.action_normalizer
    gaps = [np.linalg.norm(norm.normalize(c[1:8]) - norm.normalize(many[0, 9:]), axis=-1).sum() for c in chunks]
    np.testing.assert_array_equal(second, chunks[int(np.argmin(gaps)), 1:9])
    policy.reset()
    np.testing.assert_array_equal(policy.act(obs[1], seed=2), chunks[0, 1:9])
    plain = Policy.load(out, candidates=1)
    np.testing.assert_array_equal(plain.act(obs[0], seed=1), plain.predict_chunk(obs[0], seed=1)[1:9])
    assert policy.act(obs, seed=3).shape == (len(obs), 8, 11)  # a batch: plain, one chunk a row
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="candidates"):
            Policy.load(out, candidates=bad)
