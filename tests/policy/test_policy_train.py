import json

import numpy as np
import pytest
from safetensors.torch import load_file

from afford.frames import make_representation
from afford.policy import Policy, get_preset
from afford.policy.train import train_policy

from .conftest import make_windows, tiny_config

STATE = make_representation("oriented").state_dim  # the oriented state's dimensions
BASELINE = make_representation("global").state_dim  # a baseline's: the target's position too


def test_overfits_a_tiny_dataset(tmp_path):
    """4 distinct windows: the loss falls by a large factor and DDPM samples reproduce them
    (400 epochs: at 250 the 19-D state left the error at the bound, 0.156 against 0.15)."""
    obs, actions = make_windows(n=4)
    obs, actions = np.tile(obs, (16, 1, 1)), np.tile(actions, (16, 1, 1))  # 64 per batch
    cfg = tiny_config(down_dims=(64, 128), step_embed_dim=64, kernel_size=5, n_groups=8,
                      epochs=400, batch_size=64, lr=1e-3, warmup_steps=10,
                      lr_schedule="constant", checkpoint_every=1000)
    r = train_policy(obs, actions, cfg, tmp_path / "run", representation="oriented",
                     progress=False)
    assert r.steps == 400
    assert np.mean(r.losses[-10:]) < r.losses[0] / 8, (r.losses[0], r.losses[-10:])
    policy = Policy.load(tmp_path / "run", weights="model")
    norm = policy.action_normalizer
    target = norm.normalize(actions[:4])
    sample = norm.normalize(policy.predict_chunk(obs[:4], seed=0, sampler="ddpm"))
    err = np.abs(sample - target).mean()
    baseline = np.abs(target - target.mean(0)).mean()  # predicting the mean chunk
    assert err < 0.15 and err < 0.4 * baseline, (err, baseline)


def test_the_mlp_denoiser_overfits_a_tiny_dataset_too(tmp_path):
    obs, actions = make_windows(n=4)
    obs, actions = np.tile(obs, (16, 1, 1)), np.tile(actions, (16, 1, 1))
    mlp = get_preset("mlp")
    cfg = tiny_config(denoiser="mlp", width=mlp.width, blocks=mlp.blocks, step_embed_dim=mlp.step_embed_dim,
                      scheduler=mlp.scheduler, epochs=250, batch_size=64, lr=1e-3, warmup_steps=10,
                      lr_schedule="constant", fused_adamw=True, checkpoint_every=1000)
    r = train_policy(obs, actions, cfg, tmp_path / "run", representation="oriented", progress=False)
    # The loss is the clean chunk's error (prediction_type="sample"), not the noise's: it
    # starts lower than the U-Net's, so it falls by a smaller factor; the samples must fit.
    assert np.mean(r.losses[-10:]) < r.losses[0] / 5, (r.losses[0], r.losses[-10:])
    policy = Policy.load(tmp_path / "run", weights="model")
    assert policy.config["network"]["denoiser"] == "mlp"
    norm = policy.action_normalizer
    target = norm.normalize(actions[:4])
    err = np.abs(norm.normalize(policy.predict_chunk(obs[:4], seed=0, sampler="ddpm")) - target).mean()
    baseline = np.abs(target - target.mean(0)).mean()
    assert err < 0.15 and err < 0.4 * baseline, (err, baseline)


def test_a_resumed_mlp_run_with_fused_adamw_equals_an_uninterrupted_one(tmp_path):
    obs, actions = make_windows(n=20, seed=1)
    cfg = tiny_config(denoiser="mlp", width=32, blocks=2, fused_adamw=True, epochs=6, checkpoint_every=2)
    full = train_policy(obs, actions, cfg, tmp_path / "full", representation="oriented", progress=False)
    train_policy(obs, actions, cfg, tmp_path / "part", representation="oriented", progress=False,
                 stop_after_epoch=3)
    resumed = train_policy(obs, actions, cfg, tmp_path / "part", representation="oriented",
                           progress=False, resume=True)
    assert resumed.losses == full.losses
    a, b = _weights(tmp_path / "full"), _weights(tmp_path / "part")
    assert a.keys() == b.keys() and all((a[k] == b[k]).all() for k in a)


def _weights(run):
    return load_file(str(run / "checkpoint" / "weights.safetensors"))


