"""State-based Diffusion Policy (Chi et al. 2023) on action chunks.

``train_policy`` fits a denoiser (a 1D temporal U-Net as the paper's, or a residual MLP)
to (observation window, action chunk) pairs and writes safetensors checkpoints;
``Policy.load(path).act(obs)`` samples the executed action steps. Inference needs no
training code.

Names are imported on first use, so that the configs and presets (``afford.policy.config``,
read while building the command line) load without torch.
"""

from afford._lazy import lazy_exports

_HOME = {
    "CheckpointError": "checkpoint",
    "ConditionalResidualMLP": "network",
    "ConditionalUnet1D": "network",
    "DEFAULT_PRESET": "config",
    "NetworkConfig": "config",
    "PRESETS": "config",
    "Policy": "inference",
    "SchedulerConfig": "config",
    "TrainConfig": "config",
    "count_parameters": "network",
    "get_preset": "config",
    "make_network": "network",
    "train_on_windows": "train",
    "train_policy": "train",
}

__all__ = sorted(_HOME)
__getattr__, __dir__ = lazy_exports(__name__, _HOME)
