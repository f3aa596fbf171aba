"""Demonstration data: episodes on disk, conversion to representations, progress
labels, normalisation and window sampling. Imports ``afford.frames``; never MuJoCo
or the network.

Names are imported on first use, so that the light parts (``afford.data.recipe``,
read while building the command line) do not pull in pyarrow and scipy.
"""

from importlib import import_module

_EXPORTS = {
    "DataRecipe": "afford.data.recipe",
    "Dataset": "afford.data.storage",
    "DatasetWriter": "afford.data.storage",
    "Episode": "afford.data.episode",
    "EpisodeBuilder": "afford.data.episode",
    "Normalizer": "afford.data.normalize",
    "TrainingWindows": "afford.data.windows",
    "load_training_windows": "afford.data.windows",
    "make_synthetic_episode": "afford.data.synthetic",
    "window_indices": "afford.data.windows",
    "write_episodes": "afford.data.storage",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        value = getattr(import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'afford.data' has no attribute {name!r}")


def __dir__():
    return __all__