def test_resume_equals_uninterrupted(tmp_path):
    obs, actions = make_windows(n=20, seed=1)
    cfg = tiny_config(epochs=6, checkpoint_every=2)
    full = train_policy(obs, actions, cfg, tmp_path / "full", representation="oriented",
                        progress=False)
    # "Killed" after epoch 3: the last checkpoint is from epoch 2, epoch 3 is lost.
    part = train_policy(obs, actions, cfg, tmp_path / "part", representation="oriented",
                        progress=False, stop_after_epoch=3)
    assert part.epochs == 3
    saved = json.loads((tmp_path / "part" / "checkpoint" / "config.json").read_text())
    assert saved["epoch"] == 2 and saved["complete"] is False
    resumed = train_policy(obs, actions, cfg, tmp_path / "part", representation="oriented",
                           progress=False, resume=True)
    assert resumed.epochs == 6 and resumed.steps == full.steps
    assert resumed.losses == full.losses
    a, b = _weights(tmp_path / "full"), _weights(tmp_path / "part")
    assert a.keys() == b.keys()
    for k in a:
        assert (a[k] == b[k]).all(), k
    sa = load_file(str(tmp_path / "full" / "checkpoint" / "train_state.safetensors"))
    sb = load_file(str(tmp_path / "part" / "checkpoint" / "train_state.safetensors"))
    for k in sa:
        assert (sa[k] == sb[k]).all(), k
    # Resuming a finished run does nothing.
    again = train_policy(obs, actions, cfg, tmp_path / "part", representation="oriented",
                         progress=False, resume=True)
    assert again.epochs == 6 and again.seconds == 0.0


def test_refuses_to_overwrite_or_resume_with_other_settings(tmp_path, tiny_run):
    out, _, obs, actions = tiny_run
    with pytest.raises(ValueError, match="already holds a checkpoint"):
        train_policy(obs, actions, tiny_config(), out, representation="oriented", progress=False)
    with pytest.raises(ValueError, match="train.epochs 4 != 9"):
        train_policy(obs, actions, tiny_config(epochs=9), out, representation="oriented",
                     progress=False, resume=True)
    with pytest.raises(ValueError, match="data_hash"):
        train_policy(obs + 1, actions, tiny_config(), out, representation="oriented",
                     progress=False, resume=True)
    with pytest.raises(ValueError, match="representation"):
        train_policy(obs, actions, tiny_config(), out, representation="global",
                     progress=False, resume=True)


def test_resume_with_another_data_recipe_is_refused_naming_the_field(tiny_run):
    """Issue 16: --resume with another --noise-copies used to carry on without a word."""
    out, _, obs, actions = tiny_run
    with pytest.raises(ValueError, match=r"train\.data\.noise_copies 5 != 0"):
        train_policy(obs, actions, tiny_config(data={"noise_copies": 0}), out, representation="oriented",
                     progress=False, resume=True)
    with pytest.raises(ValueError, match=r"train\.data\.position_margin 0\.2 != 0\.5"):
        train_policy(obs, actions, tiny_config(data={"position_margin": 0.5}), out,
                     representation="oriented", progress=False, resume=True)


def test_train_on_windows_refuses_windows_of_another_recipe(tmp_path):
    from afford.data import load_training_windows, make_synthetic_episode
    from afford.policy.train import train_on_windows

    eps = [make_synthetic_episode(i, tasks=("T1",), steps_per_task=24) for i in range(2)]
    w = load_training_windows(eps, "oriented", task="T1", noise_copies=0)
    with pytest.raises(ValueError, match="another data recipe.*data.noise_copies 5 != 0"):
        train_on_windows(w, tiny_config(), tmp_path / "r", progress=False)
    r = train_on_windows(w, tiny_config(epochs=1, data={"noise_copies": 0}), tmp_path / "r", progress=False)
    cfg = json.loads((r.checkpoint / "config.json").read_text())
    assert cfg["train"]["data"]["noise_copies"] == 0 and cfg["data_hash"] == w.data_hash
    assert cfg["affordance"] == w.affordance and cfg["task"] == "T1"
    assert "tool_grasp" not in cfg  # T1's tool is the hand


def test_a_checkpoint_keeps_the_demonstrations_grasp_of_a_held_tool_and_bearing(tmp_path):
    from afford.data import load_training_windows, make_synthetic_episode
    from afford.policy.checkpoint import CheckpointError
    from afford.policy.train import train_on_windows

    eps = [make_synthetic_episode(i, tasks=("T2",), steps_per_task=24) for i in range(2)]
    w = load_training_windows(eps, "oriented", task="T2", noise_copies=0)
    r = train_on_windows(w, tiny_config(epochs=1, data={"noise_copies": 0}), tmp_path / "r", progress=False)
    policy = Policy.load(r.checkpoint, jit=False)
    np.testing.assert_allclose(policy.tool_grasp, w.tool_grasp, atol=1e-8)
    assert policy.affordance_bearing == pytest.approx(w.affordance_bearing, abs=1e-8)
    config_file = r.checkpoint / "config.json"
    good = json.loads(config_file.read_text())
    for key, bad in (("tool_grasp", [[1.0, 0.0, 0.0, 0.0]] * 4),  # not a rotation
                     ("affordance_bearing", 7.0), ("affordance_bearing", "north")):  # not an angle
        config_file.write_text(json.dumps({**good, key: bad}))
        with pytest.raises(CheckpointError, match=key):
            Policy.load(r.checkpoint)


