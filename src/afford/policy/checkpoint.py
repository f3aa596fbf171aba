"""Checkpoint files: a directory with ``config.json`` + ``weights.safetensors``.

``weights.safetensors`` holds the EMA weights (``ema.*``, used for evaluation)
and the raw weights (``model.*``). A checkpoint written during training also has
``train_state.safetensors`` + ``train_state.json`` (optimiser, LR schedule, EMA
counters, RNG, step) so that ``--resume`` continues exactly.

``config.json`` records the SHA-256 of each safetensors file (``"sha256"``); a file whose
content no longer matches -- flipped bytes, a partial copy -- is refused on load, and so is
a checkpoint that records no hash. The weights file's metadata records the SHA-256 of the
config itself (``"config_sha256"``, over the config without its ``"sha256"``), so an
edited or corrupted ``config.json`` is refused too.

A run directory keeps its latest checkpoint in ``<run>/checkpoint``. It is
replaced atomically (write ``checkpoint.tmp``, move the old one to
``checkpoint.old``, rename), so a run killed at any moment leaves a readable
checkpoint at most one interval old.
"""

from __future__ import annotations

import errno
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
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise CheckpointError(f"checkpoint config {str(file)!r} is not valid JSON: {exc or 'nested too deep'}") from None
    if not isinstance(config, dict) or config.get("format") != FORMAT:
        raise CheckpointError(
            f"{str(file)!r} is not an afford policy checkpoint config "
            f"(format={config.get('format') if isinstance(config, dict) else None!r})"
        )
    if config.get("version") != VERSION:
        raise CheckpointError(
            f"checkpoint {str(file)!r} has version {config.get('version')!r}; this code reads {VERSION}"
        )
    hashes = config.get("sha256")
    if hashes is not None and not (isinstance(hashes, dict) and all(
            isinstance(v, str) and len(v) == 64 and all(c in "0123456789abcdef" for c in v)
            for v in hashes.values())):
        raise CheckpointError(f"checkpoint config {str(file)!r}: \"sha256\" must map file names to "
                              f"64-digit hex SHA-256 digests, got {_short(hashes)}")
    return config


def _short(value, n: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= n else text[:n] + "..."


def config_sha256(config: dict) -> str:
    """SHA-256 of a checkpoint config as written, without its ``"sha256"`` field."""
    body = {k: v for k, v in config.items() if k != "sha256"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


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
    config = read_config(file.parent)
    expected = (config.get("sha256") or {}).get(file.name)
    if expected is None:
        raise CheckpointError(f"checkpoint {str(file.parent)!r}: {CONFIG_FILE} records no SHA-256 for "
                              f"{file.name} (written before afford recorded hashes, or edited): retrain it")
    if file_sha256(file) != expected:
        raise CheckpointError(f"checkpoint file {str(file)!r} is corrupt: its SHA-256 does not match "
                              f"the one recorded in {CONFIG_FILE}")
    try:
        from safetensors import safe_open

        with safe_open(str(file), framework="pt") as fh:
            sealed = (fh.metadata() or {}).get("config_sha256")
        tensors = load_file(str(file))
    except (SafetensorError, OSError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"checkpoint file {str(file)!r} is corrupt: {exc}") from exc
    # Checkpoints written before the config was sealed have no config_sha256: their config
    # is checked field by field only (afford.policy.inference.validate_config).
    if sealed is not None and sealed != config_sha256(config):
        raise CheckpointError(f"checkpoint {str(file.parent)!r}: {CONFIG_FILE} was changed after the "
                              f"checkpoint was written (its SHA-256 does not match the one sealed in {file.name})")
    return tensors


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
    config = json.loads(json.dumps({"format": FORMAT, "version": VERSION, **config}))  # as it will read back
    config.pop("sha256", None)
    sealed = {"format": FORMAT, "config_sha256": config_sha256(config)}
    _save(save_file, weights, tmp / WEIGHTS_FILE, sealed)
    hashes = {WEIGHTS_FILE: file_sha256(tmp / WEIGHTS_FILE)}
    if state_tensors is not None:
        _save(save_file, state_tensors, tmp / STATE_FILE, sealed)
        hashes[STATE_FILE] = file_sha256(tmp / STATE_FILE)
        _write_json(tmp / STATE_JSON, state_json or {})
    config = {**config, "sha256": hashes}
    _write_json(tmp / CONFIG_FILE, config)  # last: its presence marks a complete checkpoint
    if ckpt_dir.exists():
        if old.exists():
            shutil.rmtree(old)
        os.replace(ckpt_dir, old)
    os.replace(tmp, ckpt_dir)
    if old.exists():
        shutil.rmtree(old)


def _save(save_file, tensors: dict, file: Path, metadata: dict) -> None:
    """safetensors' ``save_file``; a full disk is an ``OSError`` (ENOSPC) naming the file, as
    from any other writer (safetensors reports it as its own error type)."""
    try:
        save_file({k: v.detach().contiguous().cpu() for k, v in tensors.items()}, str(file), metadata=metadata)
    except Exception as exc:
        if "No space left on device" in str(exc) or "os error 28" in str(exc):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(file)) from exc
        raise


def _write_json(file: Path, data: dict) -> None:
    with open(file, "w") as fh:
        json.dump(data, fh, indent=2, sort_keys=True)
        fh.flush()
        os.fsync(fh.fileno())
