"""State-based Diffusion Policy (Chi et al. 2023) on action chunks.

``train_policy`` fits a noise-prediction U-Net to (observation window, action
chunk) pairs and writes safetensors checkpoints; ``Policy.load(path).act(obs)``
samples the executed action steps. Inference needs no training code.
"""

from afford.policy.checkpoint import CheckpointError
from afford.policy.config import PRESETS, SchedulerConfig, TrainConfig, get_preset
from afford.policy.inference import Policy
from afford.policy.network import ConditionalUnet1D, NetworkConfig, count_parameters

__all__ = [
    "PRESETS",
    "CheckpointError",
    "ConditionalUnet1D",
    "NetworkConfig",
    "Policy",
    "SchedulerConfig",
    "TrainConfig",
    "count_parameters",
    "get_preset",
    "train_on_windows",
    "train_policy",
]


def train_policy(*args, **kwargs):
    """See :func:`afford.policy.train.train_policy` (imported lazily: it pulls in accelerate)."""
    from afford.policy.train import train_policy as _train

    return _train(*args, **kwargs)


def train_on_windows(*args, **kwargs):
    """See :func:`afford.policy.train.train_on_windows` (imported lazily, as ``train_policy``)."""
    from afford.policy.train import train_on_windows as _train

    return _train(*args, **kwargs)
