import pytest
import torch

from afford.policy import PRESETS, ConditionalUnet1D, NetworkConfig, count_parameters
from afford.policy.network import (
    ConditionalResidualMLP,
    horizon_problem,
    make_network,
    train_step_gflop,
)


def test_output_has_the_shape_of_the_noisy_chunk():
    net = ConditionalUnet1D(NetworkConfig(cond_dim=38, down_dims=(16, 32, 64), step_embed_dim=16))
    x = torch.randn(3, 16, 11)
    out = net(x, torch.tensor([0, 50, 99]), torch.randn(3, 38))
    assert out.shape == x.shape
    # A scalar diffusion step is broadcast over the batch.
    assert net(x, torch.tensor(7), torch.randn(3, 38)).shape == x.shape


def test_condition_and_step_change_the_output():
    torch.manual_seed(0)
    net = ConditionalUnet1D(NetworkConfig(down_dims=(16, 32), step_embed_dim=16, n_groups=4))
    x = torch.randn(2, 16, 11)
    c = torch.randn(2, 32)
    base = net(x, torch.tensor(10), c)
    assert not torch.allclose(base, net(x, torch.tensor(10), c + 1.0))
    assert not torch.allclose(base, net(x, torch.tensor(90), c))


def test_paper_preset_has_8_08M_parameters_within_2_percent():
    cfg = PRESETS["paper"]
    n = count_parameters(ConditionalUnet1D(cfg.network(action_dim=11, cond_dim=32)))
    assert abs(n - 8.08e6) / 8.08e6 < 0.02, n
    assert cfg.epochs == 4500 and cfg.lr == 1e-4 and cfg.betas == (0.95, 0.999)


def test_cpu_preset_is_much_smaller_than_paper():
    small = count_parameters(ConditionalUnet1D(PRESETS["cpu"].network(11, 32)))
    assert small < 0.25 * count_parameters(ConditionalUnet1D(PRESETS["paper"].network(11, 32)))


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"kernel_size": 4}, "kernel_size"),
        ({"down_dims": (12, 24)}, "down_dims"),
        ({"down_dims": ()}, "down_dims"),
        ({"action_dim": 0}, "action_dim"),
        ({"step_embed_dim": 15}, "step_embed_dim"),
    ],
)
def test_bad_network_config_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        NetworkConfig(**kwargs)


def test_round_trip_and_unknown_fields():
    cfg = NetworkConfig(down_dims=(16, 32), step_embed_dim=16)
    assert NetworkConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="unknown fields"):
        NetworkConfig.from_dict({**cfg.to_dict(), "depth": 3})


def test_the_mlp_denoiser_keeps_the_chunks_shape_and_hears_condition_and_step():
    torch.manual_seed(0)
    cfg = NetworkConfig(cond_dim=38, denoiser="mlp", width=32, blocks=2, step_embed_dim=16)
    net = make_network(cfg)
    assert isinstance(net, ConditionalResidualMLP)
    x, c = torch.randn(3, 16, 11), torch.randn(3, 38)
    # Each block starts as the identity (its last layer is zero), so train a step first:
    # otherwise only the input layer would carry the condition.
    opt = torch.optim.SGD(net.parameters(), lr=0.1)
    net(x, torch.tensor([1, 2, 3]), c).square().mean().backward()
    opt.step()
    base = net(x, torch.tensor([0, 50, 99]), c)
    assert base.shape == x.shape
    assert net(x, torch.tensor(7), c).shape == x.shape  # a scalar step is broadcast
    assert not torch.allclose(base, net(x, torch.tensor([0, 50, 99]), c + 1.0))
    assert not torch.allclose(base, net(x, torch.tensor([9, 60, 10]), c))


def test_each_denoiser_names_the_chunks_it_cannot_take():
    assert horizon_problem(NetworkConfig(denoiser="mlp", horizon=16), 16) is None
    assert "16 steps, not 12" in horizon_problem(NetworkConfig(denoiser="mlp", horizon=16), 12)
    assert horizon_problem(NetworkConfig(down_dims=(16, 32, 64)), 16) is None
    assert "divisible by the U-Net's 4" in horizon_problem(NetworkConfig(down_dims=(16, 32, 64)), 14)
    with pytest.raises(ValueError, match="denoiser"):
        NetworkConfig(denoiser="transformer")


def test_a_network_config_from_before_the_mlp_reads_as_its_unet():
    old = {k: v for k, v in NetworkConfig(down_dims=(16, 32), step_embed_dim=16).to_dict().items()
           if k not in ("denoiser", "horizon", "width", "blocks")}
    cfg = NetworkConfig.from_dict(old)
    assert cfg.denoiser == "unet" and isinstance(make_network(cfg), ConditionalUnet1D)


def test_the_default_preset_trains_with_at_most_a_fifth_of_the_cpu_presets_arithmetic():
    """Issue 55's budget: steps x GFLOP a step. Both presets train on the same windows at the
    same batch, so their steps are in the ratio of their epochs."""
    def arithmetic(name):
        preset = PRESETS[name]
        return preset.epochs * train_step_gflop(preset.network(11, 32).to_dict(), preset.batch_size)

    fast, cpu = PRESETS["fast"], PRESETS["cpu"]
    assert fast.batch_size == cpu.batch_size
    assert arithmetic("fast") <= arithmetic("cpu") / 5, (arithmetic("fast"), arithmetic("cpu"))
    assert arithmetic("mlp") <= arithmetic("cpu") / 5


def test_an_unknown_prediction_type_is_refused_naming_the_choices():
    from afford.policy.config import SchedulerConfig

    with pytest.raises(ValueError, match=r"prediction_type must be one of \('epsilon', 'sample', 'v_prediction'\)"):
        SchedulerConfig(prediction_type="velocity")
