"""Per-dimension affine normalisation to [-1, 1] that knows what each dimension holds.

Every dimension is mapped by ``y = (x - low) / (high - low) * 2 - 1``; its *kind*
decides ``low`` and ``high``:

* ``"position"`` (metres): the demonstrated range widened by ``margin`` of its span
  on each side (at least ``MIN_POSITION_MARGIN``), so a start state or a target a
  little outside the demonstrations is still inside the range that sampling's
  ``clip_sample`` keeps, instead of being projected onto its edge;
* ``"rot6d"`` (6D rotation entries, in [-1, 1] by construction): left as they are
  (``low=-1, high=1``), as the authors' code and Chi et al.'s absolute-action
  normaliser do. Min-max scaling them made every sampled rotation lie inside the
  per-entry range of the training actions, forcing a first turn of about 13 degrees
  out of distribution (issue 15);
* ``"unit"`` (gripper, progress, defined on [0, 1]): the fixed interval [0, 1],
  whatever the demonstrations used.

With no kinds given, :meth:`Normalizer.fit` is plain min-max on every dimension
(constant dimensions map to 0). Statistics travel inside a checkpoint's JSON config
(:meth:`to_dict`), kinds and margin included, so a loader can refuse a normaliser
that does not match the representation it serves (:meth:`check_layout`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_MIN_RANGE = 1e-6
KINDS = ("position", "rot6d", "unit", "range")  # "range": plain min-max, no margin
DEFAULT_POSITION_MARGIN = 0.2  # of the demonstrated span, on each side
MIN_POSITION_MARGIN = 0.01  # metres, on each side: a dimension that barely moved still gets room


@dataclass(frozen=True)
class Normalizer:
    low: np.ndarray  # per dimension: the value mapped to -1
    high: np.ndarray  # and the value mapped to +1
    kinds: tuple[str, ...] = ()  # per dimension (see the module doc); () = all "range"
    margin: float = 0.0  # the position margin ``low``/``high`` were widened by

    def __post_init__(self):
        object.__setattr__(self, "low", np.asarray(self.low, dtype=np.float64))
        object.__setattr__(self, "high", np.asarray(self.high, dtype=np.float64))
        kinds = tuple(self.kinds) or ("range",) * int(self.low.shape[0])
        object.__setattr__(self, "kinds", kinds)
        if self.low.ndim != 1 or self.low.shape != self.high.shape:
            raise ValueError(f"normaliser low/high shapes differ: {self.low.shape} vs {self.high.shape}")
        if len(kinds) != self.low.shape[0]:
            raise ValueError(f"normaliser has {len(kinds)} kinds for {self.low.shape[0]} dimensions")
        bad = sorted(set(kinds) - set(KINDS))
        if bad:
            raise ValueError(f"normaliser kinds {bad} unknown; choose from {KINDS}")
        if not (np.all(np.isfinite(self.low)) and np.all(np.isfinite(self.high))):
            raise ValueError("normaliser low/high contain NaN or inf")

    @classmethod
    def fit(cls, data, kinds=None, margin: float = DEFAULT_POSITION_MARGIN) -> Normalizer:
        """Fit over every axis but the last; ``kinds`` per last dimension (None: plain min-max)."""
        data = np.asarray(data, dtype=np.float64)
        if data.ndim < 1 or data.size == 0:
            raise ValueError(f"cannot fit a normaliser on empty data of shape {data.shape}")
        if not np.all(np.isfinite(data)):
            raise ValueError("cannot fit a normaliser on data with NaN or inf")
        flat = data.reshape(-1, data.shape[-1])
        low, high = flat.min(axis=0), flat.max(axis=0)
        if kinds is None:
            return cls(low=low, high=high)
        kinds = tuple(kinds)
        if len(kinds) != flat.shape[1]:
            raise ValueError(f"normaliser got {len(kinds)} kinds for data of last dimension {flat.shape[1]}")
        if not (np.isfinite(margin) and margin >= 0):
            raise ValueError(f"normaliser margin must be >= 0, got {margin!r}")
        kind = np.array(kinds)
        pos = kind == "position"
        pad = np.maximum(margin * (high - low), MIN_POSITION_MARGIN)
        low = np.where(pos, low - pad, low)
        high = np.where(pos, high + pad, high)
        low = np.where(kind == "rot6d", -1.0, np.where(kind == "unit", 0.0, low))
        high = np.where(kind == "rot6d", 1.0, np.where(kind == "unit", 1.0, high))
        return cls(low=low, high=high, kinds=kinds, margin=float(margin))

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

    def check_layout(self, kinds, what: str = "normaliser") -> None:
        """Raise ValueError unless this normaliser treats each dimension as ``kinds`` says."""
        kinds = tuple(kinds)
        if self.kinds != kinds:
            if len(self.kinds) != len(kinds):
                raise ValueError(f"{what} covers {len(self.kinds)} dimensions, expected {len(kinds)}")
            wrong = [f"{i}: {a!r} (expected {b!r})" for i, (a, b) in
                     enumerate(zip(self.kinds, kinds, strict=True)) if a != b]
            raise ValueError(f"{what} scales dimensions differently than expected: {', '.join(wrong[:4])}"
                             f"{' ...' if len(wrong) > 4 else ''}")

    def same_as(self, other: Normalizer, rtol: float = 1e-9) -> bool:
        return (self.kinds == other.kinds and self.margin == other.margin
                and np.allclose(self.low, other.low, rtol=rtol, atol=1e-12)
                and np.allclose(self.high, other.high, rtol=rtol, atol=1e-12))

    def to_dict(self) -> dict:
        return {"low": self.low.tolist(), "high": self.high.tolist(), "kinds": list(self.kinds),
                "margin": self.margin}

    @classmethod
    def from_dict(cls, d: dict) -> Normalizer:
        if isinstance(d, dict) and "low" in d and "kinds" not in d:
            raise ValueError(
                "normaliser statistics have no 'kinds': written by an older afford that min-max "
                "scaled every dimension, 6D rotations included; retrain the policy"
            )
        try:
            return cls(low=np.asarray(d["low"], dtype=np.float64), high=np.asarray(d["high"], dtype=np.float64),
                       kinds=tuple(d["kinds"]), margin=float(d.get("margin", 0.0)))
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"malformed normaliser statistics: {exc}") from exc
