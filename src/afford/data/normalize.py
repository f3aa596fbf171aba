"""Min-max normalisation to [-1, 1], as Diffusion Policy uses for low-dim data.

Statistics are plain lists so they travel inside a checkpoint's JSON config.
Constant dimensions (for example the gripper in a task that never closes it)
map to 0 instead of dividing by zero, and decode back to their constant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_MIN_RANGE = 1e-6


@dataclass(frozen=True)
class Normalizer:
    low: np.ndarray
    high: np.ndarray

    @classmethod
    def fit(cls, data) -> Normalizer:
        """Per-dimension min and max over every axis but the last."""
        data = np.asarray(data, dtype=np.float64)
        if data.ndim < 1 or data.size == 0:
            raise ValueError(f"cannot fit a normaliser on empty data of shape {data.shape}")
        if not np.all(np.isfinite(data)):
            raise ValueError("cannot fit a normaliser on data with NaN or inf")
        flat = data.reshape(-1, data.shape[-1])
        return cls(low=flat.min(axis=0), high=flat.max(axis=0))

    @property
    def dim(self) -> int:
        return int(self.low.shape[0])

    def _scale_offset(self):
        span = self.high - self.low
        constant = span < _MIN_RANGE
        scale = np.where(constant, 1.0, 2.0 / np.where(constant, 1.0, span))
        offset = np.where(constant, -self.low, -1.0 - self.low * scale)
        return scale, offset

    def normalize(self, x):
        x = self._check(x)
        scale, offset = self._scale_offset()
        return x * scale + offset

    def unnormalize(self, y):
        y = self._check(y)
        scale, offset = self._scale_offset()
        return (y - offset) / scale

    def _check(self, x):
        if x.shape[-1] != self.dim:
            raise ValueError(f"normaliser expects last dimension {self.dim}, got shape {tuple(x.shape)}")
        return x

    def to_dict(self) -> dict:
        return {"low": self.low.tolist(), "high": self.high.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> Normalizer:
        try:
            low = np.asarray(d["low"], dtype=np.float64)
            high = np.asarray(d["high"], dtype=np.float64)
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"malformed normaliser statistics: {exc}") from exc
        if low.shape != high.shape or low.ndim != 1:
            raise ValueError(f"normaliser low/high shapes differ: {low.shape} vs {high.shape}")
        return cls(low=low, high=high)
