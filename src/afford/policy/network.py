"""Noise-prediction networks (denoisers): the paper's 1D temporal U-Net, and a residual MLP.

``unet`` follows Chi et al. 2023 (Diffusion Policy, ``ConditionalUnet1D``):
residual blocks of two Conv1d-GroupNorm-Mish layers, each block modulated by a
FiLM scale and bias predicted from [diffusion-step embedding, flattened
observations]; skip connections between the down and up paths; a sinusoidal
embedding of the diffusion step followed by a small MLP. The convolution runs over
the time axis of the action chunk, so the channel count is the action dimension.

``mlp`` (:class:`ConditionalResidualMLP`) sees the whole 16-step chunk at once as one
flat vector and conditions every residual block by FiLM from the same [step embedding,
observations]. A chunk of 16 x 11 numbers is small enough that a dense layer costs less
than the U-Net's convolutions over it, and dense layers run near a core's matmul rate
at any batch (docs/policy.md, "A denoiser without convolutions").
"""

from __future__ import annotations

import math

import torch
from torch import nn

from afford.policy.config import NetworkConfig


class SinusoidalStepEmbedding(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        half = dim // 2
        freqs = torch.exp(-math.log(10000.0) * torch.arange(half, dtype=torch.float32) / (half - 1))
        # Not a parameter and not saved: it is a pure function of ``dim``.
        self.register_buffer("freqs", freqs, persistent=False)

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        x = t.to(self.freqs.dtype)[:, None] * self.freqs[None, :]
        return torch.cat([x.sin(), x.cos()], dim=-1)


class Conv1dBlock(nn.Sequential):
    def __init__(self, c_in: int, c_out: int, kernel_size: int, n_groups: int):
        super().__init__(
            nn.Conv1d(c_in, c_out, kernel_size, padding=kernel_size // 2),
            nn.GroupNorm(n_groups, c_out),
            nn.Mish(),
        )


def step_encoder(dim: int) -> nn.Sequential:
    """The diffusion step as a ``dim``-D vector: sinusoidal features through a small MLP
    (Chi et al.'s, shared by both denoisers)."""
    return nn.Sequential(SinusoidalStepEmbedding(dim), nn.Linear(dim, 4 * dim), nn.Mish(), nn.Linear(4 * dim, dim))


class ConditionalResidualBlock1D(nn.Module):
    """Two conv blocks; the first one's output is FiLM-modulated by the condition."""

    def __init__(self, c_in: int, c_out: int, cond_dim: int, kernel_size: int, n_groups: int):
        super().__init__()
        self.block1 = Conv1dBlock(c_in, c_out, kernel_size, n_groups)
        self.block2 = Conv1dBlock(c_out, c_out, kernel_size, n_groups)
        self.c_out = c_out
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * c_out))
        self.residual = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        h = self.block1(x)
        scale, bias = self.film(cond).unsqueeze(-1).chunk(2, dim=1)
        h = self.block2(scale * h + bias)
        return h + self.residual(x)


class ConditionalUnet1D(nn.Module):
    """eps_theta(noisy action chunk, diffusion step, observation condition).

    ``forward(sample (B, T, action_dim), timestep (B,) or scalar, cond (B, cond_dim))``
    returns the predicted noise with the shape of ``sample``. ``T`` must be divisible
    by ``2 ** (len(down_dims) - 1)``.
    """

    def __init__(self, config: NetworkConfig):
        super().__init__()
        self.config = config
        c = config
        e = c.step_embed_dim
        self.step_encoder = step_encoder(e)
        film_dim = e + c.cond_dim
        dims = [c.action_dim, *c.down_dims]
        pairs = list(zip(dims[:-1], dims[1:], strict=True))
        k, g = c.kernel_size, c.n_groups

        def block(i, o):
            return ConditionalResidualBlock1D(i, o, film_dim, k, g)

        self.down = nn.ModuleList()
        for level, (d_in, d_out) in enumerate(pairs):
            last = level == len(pairs) - 1
            self.down.append(
                nn.ModuleList(
                    [
                        block(d_in, d_out),
                        block(d_out, d_out),
                        nn.Conv1d(d_out, d_out, 3, stride=2, padding=1) if not last else nn.Identity(),
                    ]
                )
            )
        mid = c.down_dims[-1]
        self.mid = nn.ModuleList([block(mid, mid), block(mid, mid)])
        self.up = nn.ModuleList()
        # As in Chi et al., every up level upsamples: the deepest level is never
        # downsampled, so the up path has one level fewer and undoes every stride.
        for d_in, d_out in reversed(pairs[1:]):
            self.up.append(
                nn.ModuleList(
                    [
                        block(2 * d_out, d_in),
                        block(d_in, d_in),
                        nn.ConvTranspose1d(d_in, d_in, 4, stride=2, padding=1),
                    ]
                )
            )
        start = c.down_dims[0]
        self.final = nn.Sequential(Conv1dBlock(start, start, k, g), nn.Conv1d(start, c.action_dim, 1))

    def forward(self, sample: torch.Tensor, timestep, cond: torch.Tensor) -> torch.Tensor:
        t = timestep if torch.is_tensor(timestep) else torch.as_tensor(timestep, device=sample.device)
        if t.ndim == 0:
            t = t.expand(sample.shape[0])
        film = torch.cat([self.step_encoder(t), cond], dim=-1)
        x = sample.transpose(1, 2)  # (B, action_dim, T): convolve over time
        skips = []
        for res1, res2, downsample in self.down:
            x = res2(res1(x, film), film)
            skips.append(x)
            x = downsample(x)
        for res in self.mid:
            x = res(x, film)
        for res1, res2, upsample in self.up:
            x = torch.cat([x, skips.pop()], dim=1)
            x = upsample(res2(res1(x, film), film))
        return self.final(x).transpose(1, 2)


