"""Demonstration data: episodes on disk, conversion to representations, progress
labels, normalisation and window sampling."""

from afford.data.normalize import Normalizer

__all__ = ["Normalizer"]
