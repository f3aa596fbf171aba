"""The continuous 6D rotation representation (Zhou et al., CVPR 2019).

``rot6d_from_matrix`` keeps the first two columns of R (first column, then
second); ``matrix_from_rot6d`` rebuilds R by Gram-Schmidt. Both accept numpy
arrays or torch tensors with any leading batch shape; the torch path is
differentiable, so a loss can be taken on decoded rotations.
"""

from __future__ import annotations

import sys

import numpy as np

_EPS = 1e-12


def _torch_of(x):
    """torch, if ``x`` is a torch tensor, else None. The geometry core never imports
    torch itself (it costs seconds at start-up): a tensor can only exist once some
    caller has imported it."""
    torch = sys.modules.get("torch")
    return torch if torch is not None and isinstance(x, torch.Tensor) else None


def rot6d_from_matrix(R):
    """(..., 3, 3) -> (..., 6): first column of R followed by its second column."""
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"R must have shape (..., 3, 3), got {tuple(R.shape)}")
    torch = _torch_of(R)
    if torch is not None:
        return torch.cat([R[..., :, 0], R[..., :, 1]], dim=-1)
    R = np.asarray(R)
    return np.concatenate([R[..., :, 0], R[..., :, 1]], axis=-1)


def matrix_from_rot6d(v):
    """(..., 6) -> (..., 3, 3) by Gram-Schmidt on the two stored columns.

    Raises ``ValueError`` for non-finite input or (numpy) degenerate columns,
    where no rotation is defined.
    """
    if v.shape[-1] != 6:
        raise ValueError(f"6D rotation must have shape (..., 6), got {tuple(v.shape)}")
    torch = _torch_of(v)
    if torch is not None:
        a1, a2 = v[..., 0:3], v[..., 3:6]
        b1 = a1 / a1.norm(dim=-1, keepdim=True).clamp_min(_EPS)
        a2p = a2 - (b1 * a2).sum(-1, keepdim=True) * b1
        b2 = a2p / a2p.norm(dim=-1, keepdim=True).clamp_min(_EPS)
        b3 = torch.cross(b1, b2, dim=-1)
        return torch.stack([b1, b2, b3], dim=-1)
    v = np.asarray(v, dtype=np.float64)
    if not np.all(np.isfinite(v)):
        raise ValueError("6D rotation contains NaN or inf")
    a1, a2 = v[..., 0:3], v[..., 3:6]
    n1 = np.linalg.norm(a1, axis=-1, keepdims=True)
    b1 = a1 / np.maximum(n1, _EPS)
    a2p = a2 - np.sum(b1 * a2, axis=-1, keepdims=True) * b1
    n2 = np.linalg.norm(a2p, axis=-1, keepdims=True)
    if np.any(n1 < 1e-9) or np.any(n2 < 1e-9):
        raise ValueError("6D rotation is degenerate (zero or parallel columns)")
    b2 = a2p / n2
    b3 = np.cross(b1, b2)
    return np.stack([b1, b2, b3], axis=-1)