def test_a_checkpoint_keeps_the_demonstrations_quickest_gripper_reversal(tmp_path):
    import dataclasses

    from afford.data import load_training_windows, make_synthetic_episode
    from afford.policy.checkpoint import CheckpointError
    from afford.policy.train import train_on_windows

    ep = make_synthetic_episode(0, tasks=("T1",), steps_per_task=40)
    cmd = np.zeros(ep.length)
    cmd[10:16], cmd[30:] = 1.0, 1.0  # pinch, let go 0.6 s later, close again 1.4 s after that
    w = load_training_windows([dataclasses.replace(ep, gripper_cmd=cmd)], "oriented", task="T1", noise_copies=0)
    r = train_on_windows(w, tiny_config(epochs=1, data={"noise_copies": 0}), tmp_path / "r", progress=False)
    assert Policy.load(r.checkpoint, jit=False).quickest_reversal == pytest.approx({"open": 0.6, "close": 1.4})
    config_file = r.checkpoint / "config.json"
    good = json.loads(config_file.read_text())
    for bad in ({"open": 0.0}, {"open": -1.0}, {"shut": 1.0}, {"close": True}, [0.6, 1.4], {"open": "soon"},
                {"open": 1e308}):
        config_file.write_text(json.dumps({**good, "quickest_reversal": bad}))
        with pytest.raises(CheckpointError, match="quickest_reversal"):
            Policy.load(r.checkpoint)
    old = {k: v for k, v in good.items() if k != "quickest_reversal"}
    config_file.write_text(json.dumps(old))
    with pytest.raises(CheckpointError, match="config.json was changed after the checkpoint was written"):
        Policy.load(r.checkpoint)
    # trained before it was recorded (and before the config was sealed in the weights)
    from safetensors.torch import load_file, save_file

    from afford.policy.checkpoint import file_sha256

    weights = r.checkpoint / "weights.safetensors"
    save_file(load_file(str(weights)), str(weights), metadata={"format": "afford.policy.checkpoint"})
    config_file.write_text(json.dumps({**old, "sha256": {**old["sha256"], weights.name: file_sha256(weights)}}))
    assert Policy.load(r.checkpoint, jit=False).quickest_reversal == {}


@pytest.mark.parametrize(
    "obs_shape, act_shape, match",
    [
        ((5, 2), (5, 16, 11), "obs must have shape"),
        ((5, 2, STATE), (4, 16, 11), "actions must have shape"),
        ((5, 2, STATE), (5, 12, 11), "action_horizon 12, but the config's data recipe says 2 and 16"),
        ((5, 3, STATE), (5, 16, 11), "obs_horizon 3"),
        ((5, 2, BASELINE), (5, 16, 11), f"state dim {BASELINE}.*'oriented' has {STATE}"),
    ],
)
def test_bad_training_arrays(tmp_path, obs_shape, act_shape, match):
    with pytest.raises(ValueError, match=match):
        train_policy(np.zeros(obs_shape), np.zeros(act_shape), tiny_config(), tmp_path / "r",
                     representation="oriented", progress=False)


def test_chunk_length_must_suit_the_network(tmp_path):
    with pytest.raises(ValueError, match="divisible"):
        train_policy(np.zeros((5, 2, STATE)), np.zeros((5, 13, 11)), tiny_config(data={"action_horizon": 13}),
                     tmp_path / "r", representation="oriented", progress=False)


def test_a_checkpoint_whose_mlp_takes_other_chunks_is_refused(tiny_mlp_run, tmp_path):
    import shutil

    from afford.policy import CheckpointError

    run = tmp_path / "run"
    shutil.copytree(tiny_mlp_run, run)
    path = run / "checkpoint" / "config.json"
    config = json.loads(path.read_text())
    config["network"]["horizon"] = 8
    path.write_text(json.dumps(config))
    with pytest.raises(CheckpointError, match="chunks of 8 steps, not 16"):
        Policy.load(run)


def test_nan_in_training_data(tmp_path):
    obs, actions = make_windows(n=4)
    actions[1, 2, 3] = np.nan
    with pytest.raises(ValueError, match="actions contains NaN"):
        train_policy(obs, actions, tiny_config(), tmp_path / "r", representation="oriented",
                     progress=False)


