"""Training/inference configuration and the named presets.

``paper``: the paper's Appendix (Diffusion Policy defaults of Chi et al., 4500
epochs) with U-Net widths chosen so that the network has 8.09M parameters for
11-D actions and a 32-D condition (the paper reports 8.08M). ``cpu``: a small
network and a higher learning rate so that one sub-task policy from ~10 demos
trains in a few minutes on 2 CPU cores and samples a chunk in a few ms.

``TrainConfig.data`` is the data recipe (:class:`afford.data.DataRecipe`: noisy
copies, sigma, subsampling, horizons, normaliser margin). Both presets use its
defaults (5 noisy copies, as the authors' code and every reported result).
"""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass, field, fields

from afford.data.recipe import DataRecipe

SAMPLERS = ("ddim", "ddpm")
PREDICTION_TYPES = ("epsilon", "sample", "v_prediction")  # what the denoiser regresses
DENOISERS = ("unet", "mlp")
BACKBONES = ("small", "resnet18")  # the image encoders of afford.policy.vision
CAMERAS = ("front", "wrist")  # the tea world's cameras an image policy may see


@dataclass(frozen=True)
class VisionConfig:
    """The image encoder of an image-conditioned policy (``afford.policy.vision``).

    One encoder per camera (``backbone``: ``small``, a four-layer CNN for a CPU, or
    ``resnet18``, Chi et al.'s ResNet-18 with GroupNorm), spatial softmax over its last
    feature map, and a linear layer to ``features`` numbers per camera and observed step.
    Images are ``image_size`` (height, width) RGB as recorded; training shifts each by up
    to ``shift`` pixels (a random crop of the replicate-padded image)."""

    cameras: tuple[str, ...] = CAMERAS
    image_size: tuple[int, int] = (48, 64)
    backbone: str = "small"
    features: int = 64
    shift: int = 3

    def __post_init__(self):
        object.__setattr__(self, "cameras", tuple(str(c) for c in self.cameras))
        object.__setattr__(self, "image_size", tuple(int(v) for v in self.image_size))
        if not self.cameras or len(set(self.cameras)) != len(self.cameras):
            raise ValueError(f"vision cameras must name one or more distinct cameras, got {self.cameras}")
        if self.backbone not in BACKBONES:
            raise ValueError(f"vision backbone must be one of {BACKBONES}, got {self.backbone!r}")
        if len(self.image_size) != 2 or min(self.image_size) < 16:
            raise ValueError(f"vision image_size must be (height, width), each >= 16 pixels, got {self.image_size}")
        for name, lo in (("features", 1), ("shift", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < lo:
                raise ValueError(f"vision {name} must be an integer >= {lo}, got {value!r}")

    def to_dict(self) -> dict:
        return {"cameras": list(self.cameras), "image_size": list(self.image_size), "backbone": self.backbone,
                "features": self.features, "shift": self.shift}

    @classmethod
    def from_dict(cls, d) -> VisionConfig:
        return _from_dict(cls, d, "vision")

    @classmethod
    def of_checkpoint(cls, config: dict) -> VisionConfig | None:
        """The image encoder a checkpoint config names (its ``vision``), None where it has none."""
        return None if config.get("vision") is None else cls.from_dict(config["vision"])


@dataclass(frozen=True)
class NetworkConfig:
    """Everything needed to rebuild the network (stored in every checkpoint).

    ``denoiser`` picks the architecture; ``down_dims``, ``kernel_size`` and ``n_groups``
    shape the ``unet``, ``width`` and ``blocks`` the ``mlp``, whose input size also
    depends on ``horizon`` (the chunk's steps; the U-Net convolves over any length).
    A checkpoint written before ``denoiser`` existed reads as the U-Net it holds."""

    action_dim: int = 11
    cond_dim: int = 32  # obs_horizon * state_dim
    down_dims: tuple[int, ...] = (256, 512, 1024)
    step_embed_dim: int = 256
    kernel_size: int = 5
    n_groups: int = 8
    denoiser: str = "unet"
    horizon: int = 16
    width: int = 512
    blocks: int = 3

    def __post_init__(self):
        object.__setattr__(self, "down_dims", tuple(int(d) for d in self.down_dims))
        if self.denoiser not in DENOISERS:
            raise ValueError(f"network denoiser must be one of {DENOISERS}, got {self.denoiser!r}")
        for name in ("action_dim", "cond_dim", "step_embed_dim", "kernel_size", "n_groups",
                     "horizon", "width", "blocks"):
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



@dataclass(frozen=True)
class SchedulerConfig:
    """The DDPM noise schedule (training) and the sampler used by ``Policy.act``."""

    num_train_timesteps: int = 100
    beta_schedule: str = "squaredcos_cap_v2"
    prediction_type: str = "epsilon"
    clip_sample: bool = True
    sampler: str = "ddim"  # fast sampler used by default at inference
    num_inference_steps: int = 10
    # Stochastic DDIM (eta=1) with diffusers' default "leading" spacing: on policies trained
    # for minutes it came within 3 mm of DDPM-100 where deterministic DDIM (eta=0) was 4x
    # worse (docs/policy.md).
    ddim_eta: float = 1.0
    timestep_spacing: str = "leading"

    def __post_init__(self):
        if self.sampler not in SAMPLERS:
            raise ValueError(f"scheduler sampler must be one of {SAMPLERS}, got {self.sampler!r}")
        if not 1 <= self.num_inference_steps <= self.num_train_timesteps:
            raise ValueError(
                f"scheduler num_inference_steps must be in [1, {self.num_train_timesteps}], "
                f"got {self.num_inference_steps}"
            )
        if not 0.0 <= self.ddim_eta <= 1.0:
            raise ValueError(f"scheduler ddim_eta must be in [0, 1], got {self.ddim_eta}")
        if self.timestep_spacing not in ("leading", "trailing", "linspace"):
            raise ValueError(
                "scheduler timestep_spacing must be 'leading', 'trailing' or 'linspace', "
                f"got {self.timestep_spacing!r}"
            )
        if self.prediction_type not in PREDICTION_TYPES:
            raise ValueError(
                f"scheduler prediction_type must be one of {PREDICTION_TYPES}, got {self.prediction_type!r}"
            )

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> SchedulerConfig:
        return _from_dict(cls, d, "scheduler")


@dataclass(frozen=True)
class TrainConfig:
    """Hyper-parameters of one training run. Dimensions come from the data."""

    preset: str = "custom"
    denoiser: str = "unet"  # "unet" (Chi et al.'s, the paper's) or "mlp" (afford.policy.network)
    width: int = 512  # the MLP's hidden width
    blocks: int = 3  # the MLP's residual blocks
    down_dims: tuple[int, ...] = (128, 256, 256)
    step_embed_dim: int = 128
    kernel_size: int = 5
    n_groups: int = 8
    scheduler: SchedulerConfig = field(default_factory=SchedulerConfig)
    epochs: int = 4500
    batch_size: int = 256
    lr: float = 1e-4
    weight_decay: float = 1e-6
    betas: tuple[float, float] = (0.95, 0.999)
    # torch's fused AdamW: the same update in one kernel instead of a loop over the tensors;
    # on one CPU core the loop cost as much as a third of a small network's step.
    fused_adamw: bool = False
    warmup_steps: int = 500
    lr_schedule: str = "cosine"  # "cosine" (with warm-up, as Chi et al.) or "constant" (warm-up, then flat)
    ema_power: float = 0.75
    ema_max_decay: float = 0.9999
    checkpoint_every: int = 100  # epochs; a killed run loses at most this many
    mixed_precision: str = "no"  # passed to accelerate ("no", "fp16", "bf16")
    data: DataRecipe = field(default_factory=DataRecipe)  # how the windows are cut
    vision: VisionConfig | None = None  # the image encoder; only the image-based baseline has one

    def __post_init__(self):
        object.__setattr__(self, "down_dims", tuple(int(d) for d in self.down_dims))
        object.__setattr__(self, "betas", tuple(float(b) for b in self.betas))
        if isinstance(self.scheduler, dict):
            object.__setattr__(self, "scheduler", SchedulerConfig.from_dict(self.scheduler))
        if isinstance(self.data, dict):
            object.__setattr__(self, "data", DataRecipe.from_dict(self.data))
        if isinstance(self.vision, dict):
            object.__setattr__(self, "vision", VisionConfig.from_dict(self.vision))
        if self.vision is not None and not isinstance(self.vision, VisionConfig):
            raise ValueError(f"train vision must be a VisionConfig or none, got {type(self.vision).__name__}")
        if not isinstance(self.data, DataRecipe):
            raise ValueError(f"train data must be a DataRecipe, got {type(self.data).__name__}")
        for name in ("epochs", "batch_size", "checkpoint_every"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"train {name} must be a positive integer, got {value!r}")
        if self.warmup_steps < 0:
            raise ValueError(f"train warmup_steps must be >= 0, got {self.warmup_steps}")
        if self.lr_schedule not in ("cosine", "constant"):
            raise ValueError(
                f"train lr_schedule must be 'cosine' or 'constant', got {self.lr_schedule!r}"
            )
        if not self.lr > 0:
            raise ValueError(f"train lr must be positive, got {self.lr}")
        if len(self.betas) != 2 or not all(0 <= b < 1 for b in self.betas):
            raise ValueError(f"train betas must be two numbers in [0, 1), got {self.betas}")
        if self.mixed_precision not in ("no", "fp16", "bf16"):
            raise ValueError(
                f"train mixed_precision must be 'no', 'fp16' or 'bf16', got {self.mixed_precision!r}"
            )

    def network(self, action_dim: int, cond_dim: int, horizon: int | None = None) -> NetworkConfig:
        return NetworkConfig(
            action_dim=action_dim,
            cond_dim=cond_dim,
            denoiser=self.denoiser,
            horizon=self.data.action_horizon if horizon is None else horizon,
            width=self.width,
            blocks=self.blocks,
            down_dims=self.down_dims,
            step_embed_dim=self.step_embed_dim,
            kernel_size=self.kernel_size,
            n_groups=self.n_groups,
        )

    def replace(self, **changes) -> TrainConfig:
        """A copy with ``changes``; ``data=`` takes a DataRecipe or a dict of its fields to change."""
        if isinstance(changes.get("data"), dict):
            changes["data"] = self.data.replace(**changes["data"])
        unknown = sorted(set(changes) - {f.name for f in fields(self)})
        if unknown:
            raise ValueError(f"train config has no fields {unknown}")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["down_dims"] = list(self.down_dims)
        d["betas"] = list(self.betas)
        # Written only where there is one, so that every other checkpoint's config reads as before.
        vision = d.pop("vision")
        if vision is not None:
            d["vision"] = self.vision.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict) -> TrainConfig:
        return _from_dict(cls, d, "train")


def _from_dict(cls, d, what):
    if not isinstance(d, dict):
        raise ValueError(f"{what} config must be a mapping, got {type(d).__name__}")
    unknown = set(d) - {f.name for f in fields(cls)}
    if unknown:
        raise ValueError(f"{what} config has unknown fields {sorted(unknown)}")
    return cls(**d)


PRESETS: dict[str, TrainConfig] = {
    "paper": TrainConfig(preset="paper"),
    # A 10x higher lr than the paper's, and batch 64: 120 epochs are ~18,000 steps over the
    # ~9,900 windows of 10 T1 demos with 5 noisy copies, 4x the steps of batch 256 for about
    # 1.3x its time on this CPU. T6 went from 7/20 ind, 8/20 ood at batch 256 to 20/20 and
    # 20/20 (seeds 300000+, docs/policy.md, "Batch 64").
    "cpu": TrainConfig(
        preset="cpu",
        down_dims=(64, 128),
        step_embed_dim=64,
        kernel_size=5,
        n_groups=8,
        scheduler=SchedulerConfig(num_inference_steps=8),
        epochs=120,
        batch_size=64,
        lr=1e-3,
        warmup_steps=50,
        checkpoint_every=10,
    ),
    # The default since issue 55: the ``cpu`` U-Net at half its widths (a quarter of its
    # arithmetic a step) predicting the clean chunk, 90 epochs (a fifth of ``cpu``'s training
    # arithmetic) and 4 DDIM steps. T1 from 10 demonstrations: 37/40 on seeds 300000+, where
    # the same net predicting the noise needs ``cpu``'s widths (docs/policy.md, "A fifth of
    # the arithmetic").
    "fast": TrainConfig(
        preset="fast",
        down_dims=(32, 64),
        step_embed_dim=64,
        kernel_size=5,
        n_groups=8,
        scheduler=SchedulerConfig(num_inference_steps=4, prediction_type="sample"),
        epochs=90,
        batch_size=64,
        lr=1e-3,
        warmup_steps=50,
        fused_adamw=True,
        checkpoint_every=10,
    ),
    # A residual MLP over the whole chunk: a sixth of ``cpu``'s arithmetic and an act 5x
    # quicker than ``fast``'s U-Net, but T1 66/80 over two trainings against ``fast``'s
    # 37/40. It predicts the clean chunk: predicting the noise it fitted four windows no
    # better than their mean and T1 failed (1/10, 0/10).
    "mlp": TrainConfig(
        preset="mlp",
        denoiser="mlp",
        width=384,
        blocks=3,
        step_embed_dim=64,
        scheduler=SchedulerConfig(num_inference_steps=8, prediction_type="sample"),
        epochs=120,
        batch_size=64,
        lr=1e-3,
        warmup_steps=50,
        fused_adamw=True,
        checkpoint_every=10,
    ),
    # The image-based baseline (Chi et al.'s image Diffusion Policy, UMI's end-effector
    # actions): ``fast``'s denoiser conditioned on a small CNN per camera at 48x64 pixels.
    # An image policy's step costs about 6x an oriented one's here, so it trains 30 epochs
    # (a third of ``fast``'s steps on the same demonstrations; docs/policy.md, "The
    # image-based baseline", says what more steps did).
    "image": TrainConfig(
        preset="image",
        down_dims=(32, 64),
        step_embed_dim=64,
        kernel_size=5,
        n_groups=8,
        scheduler=SchedulerConfig(num_inference_steps=4, prediction_type="sample"),
        epochs=30,
        batch_size=64,
        lr=1e-3,
        warmup_steps=50,
        fused_adamw=True,
        checkpoint_every=5,
        vision=VisionConfig(),
    ),
    # The same with Chi et al.'s ResNet-18 encoders at 96x128, for a GPU.
    "image_resnet": TrainConfig(
        preset="image_resnet",
        down_dims=(256, 512, 1024),
        step_embed_dim=128,
        scheduler=SchedulerConfig(num_inference_steps=8),
        epochs=300,
        batch_size=64,
        lr=1e-4,
        checkpoint_every=10,
        vision=VisionConfig(image_size=(96, 128), backbone="resnet18", features=64, shift=6),
    ),
}
DEFAULT_PRESET = "fast"
IMAGE_PRESET = "image"  # the preset an image policy trains with unless told otherwise
PRESET_HELP = ("fast (a small U-Net, minutes on a CPU), mlp (an MLP denoiser, the quickest act), "
               "cpu (the U-Net fast replaced), paper (the paper's 8.09M-parameter U-Net, 4500 epochs), "
               "image (the image-based baseline: a small CNN per camera) or image_resnet (its ResNet-18 "
               "encoders, for a GPU)")


def get_preset(name: str, **overrides) -> TrainConfig:
    """A preset by name, with optional field overrides (``epochs=...``)."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; choose one of {sorted(PRESETS)}")
    return PRESETS[name].replace(**overrides) if overrides else PRESETS[name]
