"""The image-based baseline's encoders: camera images -> a condition for the denoiser.

As Chi et al. 2023 (Diffusion Policy, image variant): one encoder per camera, spatial
softmax in place of global pooling (each of 32 maps projected from the last feature map
becomes the expected image position of its activation, a "keypoint"), a linear layer to the
configured number of features, GroupNorm instead of BatchNorm (batch statistics and an
EMA of the weights do not mix). The features of every camera and observed step are
concatenated with the flattened proprioceptive states and condition the same denoisers
as every other policy (``afford.policy.network``), trained end to end.

``small`` is four 3x3 convolutions (16-32-64-64 channels, the first three with stride 2)
so that a policy trains in minutes on a CPU; ``resnet18`` is He et al.'s ResNet-18 (its
four stages of two basic blocks) with GroupNorm, for a GPU. Written here because
torchvision does not import beside the CPU build of torch this project pins.

Images enter as uint8 ``(B, obs_horizon, cameras, H, W, 3)``; :func:`shift_images` is
the training augmentation (a random crop of the replicate-padded image, as DrQ).
"""

from __future__ import annotations

import math

import torch
from torch import nn

from afford.policy.config import NetworkConfig, VisionConfig
from afford.policy.network import make_network


def _norm(channels: int) -> nn.GroupNorm:
    return nn.GroupNorm(min(8, channels // 4) or 1, channels)


def small_cnn() -> tuple[nn.Module, int]:
    layers, c_in = [], 3
    for i, c_out in enumerate((16, 32, 64, 64)):
        layers += [nn.Conv2d(c_in, c_out, 3, stride=2 if i < 3 else 1, padding=1), _norm(c_out), nn.Mish()]
        c_in = c_out
    return nn.Sequential(*layers), c_in


class BasicBlock(nn.Module):
    def __init__(self, c_in: int, c_out: int, stride: int):
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(c_in, c_out, 3, stride=stride, padding=1, bias=False), _norm(c_out), nn.ReLU(),
            nn.Conv2d(c_out, c_out, 3, padding=1, bias=False), _norm(c_out))
        self.skip = (nn.Identity() if stride == 1 and c_in == c_out else
                     nn.Sequential(nn.Conv2d(c_in, c_out, 1, stride=stride, bias=False), _norm(c_out)))

    def forward(self, x):
        return torch.relu(self.body(x) + self.skip(x))


def resnet18() -> tuple[nn.Module, int]:
    layers = [nn.Conv2d(3, 64, 7, stride=2, padding=3, bias=False), _norm(64), nn.ReLU(),
              nn.MaxPool2d(3, stride=2, padding=1)]
    c_in = 64
    for c_out, stride in ((64, 1), (128, 2), (256, 2), (512, 2)):
        layers += [BasicBlock(c_in, c_out, stride), BasicBlock(c_out, c_out, 1)]
        c_in = c_out
    return nn.Sequential(*layers), c_in


BACKBONE_FACTORIES = {"small": small_cnn, "resnet18": resnet18}
KEYPOINTS = 32  # spatial-softmax keypoints per camera (robomimic's default)
# The softmax's starting temperature: at 1 the maps of a freshly made encoder gave near-uniform
# weights, so that four different images' features differed by 0.03 and a tiny policy could not
# tell them apart in 150 steps (tests/policy/test_vision.py); at 0.1 each keypoint starts sharp.
INITIAL_TEMPERATURE = 0.1


class SpatialSoftmax(nn.Module):
    """(B, C, H, W) -> (B, 2K): a 1x1 convolution to ``keypoints`` maps, then per map the
    softmax-weighted mean image position in [-1, 1] (x, then y), as robomimic's. The maps
    are not normalised and the softmax has a learnt temperature, so a keypoint can sharpen
    onto one spot; after a GroupNorm it could not (the weights stayed near uniform and the
    keypoints of different images within 0.01 of each other)."""

    def __init__(self, channels: int, keypoints: int = KEYPOINTS):
        super().__init__()
        self.maps = nn.Conv2d(channels, keypoints, 1)
        self.log_temperature = nn.Parameter(torch.tensor(math.log(INITIAL_TEMPERATURE)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.maps(x)
        b, k, h, w = x.shape
        weights = torch.softmax(x.flatten(2) / self.log_temperature.exp(), dim=-1).view(b, k, h, w)
        ys = torch.linspace(-1.0, 1.0, h, device=x.device, dtype=x.dtype)
        xs = torch.linspace(-1.0, 1.0, w, device=x.device, dtype=x.dtype)
        return torch.cat([(weights.sum(2) * xs).sum(-1), (weights.sum(3) * ys).sum(-1)], dim=-1)


class CameraEncoder(nn.Module):
    """One camera's uint8 images (N, H, W, 3) -> features (N, features)."""

    def __init__(self, config: VisionConfig):
        super().__init__()
        self.backbone, channels = BACKBONE_FACTORIES[config.backbone]()
        self.keypoints = SpatialSoftmax(channels, KEYPOINTS)
        self.out = nn.Linear(2 * KEYPOINTS, config.features)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        x = images.permute(0, 3, 1, 2).float() * (2.0 / 255.0) - 1.0
        return self.out(self.keypoints(self.backbone(x)))


class ImageConditionedNet(nn.Module):
    """A denoiser whose condition is [flattened states, image features of every camera and step].

    ``condition(states (B, obs_horizon * state_dim), images (B, obs_horizon, cameras, H, W, 3))``
    is computed once per chunk; ``forward(sample, timestep, condition)`` is the denoiser's,
    so samplers call it as any other policy's network."""

    def __init__(self, network: NetworkConfig, vision: VisionConfig):
        super().__init__()
        self.config = network
        self.vision_config = vision
        self.cameras = nn.ModuleDict({cam: CameraEncoder(vision) for cam in vision.cameras})
        self.denoiser = make_network(network)

    def condition(self, states: torch.Tensor, images: torch.Tensor) -> torch.Tensor:
        b, steps, n_cam = images.shape[:3]
        feats = [self.cameras[cam](images[:, :, k].flatten(0, 1)).view(b, steps, -1)
                 for k, cam in enumerate(self.vision_config.cameras)]
        return torch.cat([states, torch.cat(feats, dim=-1).flatten(1)], dim=-1)

    def forward(self, sample: torch.Tensor, timestep, cond: torch.Tensor, images: torch.Tensor | None = None):
        if images is not None:  # training: the condition is computed with the graph
            cond = self.condition(cond, images)
        return self.denoiser(sample, timestep, cond)


def vision_cond_dim(vision: VisionConfig | None, obs_horizon: int) -> int:
    """The numbers the image features add to the denoiser's condition."""
    return 0 if vision is None else obs_horizon * len(vision.cameras) * vision.features


def make_policy_network(network: NetworkConfig, vision: VisionConfig | None) -> nn.Module:
    """The network a checkpoint holds: the denoiser alone, or with its image encoders."""
    return make_network(network) if vision is None else ImageConditionedNet(network, vision)


def shift_images(images: torch.Tensor, shift: int, generator: torch.Generator) -> torch.Tensor:
    """Each sample's images (B, ..., H, W, 3) moved by one random offset of up to ``shift``
    pixels per axis (the same for all its cameras and steps), the edge repeated."""
    if shift <= 0:
        return images
    b, h, w = images.shape[0], images.shape[-3], images.shape[-2]
    offsets = torch.randint(0, 2 * shift + 1, (b, 2), generator=generator, device=generator.device)
    flat = images.flatten(1, -4)  # (B, K, H, W, 3)
    x = flat.permute(0, 1, 4, 2, 3).flatten(1, 2).float()  # (B, K*3, H, W)
    padded = nn.functional.pad(x, (shift, shift, shift, shift), mode="replicate")
    rows = (offsets[:, 0, None] + torch.arange(h, device=images.device)).to(images.device)
    cols = (offsets[:, 1, None] + torch.arange(w, device=images.device)).to(images.device)
    out = padded[torch.arange(b, device=images.device)[:, None, None, None],
                 torch.arange(x.shape[1], device=images.device)[None, :, None, None],
                 rows[:, None, :, None], cols[:, None, None, :]]
    return out.view(b, -1, 3, h, w).permute(0, 1, 3, 4, 2).reshape(images.shape).to(images.dtype)
