"""Tiny synthetic windows and tiny configs so that policy tests run in seconds."""

import numpy as np
import pytest

from afford.frames import make_representation
from afford.policy.config import SchedulerConfig, TrainConfig


def make_windows(n=6, state_dim=None, seed=0, horizon=16):
    """``n`` windows whose action chunks are distinct smooth functions of the observation
    (``state_dim``: the oriented state's by default)."""
    if state_dim is None:
        state_dim = make_representation("oriented").state_dim
    rng = np.random.default_rng(seed)
    # the first 16 dimensions and the actions draw from one stream whatever state_dim is,
    # the rest from another, so a longer state keeps the same windows
    obs = rng.uniform(-1, 1, size=(n, 2, min(state_dim, 16)))
    extra = np.random.default_rng([seed, state_dim]).uniform(-1, 1, size=(n, 2, max(state_dim - 16, 0)))
    obs = np.concatenate([obs, extra], axis=2).astype(np.float32)
    s = np.linspace(0.0, 1.0, horizon)
    actions = np.zeros((n, horizon, 11), np.float32)
    for i in range(n):
        goal = rng.uniform(-1, 1, 9)
        actions[i, :, :9] = obs[i, 1, :9] * (1 - s[:, None]) + goal * s[:, None]
        actions[i, :, 9] = s > rng.uniform(0.2, 0.8)
        actions[i, :, 10] = s
    return obs, actions


def tiny_config(**changes) -> TrainConfig:
    cfg = TrainConfig(
        preset="test",
        down_dims=(16, 32),
        step_embed_dim=16,
        kernel_size=3,
        n_groups=4,
        scheduler=SchedulerConfig(num_inference_steps=8),
        epochs=4,
        batch_size=8,
        lr=3e-3,
        warmup_steps=2,
        checkpoint_every=2,
    )
    return cfg.replace(**changes) if changes else cfg


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """A short training run (not converged) shared by the checkpoint/inference tests."""
    from afford.policy.train import train_policy

    obs, actions = make_windows()
    out = tmp_path_factory.mktemp("policy") / "run"
    result = train_policy(obs, actions, tiny_config(), out, representation="oriented",
                          task="T1", progress=False)
    return out, result, obs, actions


@pytest.fixture(scope="session")
def tiny_mlp_run(tmp_path_factory):
    """A short training run of the MLP denoiser; its run directory."""
    from afford.policy.train import train_policy

    obs, actions = make_windows()
    out = tmp_path_factory.mktemp("policy") / "mlp"
    train_policy(obs, actions, tiny_config(denoiser="mlp", width=32, blocks=2), out, representation="oriented",
                 task="T1", progress=False)
    return out
