"""Demonstration data: episodes on disk, conversion to representations, progress
labels, normalisation and window sampling. Imports ``afford.frames``; never MuJoCo
or the network.

Names are imported on first use, so that the light parts (``afford.data.recipe``,
read while building the command line) do not pull in pyarrow and scipy.
"""

from afford._lazy import lazy_exports

_HOME = {
    "DataRecipe": "recipe",
    "Dataset": "storage",
    "DatasetWriter": "storage",
    "Episode": "episode",
    "EpisodeBuilder": "episode",
    "Normalizer": "normalize",
    "TrainingWindows": "windows",
    "load_training_windows": "windows",
    "make_synthetic_episode": "synthetic",
    "window_indices": "windows",
    "write_episodes": "storage",
}

__all__ = sorted(_HOME)
__getattr__, __dir__ = lazy_exports(__name__, _HOME)
