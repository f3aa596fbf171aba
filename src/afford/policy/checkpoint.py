"""Checkpoint files: a directory with ``config.json`` + ``weights.safetensors``.

``weights.safetensors`` holds the EMA weights (``ema.*``, used for evaluation)
and the raw weights (``model.*``). A checkpoint written during training also has
``train_state.safetensors`` + ``train_state.json`` (optimiser, LR schedule, EMA
counters, RNG, step) so that ``--resume`` continues exactly.

``config.json`` records the SHA-256 of each safetensors file (``"sha256"``); a file whose
content no longer matches -- flipped bytes, a partial copy -- is refused on load.

A run directory keeps its latest checkpoint in ``<run>/checkpoint``. It is
replaced atomically (write ``checkpoint.tmp``, move the old one to
``checkpoint.old``, rename), so a run killed at any moment leaves a readable
checkpoint at most one interval old.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path

from afford.errors import InputError

FORMAT = "afford.policy.checkpoint"
VERSION = 1
CONFIG_FILE = "config.json"
WEIGHTS_FILE = "weights.safetensors"
STATE_FILE = "train_state.safetensors"
STATE_JSON = "train_state.json"
LATEST = "checkpoint"


class CheckpointError(InputError):
    """A checkpoint is missing, corrupt, or does not match what the caller needs."""


def resolve_checkpoint(path) -> Path:
    """The checkpoint directory for ``path`` (a checkpoint or a run directory)."""
    path = Path(path)
    if not path.exists():
        raise CheckpointError(f"checkpoint path {str(path)!r} does not exist")
    if path.is_file():
        # Accept the config or weights file itself.
        path = path.parent
    for candidate in (path, path / LATEST, path / (LATEST + ".old")):
        if (candidate / CONFIG_FILE).is_file():
            return candidate
    raise CheckpointError(
        f"no checkpoint in {str(path)!r}: expected {CONFIG_FILE} there or in {LATEST}/"
    )


def read_config(ckpt_dir: Path) -> dict:
    file = Path(ckpt_dir) / CONFIG_FILE
    try:
        config = json.loads(file.read_text())
    except FileNotFoundError as exc:
        raise CheckpointError(f"checkpoint config {str(file)!r} is missing") from exc
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"checkpoint config {str(file)!r} is not valid JSON: {exc}") from exc
    if not isinstance(config, dict) or config.get("format") != FORMAT:
        raise CheckpointError(
            f"{str(file)!r} is not an afford policy checkpoint config "
            f"(format={config.get('format') if isinstance(config, dict) else None!r})"
        )
    if config.get("version") != VERSION:
        raise CheckpointError(
            f"checkpoint {str(file)!r} has version {config.get('version')!r}; this code reads {VERSION}"
        )
    return config


def file_sha256(file) -> str:
    digest = hashlib.sha256()
    with open(file, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def read_tensors(file: Path) -> dict:
    """The tensors of a checkpoint's safetensors file, after checking its recorded SHA-256
    (checkpoints written before hashes were recorded load without the check)."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    file = Path(file)
    if not file.is_file():
        raise CheckpointError(f"checkpoint file {str(file)!r} is missing")
    expected = (read_config(file.parent).get("sha256") or {}).get(file.name)
    if expected is not None and file_sha256(file) != expected:
        raise CheckpointError(f"checkpoint file {str(file)!r} is corrupt: its SHA-256 does not match "
                              f"the one recorded in {CONFIG_FILE}")
    try:
        return load_file(str(file))
    except (SafetensorError, OSError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"checkpoint file {str(file)!r} is corrupt: {exc}") from exc


def split_prefix(tensors: dict, prefix: str) -> dict:
    n = len(prefix) + 1
    return {k[n:]: v for k, v in tensors.items() if k.startswith(prefix + ".")}


def load_state_checked(module, state: dict, what: str, file) -> None:
    """``module.load_state_dict`` with an error that says what does not match."""
    import torch

    expected = module.state_dict()
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    wrong = [
        f"{k}: checkpoint {tuple(state[k].shape)} vs network {tuple(v.shape)}"
        for k, v in expected.items()
        if k in state and tuple(state[k].shape) != tuple(v.shape)
    ]
    if missing or unexpected or wrong:
        parts = []
        if missing:
            parts.append(f"missing {missing[:3]}{'...' if len(missing) > 3 else ''}")
        if unexpected:
            parts.append(f"unexpected {unexpected[:3]}{'...' if len(unexpected) > 3 else ''}")
        if wrong:
            parts.append(f"shape mismatch {wrong[:3]}{'...' if len(wrong) > 3 else ''}")
        raise CheckpointError(
            f"{what} weights in {str(file)!r} do not match the network in its config: "
            + "; ".join(parts)
        )
    for k, v in state.items():
        if v.is_floating_point() and not torch.isfinite(v).all():
            raise CheckpointError(f"{what} weight {k!r} in {str(file)!r} contains NaN or inf")
    module.load_state_dict(state)


def write_checkpoint(ckpt_dir, config: dict, weights: dict, state_tensors=None, state_json=None):
    """Write a checkpoint directory atomically (replacing an existing one)."""
    from safetensors.torch import save_file

    ckpt_dir = Path(ckpt_dir)
    tmp = ckpt_dir.with_name(ckpt_dir.name + ".tmp")
    old = ckpt_dir.with_name(ckpt_dir.name + ".old")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    save_file({k: v.detach().contiguous().cpu() for k, v in weights.items()}, str(tmp / WEIGHTS_FILE),
              metadata={"format": FORMAT})
    hashes = {WEIGHTS_FILE: file_sha256(tmp / WEIGHTS_FILE)}
    if state_tensors is not None:
        save_file({k: v.detach().contiguous().cpu() for k, v in state_tensors.items()},
                  str(tmp / STATE_FILE), metadata={"format": FORMAT})
        hashes[STATE_FILE] = file_sha256(tmp / STATE_FILE)
        _write_json(tmp / STATE_JSON, state_json or {})
    config = {"format": FORMAT, "version": VERSION, **config, "sha256": hashes}
    _write_json(tmp / CONFIG_FILE, config)  # last: its presence marks a complete checkpoint
    if ckpt_dir.exists():
        if old.exists():
            shutil.rmtree(old)
        os.replace(ckpt_dir, old)
    os.replace(tmp, ckpt_dir)
    if old.exists():
        shutil.rmtree(old)


def _write_json(file: Path, data: dict) -> None:
    with open(file, "w") as fh:
        json.dump(data, fh, indent=2, sort_keys=True)
        fh.flush()
        os.fsync(fh.fileno())
