"""``benchmarks/policy_speed.py``: the policy's size, step time and sampling latency per preset
(what ``afford bench policy`` was before issue 56)."""

import json

import numpy as np
import pytest


@pytest.fixture
def policy_speed(benchmark_script):
    return benchmark_script("policy_speed")


def test_the_policy_speed_benchmark_measures_what_it_says(policy_speed, capsys):
    assert policy_speed.main(["--presets", "cpu", "--min-time", "0", "--repeats", "1", "--batch-size", "16",
                                "--json"]) == 0
    res = json.loads(capsys.readouterr().out)["results"][0]
    # what is measured, not how fast this machine happens to be today (no timing assertions)
    from afford.frames import make_representation
    from afford.policy import get_preset
    from afford.policy.network import ConditionalUnet1D, count_parameters

    cfg = get_preset("cpu")
    cond_dim = 2 * make_representation("oriented").state_dim  # two observed steps
    assert res["preset"] == "cpu" and res["train_batch"] == 16
    assert res["parameters"] == count_parameters(ConditionalUnet1D(cfg.network(action_dim=11, cond_dim=cond_dim)))
    assert res["ddpm_steps"] == cfg.scheduler.num_train_timesteps == 100
    assert res["fast_sampler"] == f"{cfg.scheduler.sampler}-{cfg.scheduler.num_inference_steps}"
    for b in (1, 32):
        assert np.isfinite(res[f"ddpm_b{b}_ms"]) and np.isfinite(res[f"fast_b{b}_ms"])
        assert np.isclose(res[f"ratio_b{b}"], res[f"ddpm_b{b}_ms"] / res[f"fast_b{b}_ms"])
    from afford.policy.inference import COHERENT_CANDIDATES

    assert res["candidates"] == COHERENT_CANDIDATES and np.isfinite(res["act_b1_ms"])
    # The arithmetic floors: the act counts one forward at batch `candidates` per denoising
    # step; a training step at batch 16 counts its backward too, so more than twice the
    # forward at its batch (twice the forward at batch `candidates`, 8).
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    model = ConditionalUnet1D(cfg.network(action_dim=11, cond_dim=cond_dim)).eval()
    with FlopCounterMode(display=False) as fc, torch.inference_mode():
        model(torch.zeros(COHERENT_CANDIDATES, 16, 11), torch.zeros(COHERENT_CANDIDATES, dtype=torch.long),
              torch.zeros(COHERENT_CANDIDATES, cond_dim))
    steps = cfg.scheduler.num_inference_steps
    assert np.isclose(res["act_b1_gflop"], steps * fc.get_total_flops() / 1e9)
    assert res["train_step_gflop"] > 2 * (16 / COHERENT_CANDIDATES) * fc.get_total_flops() / 1e9  # fwd + bwd
    assert res["matmul_gflops"] > 0
    assert np.isclose(res["act_b1_floor_ms"], 1e3 * res["act_b1_gflop"] / res["matmul_gflops"])
    assert np.isclose(res["train_step_floor_ms"], 1e3 * res["train_step_gflop"] / res["matmul_gflops"])


def test_the_policy_speed_benchmark_refuses_bad_counts_and_presets(policy_speed, capsys):
    with pytest.raises(SystemExit) as exc:
        policy_speed.main(["--batch-size", "0"])
    assert exc.value.code == 2 and "--batch-size: must be >= 1, got 0" in capsys.readouterr().err
    assert policy_speed.main(["--presets", "huge"]) == 2
    assert "unknown preset 'huge'" in capsys.readouterr().err