def test_unknown_representation_and_preset(tmp_path):
    obs, actions = make_windows(n=4)
    with pytest.raises(ValueError, match="representation must be one of"):
        train_policy(obs, actions, tiny_config(), tmp_path / "r", representation="polar",
                     progress=False)
    with pytest.raises(ValueError, match="unknown preset 'quick'"):
        train_policy(obs, actions, "quick", tmp_path / "r", representation="oriented",
                     progress=False)


def test_baseline_state_has_its_own_dims(tmp_path):
    obs, actions = make_windows(n=6, state_dim=BASELINE)
    train_policy(obs, actions, tiny_config(epochs=1), tmp_path / "g", representation="global",
                 progress=False)
    policy = Policy.load(tmp_path / "g", expect_representation="global")
    assert policy.state_dim == BASELINE and policy.model.config.cond_dim == 2 * BASELINE
    assert policy.act(obs[:2]).shape == (2, 8, 11)
    with pytest.raises(ValueError, match=f"must be {BASELINE} for representation 'global'"):
        policy.act(np.zeros((2, 16)))


def test_a_training_state_without_its_fields_cannot_be_resumed(tmp_path, tiny_run):
    import shutil

    from afford.policy.checkpoint import CheckpointError

    out, _, obs, actions = tiny_run
    run = tmp_path / "run"
    shutil.copytree(out, run)
    state = run / "checkpoint" / "train_state.json"
    data = json.loads(state.read_text())
    data.pop("ema")
    state.write_text(json.dumps(data))
    with pytest.raises(CheckpointError, match=r"lacks \['ema'\]: cannot resume"):
        train_policy(obs, actions, tiny_config(), run, representation="oriented", progress=False, resume=True)


def test_a_policy_trained_on_its_own_progress_expects_it_with_each_state(tmp_path):
    from afford.data import load_training_windows, make_synthetic_episode
    from afford.policy.checkpoint import CheckpointError
    from afford.policy.train import train_on_windows

    eps = [make_synthetic_episode(i, tasks=("T1",), steps_per_task=24) for i in range(2)]
    data = {"noise_copies": 1, "progress_input": True}
    w = load_training_windows(eps, "oriented", task="T1", **data)
    r = train_on_windows(w, tiny_config(epochs=1, data=data), tmp_path / "r", progress=False)
    policy = Policy.load(r.checkpoint, jit=False)
    assert policy.progress_input and policy.state_dim == STATE + 1
    assert policy.act(np.zeros((2, STATE + 1))).shape == (8, 11)
    with pytest.raises(ValueError, match=f"state dimension must be {STATE + 1}"):
        policy.act(np.zeros((2, STATE)))
    config_file = r.checkpoint / "config.json"
    cfg = json.loads(config_file.read_text())
    cfg["progress_input"] = False  # the normaliser still covers the progress: refused
    config_file.write_text(json.dumps(cfg))
    with pytest.raises(CheckpointError, match=f"covers {STATE + 1} dimensions, expected {STATE}"):
        Policy.load(r.checkpoint)
    cfg["progress_input"] = "yes"
    config_file.write_text(json.dumps(cfg))
    with pytest.raises(CheckpointError, match="progress_input must be true or false"):
        Policy.load(r.checkpoint)


@pytest.mark.parametrize("prediction_type", ["epsilon", "sample", "v_prediction"])
def test_the_diffusion_loss_regresses_what_the_prediction_type_names(prediction_type):
    """A denoiser that returns the clean chunk's own noise, the clean chunk or their velocity
    has zero loss under exactly one prediction type."""
    import torch

    from afford.policy.config import SchedulerConfig
    from afford.policy.schedulers import make_train_scheduler
    from afford.policy.train import diffusion_loss

    sched = make_train_scheduler(SchedulerConfig(prediction_type=prediction_type))
    a0 = torch.rand(8, 16, 11) * 2 - 1

    def oracle(kind):
        def model(noisy, t, cond):
            ab = sched.alphas_cumprod[t].view(-1, 1, 1)
            noise = (noisy - ab.sqrt() * a0) / (1 - ab).sqrt()
            return {"epsilon": noise, "sample": a0, "v_prediction": ab.sqrt() * noise - (1 - ab).sqrt() * a0}[kind]
        return model

    for kind in ("epsilon", "sample", "v_prediction"):
        loss = diffusion_loss(oracle(kind), sched, a0, None, torch.Generator().manual_seed(0), prediction_type)
        assert (loss.item() < 1e-8) == (kind == prediction_type), (kind, loss.item())