class ConditionalResidualMLPBlock(nn.Module):
    """LayerNorm, a dense layer FiLM-modulated by the condition, Mish, a dense layer; plus
    the input. The second layer starts at zero, so each block starts as the identity."""

    def __init__(self, width: int, cond_dim: int):
        super().__init__()
        self.norm = nn.LayerNorm(width)
        self.fc1 = nn.Linear(width, width)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * width))
        self.act = nn.Mish()
        self.fc2 = nn.Linear(width, width)
        nn.init.zeros_(self.fc2.weight)
        nn.init.zeros_(self.fc2.bias)

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        scale, bias = self.film(cond).chunk(2, dim=-1)
        h = self.fc1(self.norm(x)) * (1 + scale) + bias
        return x + self.fc2(self.act(h))


class ConditionalResidualMLP(nn.Module):
    """The denoiser over the flattened chunk: ``forward(sample (B, T, action_dim), timestep,
    cond (B, cond_dim))`` -> what the scheduler's ``prediction_type`` names (the noise, the
    clean chunk or the velocity) with the shape of ``sample``; ``T`` must be the configured
    ``horizon``."""

    def __init__(self, config: NetworkConfig):
        super().__init__()
        self.config = config
        c = config
        e = c.step_embed_dim
        self.step_encoder = step_encoder(e)
        film_dim = e + c.cond_dim
        flat = c.horizon * c.action_dim
        self.inp = nn.Linear(flat + film_dim, c.width)
        self.blocks = nn.ModuleList(ConditionalResidualMLPBlock(c.width, film_dim) for _ in range(c.blocks))
        self.out = nn.Sequential(nn.LayerNorm(c.width), nn.Mish(), nn.Linear(c.width, flat))

    def forward(self, sample: torch.Tensor, timestep, cond: torch.Tensor) -> torch.Tensor:
        t = timestep if torch.is_tensor(timestep) else torch.as_tensor(timestep, device=sample.device)
        if t.ndim == 0:
            t = t.expand(sample.shape[0])
        film = torch.cat([self.step_encoder(t), cond], dim=-1)
        x = self.inp(torch.cat([sample.flatten(1), film], dim=-1))
        for block in self.blocks:
            x = block(x, film)
        return self.out(x).view_as(sample)


def make_network(config: NetworkConfig) -> nn.Module:
    """The denoiser ``config`` describes."""
    return ConditionalResidualMLP(config) if config.denoiser == "mlp" else ConditionalUnet1D(config)


def horizon_problem(config: NetworkConfig, action_horizon: int) -> str | None:
    """Why ``config``'s denoiser cannot take chunks of ``action_horizon`` steps, or None."""
    if config.denoiser == "mlp":
        if action_horizon != config.horizon:
            return f"the MLP denoiser takes chunks of {config.horizon} steps, not {action_horizon}"
        return None
    multiple = 2 ** (len(config.down_dims) - 1)
    if action_horizon % multiple:
        return (f"action_horizon {action_horizon} is not divisible by the U-Net's {multiple} "
                f"(down_dims {config.down_dims})")
    return None


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def gflop(fn) -> float:
    """Floating-point operations (GFLOP) of the convolutions and matmuls ``fn()`` runs
    (``torch.utils.flop_counter``; elementwise work is not counted)."""
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as counter:
        fn()
    return counter.get_total_flops() / 1e9


def train_step_gflop(network: dict, batch_size: int) -> float:
    """GFLOP of one training step (forward and backward) of the denoiser ``network`` (a
    checkpoint's ``network`` config) at ``batch_size``: what ``afford bench recipe`` multiplies
    by a policy's steps."""
    cfg = NetworkConfig.from_dict(network)
    model = make_network(cfg)
    x = torch.zeros(batch_size, cfg.horizon, cfg.action_dim)
    t = torch.zeros(batch_size, dtype=torch.long)
    c = torch.zeros(batch_size, cfg.cond_dim)
    return gflop(lambda: model(x, t, c).square().mean().backward())
