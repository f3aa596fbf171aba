"""Demonstration data: episodes on disk, conversion to representations, progress
labels, normalisation and window sampling. Imports ``afford.frames``; never MuJoCo
or the network."""

from afford.data.episode import Episode, EpisodeBuilder
from afford.data.normalize import Normalizer
from afford.data.storage import Dataset, DatasetWriter, write_episodes
from afford.data.synthetic import make_synthetic_episode
from afford.data.windows import TrainingWindows, load_training_windows, window_indices

__all__ = [
    "Dataset",
    "DatasetWriter",
    "Episode",
    "EpisodeBuilder",
    "Normalizer",
    "TrainingWindows",
    "load_training_windows",
    "make_synthetic_episode",
    "window_indices",
    "write_episodes",
]
