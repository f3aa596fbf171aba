"""Noise-prediction network: a 1D temporal convolutional U-Net with FiLM.

The architecture follows Chi et al. 2023 (Diffusion Policy, ``ConditionalUnet1D``):
residual blocks of two Conv1d-GroupNorm-Mish layers, each block modulated by a
FiLM scale and bias predicted from [diffusion-step embedding, flattened
observations]; skip connections between the down and up paths; a sinusoidal
embedding of the diffusion step followed by a small MLP. The convolution runs over
the time axis of the action chunk, so the channel count is the action dimension.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import torch
from torch import nn


@dataclass(frozen=True)
class NetworkConfig:
    """Everything needed to rebuild the network (stored in every checkpoint)."""

    action_dim: int = 11
    cond_dim: int = 32  # obs_horizon * state_dim
    down_dims: tuple[int, ...] = (256, 512, 1024)
    step_embed_dim: int = 256
    kernel_size: int = 5
    n_groups: int = 8

    def __post_init__(self):
        object.__setattr__(self, "down_dims", tuple(int(d) for d in self.down_dims))
        for name in ("action_dim", "cond_dim", "step_embed_dim", "kernel_size", "n_groups"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"network {name} must be a positive integer, got {value!r}")
        if not self.down_dims:
            raise ValueError("network down_dims must name at least one level, got ()")
        for d in self.down_dims:
            if d < 1 or d % self.n_groups:
                raise ValueError(
                    f"network down_dims entries must be positive multiples of n_groups="
                    f"{self.n_groups}, got {self.down_dims}"
                )
        if self.kernel_size % 2 == 0:
            raise ValueError(f"network kernel_size must be odd, got {self.kernel_size}")
        if self.step_embed_dim % 2:
            raise ValueError(f"network step_embed_dim must be even, got {self.step_embed_dim}")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["down_dims"] = list(self.down_dims)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> NetworkConfig:
        if not isinstance(d, dict):
            raise ValueError(f"network config must be a mapping, got {type(d).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"network config has unknown fields {sorted(unknown)}")
        return cls(**d)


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
        self.step_encoder = nn.Sequential(
            SinusoidalStepEmbedding(e), nn.Linear(e, 4 * e), nn.Mish(), nn.Linear(4 * e, e)
        )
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

    @property
    def horizon_multiple(self) -> int:
        return 2 ** (len(self.config.down_dims) - 1)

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


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())
