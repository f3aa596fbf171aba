import pytest
import torch

from afford.policy import PRESETS, ConditionalUnet1D, NetworkConfig, count_parameters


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
        NetworkConfig.from_dict({**cfg.to_dict(), "width": 3})
