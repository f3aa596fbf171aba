"""Training loop: DDPM noise-prediction loss, AdamW + cosine warm-up, EMA.

Runs through Hugging Face Accelerate, so the same call trains on CPU, one GPU or
several (``accelerate launch``); with several processes ``batch_size`` is the
global batch, split across them. Randomness comes from two explicit generators
(shuffling, diffusion noise) that are checkpointed with the optimiser, LR
schedule and EMA, so a resumed run reproduces an uninterrupted one exactly.

The config's data recipe (``config.data``) is stored in the checkpoint with the
rest of the config; resuming with any other value of any field (a data-recipe
field, a hyper-parameter), other data or another normaliser is refused with the
field named. :func:`train_on_windows` trains on the windows of
:func:`afford.data.load_training_windows` and checks that they were cut by the
config's recipe.
"""

from __future__ import annotations

import hashlib
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from afford.data.normalize import Normalizer
from afford.frames.representations import (
    ALL_REPRESENTATIONS,
    IMAGE_REPRESENTATIONS,
    make_representation,
)
from afford.policy.checkpoint import (
    LATEST,
    STATE_FILE,
    STATE_JSON,
    WEIGHTS_FILE,
    CheckpointError,
    load_state_checked,
    read_config,
    read_tensors,
    split_prefix,
    write_checkpoint,
)
from afford.policy.config import TrainConfig, get_preset
from afford.policy.inference import build_policy_config
from afford.policy.network import count_parameters, horizon_problem
from afford.policy.schedulers import make_train_scheduler
from afford.policy.vision import make_policy_network, shift_images, vision_cond_dim


@dataclass
class TrainResult:
    checkpoint: Path
    epochs: int  # epochs completed in total
    steps: int
    seconds: float  # wall time of this call
    losses: list = field(default_factory=list)  # mean loss per epoch, whole run
    parameters: int = 0

    @property
    def final_loss(self) -> float:
        return self.losses[-1] if self.losses else float("nan")


def hash_arrays(obs: np.ndarray, actions: np.ndarray) -> str:
    h = hashlib.sha256()
    for a in (obs, actions):
        a = np.ascontiguousarray(a, dtype=np.float32)
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def _check_arrays(obs, actions, representation):
    obs = np.asarray(obs, dtype=np.float32)
    actions = np.asarray(actions, dtype=np.float32)
    if obs.ndim != 3 or obs.shape[0] < 1:
        raise ValueError(f"obs must have shape (N, obs_horizon, state_dim), got {obs.shape}")
    if actions.ndim != 3 or actions.shape[0] != obs.shape[0]:
        raise ValueError(
            f"actions must have shape (N={obs.shape[0]}, action_horizon, action_dim), "
            f"got {actions.shape}"
        )
    for name, a in (("obs", obs), ("actions", actions)):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} contains NaN or inf")
    if representation not in ALL_REPRESENTATIONS:
        raise ValueError(
            f"representation must be one of {ALL_REPRESENTATIONS}, got {representation!r}"
        )
    return obs, actions


def train_policy(
    obs,
    actions,
    config: TrainConfig | str,
    out_dir,
    representation: str,
    data_hash: str | None = None,
    task: str | None = None,
    seed: int = 0,
    resume: bool = False,
    progress: bool = True,
    tensorboard: bool = False,
    cpu: bool = False,
    stop_after_epoch: int | None = None,
    extra: dict | None = None,
    frames: dict | None = None,
    frame_index=None,
) -> TrainResult:
    """Train a policy on windows ``obs (N, 2, D)`` -> ``actions (N, 16, 11)`` (raw units).

    Writes ``out_dir/checkpoint`` every ``config.checkpoint_every`` epochs and at the
    end. ``resume=True`` continues from it (the data, config and normaliser must match);
    ``stop_after_epoch`` ends the call early, as a kill after that epoch would
    (used to test resuming). ``extra`` is copied into the checkpoint config
    (e.g. affordance and tool names from the dataset). A config with ``vision`` (the
    image-based baseline) also needs each window's camera images: ``frames`` (camera ->
    (F, H, W, 3) uint8) and ``frame_index`` (N, obs_horizon) into them.
    """
    from accelerate import Accelerator
    from diffusers.optimization import (
        get_constant_schedule_with_warmup,
        get_cosine_schedule_with_warmup,
    )
    from diffusers.training_utils import EMAModel
    from tqdm.auto import tqdm

    if isinstance(config, str):
        config = get_preset(config)
    obs, actions = _check_arrays(obs, actions, representation)
    n, obs_horizon, state_dim = obs.shape
    _, action_horizon, action_dim = actions.shape
    recipe = config.data
    if (obs_horizon, action_horizon) != (recipe.obs_horizon, recipe.action_horizon):
        raise ValueError(
            f"windows have obs_horizon {obs_horizon} and action_horizon {action_horizon}, but the "
            f"config's data recipe says {recipe.obs_horizon} and {recipe.action_horizon}"
        )
    action_execute = recipe.action_execute
    rep = make_representation(representation)
    obs_fields = rep.observation_fields(recipe.progress_input)
    if (state_dim, action_dim) != (len(obs_fields), rep.action_dim):
        seen = " and its own progress" if recipe.progress_input else ""
        raise ValueError(
            f"windows have state dim {state_dim} and action dim {action_dim}; representation "
            f"{representation!r}{seen} has {len(obs_fields)} and {rep.action_dim}"
        )
    frames, frame_index = _check_images(config, representation, frames, frame_index, obs.shape[:2])
    fitted = (Normalizer.fit(obs, obs_fields, recipe.position_margin),
              Normalizer.fit(actions, rep.action_fields, recipe.position_margin))
    data_hash = data_hash or hash_arrays(obs, actions)
    out_dir = Path(out_dir)
    ckpt_dir = out_dir / LATEST

    accelerator = Accelerator(mixed_precision=config.mixed_precision, cpu=cpu)
    device = accelerator.device
    rank, world = accelerator.process_index, accelerator.num_processes

    resume_from = None
    if ckpt_dir.exists() or ckpt_dir.with_name(LATEST + ".old").exists():
        if not resume:
            raise ValueError(
                f"out_dir {str(out_dir)!r} already holds a checkpoint; pass resume=True "
                "(--resume) to continue it or choose another output directory"
            )
        resume_from = ckpt_dir if (ckpt_dir / "config.json").exists() else ckpt_dir.with_name(
            LATEST + ".old"
        )
    elif resume and accelerator.is_main_process:
        print(f"afford train: no checkpoint in {str(out_dir)!r} yet; starting from scratch",
              file=sys.stderr)

    if resume_from is not None:
        saved = read_config(resume_from)
        _check_resume_compatible(saved, config, representation, data_hash, obs.shape, actions.shape,
                                 seed, resume_from)
        obs_norm, act_norm = _saved_normalizers(saved, fitted, resume_from)
    else:
        obs_norm, act_norm = fitted

    net_config = config.network(
        action_dim=action_dim, cond_dim=obs_horizon * state_dim + vision_cond_dim(config.vision, obs_horizon),
        horizon=action_horizon)
    problem = horizon_problem(net_config, action_horizon)
    if problem:
        raise ValueError(problem)
    torch.manual_seed(seed)  # deterministic initial weights
    model = make_policy_network(net_config, config.vision)
    if not 1 <= action_execute <= action_horizon - obs_horizon + 1:
        raise ValueError(f"action_execute {action_execute} does not fit action_horizon {action_horizon}")
    noise_scheduler = make_train_scheduler(config.scheduler)
    optimizer = torch.optim.AdamW(
        model.parameters(), lr=config.lr, betas=config.betas, weight_decay=config.weight_decay,
        **({"fused": True} if config.fused_adamw else {}),
    )
    steps_per_epoch = _steps_per_epoch(n, config.batch_size, world)
    total_steps = config.epochs * steps_per_epoch
    if config.lr_schedule == "cosine":
        lr_schedule = get_cosine_schedule_with_warmup(
            optimizer, num_warmup_steps=config.warmup_steps, num_training_steps=total_steps
        )
    else:
        lr_schedule = get_constant_schedule_with_warmup(optimizer, config.warmup_steps)
    shuffle_gen = torch.Generator().manual_seed(seed)
    noise_gen = torch.Generator(device=device).manual_seed(seed * 1000 + 1 + rank)
    start_epoch, step, losses = 0, 0, []

    model.to(device)
    ema = EMAModel(
        model.parameters(),
        decay=config.ema_max_decay,
        use_ema_warmup=True,
        inv_gamma=1.0,
        power=config.ema_power,
        foreach=True,
    )
    if resume_from is not None:
        start_epoch, step, losses = _restore(
            resume_from, model, optimizer, lr_schedule, ema, shuffle_gen, noise_gen, device
        )
        if saved.get("complete"):
            if accelerator.is_main_process:
                print(f"afford train: {str(out_dir)!r} is already complete "
                      f"({start_epoch} epochs)", file=sys.stderr)
            return TrainResult(resume_from, start_epoch, step, 0.0, losses, count_parameters(model))

    model, optimizer = accelerator.prepare(model, optimizer)
    raw_model = accelerator.unwrap_model(model)
    raw_optimizer = optimizer.optimizer if hasattr(optimizer, "optimizer") else optimizer
    obs_t = torch.from_numpy(obs_norm.normalize(obs).reshape(n, -1).astype(np.float32)).to(device)
    act_t = torch.from_numpy(act_norm.normalize(actions).astype(np.float32)).to(device)
    if frames:
        frame_t = [torch.from_numpy(frames[cam]).to(device) for cam in config.vision.cameras]
        index_t = torch.from_numpy(frame_index).to(device)

    def batch_images(idx):
        """The batch's images (B, obs_horizon, cameras, H, W, 3), shifted; None without vision."""
        if not frames:
            return None
        fi = index_t[idx]
        return shift_images(torch.stack([f[fi] for f in frame_t], dim=2), config.vision.shift, noise_gen)

    policy_config = build_policy_config(
        representation, net_config, config.scheduler, obs_norm, act_norm,
        obs_horizon, action_horizon, action_execute,
        task=task, data_hash=data_hash, num_windows=n, preset=config.preset,
        train=config.to_dict(), seed=seed, parameters=count_parameters(raw_model),
        progress_input=recipe.progress_input, **(extra or {}),
        **({"vision": config.vision.to_dict()} if config.vision else {}),
    )

    def save(epoch_done: int):
        if not accelerator.is_main_process:
            return
        weights = {f"ema.{k}": v for k, v in zip(_param_names(raw_model), ema.shadow_params, strict=True)}
        weights.update({f"model.{k}": v for k, v in raw_model.state_dict().items()})
        state_tensors, state_json = _train_state(raw_optimizer, lr_schedule, ema, shuffle_gen,
                                                 noise_gen)
        state_json.update(epoch=epoch_done, step=step, losses=losses)
        # Training wall time up to this checkpoint, over every call of a resumed run
        # (``afford bench recipe`` plots success against it).
        seconds = prior_seconds + time.perf_counter() - t_start
        cfg = dict(policy_config, epoch=epoch_done, step=step,
                   complete=epoch_done >= config.epochs,
                   final_loss=losses[-1] if losses else None, train_seconds=round(seconds, 2))
        write_checkpoint(ckpt_dir, cfg, weights, state_tensors, state_json)

    writer = _tensorboard_writer(out_dir) if tensorboard and accelerator.is_main_process else None
    bar = tqdm(total=config.epochs, initial=start_epoch, desc="train", unit="epoch",
               disable=not (progress and accelerator.is_main_process), dynamic_ncols=True)
    t_start = time.perf_counter()
    prior_seconds = float(saved.get("train_seconds") or 0.0) if resume_from is not None else 0.0
    model.train()
    for epoch in range(start_epoch, config.epochs):
        t_epoch = time.perf_counter()
        perm = torch.randperm(n, generator=shuffle_gen).to(device)
        loss_sum = torch.zeros((), device=device)
        seen = 0
        for batch_idx in _batches(perm, config.batch_size, world):
            idx = batch_idx[rank::world]
            a0 = act_t[idx]
            with accelerator.autocast():
                loss = diffusion_loss(model, noise_scheduler, a0, obs_t[idx], noise_gen,
                                      config.scheduler.prediction_type, images=batch_images(idx))
            accelerator.backward(loss)
            optimizer.step()
            lr_schedule.step()
            optimizer.zero_grad(set_to_none=True)
            ema.step(raw_model.parameters())
            loss_sum += loss.detach() * a0.shape[0]
            seen += a0.shape[0]
            step += 1
        epoch_loss = accelerator.reduce(loss_sum, reduction="sum").item() / (seen * world)
        losses.append(epoch_loss)
        rate = seen * world / max(time.perf_counter() - t_epoch, 1e-9)
        bar.update(1)
        bar.set_postfix(loss=f"{epoch_loss:.4f}", samples_s=f"{rate:.0f}",
                        lr=f"{lr_schedule.get_last_lr()[0]:.1e}")
        if writer is not None:
            writer.add_scalar("train/loss", epoch_loss, step)
            writer.add_scalar("train/lr", lr_schedule.get_last_lr()[0], step)
            writer.add_scalar("train/samples_per_s", rate, step)
        done = epoch + 1
        if done % config.checkpoint_every == 0 or done == config.epochs:
            save(done)
        if stop_after_epoch is not None and done >= stop_after_epoch:
            break
    bar.close()
    if writer is not None:
        writer.close()
    accelerator.wait_for_everyone()
    return TrainResult(ckpt_dir, len(losses), step, time.perf_counter() - t_start, losses,
                       count_parameters(raw_model))


def diffusion_loss(model, noise_scheduler, a0, cond, generator, prediction_type="epsilon", images=None):
    """DDPM loss of one batch: noise the clean chunks ``a0`` at random diffusion steps and
    regress the noise, the clean chunk (``"sample"``) or the velocity between them
    (``"v_prediction"``, Salimans and Ho's v, which weights every noise level alike).
    ``images``, for an image-conditioned network, enter its condition with ``cond``."""
    noise = torch.randn(a0.shape, generator=generator, device=a0.device)
    t = torch.randint(0, noise_scheduler.config.num_train_timesteps, (a0.shape[0],),
                      generator=generator, device=a0.device)
    noisy = noise_scheduler.add_noise(a0, noise, t)
    pred = model(noisy, t, cond) if images is None else model(noisy, t, cond, images)
    if prediction_type == "epsilon":
        target = noise
    elif prediction_type == "sample":
        target = a0
    else:
        target = noise_scheduler.get_velocity(a0, noise, t)
    return torch.nn.functional.mse_loss(pred.float(), target)


def _check_images(config, representation, frames, frame_index, windows_shape):
    """The frames and frame index a config with ``vision`` trains on, checked (``(None, None)``
    for every other config)."""
    vision = config.vision
    if representation in IMAGE_REPRESENTATIONS and vision is None:
        raise ValueError(f"representation {representation!r} sees camera images: train it with a preset that "
                         "has an image encoder (--preset image)")
    if vision is None:
        if frames:
            raise ValueError(f"the windows carry camera images but preset {config.preset!r} has no image encoder")
        return None, None
    if representation not in IMAGE_REPRESENTATIONS:
        raise ValueError(f"preset {config.preset!r} has an image encoder; train it on representation "
                         f"{IMAGE_REPRESENTATIONS[0]!r}, not {representation!r}")
    if not frames or frame_index is None:
        raise ValueError(f"preset {config.preset!r} needs camera images: windows cut with "
                         f"cameras={list(vision.cameras)} from a recording made with images")
    missing = [c for c in vision.cameras if c not in frames]
    if missing:
        raise ValueError(f"preset {config.preset!r} sees cameras {list(vision.cameras)}; the windows carry "
                         f"{sorted(frames)} (no {missing})")
    frames = {c: np.ascontiguousarray(frames[c], dtype=np.uint8) for c in vision.cameras}
    for cam, f in frames.items():
        if f.ndim != 4 or tuple(f.shape[1:]) != (*vision.image_size, 3):
            raise ValueError(f"camera {cam!r} frames are {f.shape[1:]} but preset {config.preset!r} takes "
                             f"{(*vision.image_size, 3)} (height, width, RGB); record at that size")
    frame_index = np.asarray(frame_index, dtype=np.int64)
    n_frames = min(len(f) for f in frames.values())
    if frame_index.shape != tuple(windows_shape) or frame_index.min() < 0 or frame_index.max() >= n_frames:
        raise ValueError(f"frame_index must be (N, obs_horizon) = {tuple(windows_shape)} indices into the "
                         f"{n_frames} frames, got shape {frame_index.shape}")
    return frames, frame_index


def _steps_per_epoch(n, batch_size, world):
    return sum(1 for _ in _batches(torch.arange(n), batch_size, world))


def _batches(perm, batch_size, world):
    for b in perm.split(batch_size):
        # Every process needs at least one sample of a batch (DDP steps together).
        if b.shape[0] >= world:
            yield b


def _param_names(model):
    return [name for name, _ in model.named_parameters()]


def _train_state(optimizer, lr_schedule, ema, shuffle_gen, noise_gen):
    """Optimiser/scheduler/EMA/RNG state as (safetensors dict, JSON dict)."""
    tensors = {}
    scalars = {}
    sd = optimizer.state_dict()
    for pid, state in sd["state"].items():
        for key, value in state.items():
            if torch.is_tensor(value):
                tensors[f"optim.{pid}.{key}"] = value
            else:
                scalars[f"{pid}.{key}"] = value
    tensors["rng.shuffle"] = shuffle_gen.get_state()
    tensors["rng.noise"] = noise_gen.get_state()
    ema_sd = {k: v for k, v in ema.state_dict().items() if k != "shadow_params"}
    return tensors, {
        "optimizer": {"param_groups": sd["param_groups"], "scalars": scalars},
        "lr_schedule": {k: v for k, v in lr_schedule.state_dict().items() if k != "lr_lambdas"},
        "ema": ema_sd,
    }


def _restore(ckpt, model, optimizer, lr_schedule, ema, shuffle_gen, noise_gen, device):
    import json

    weights = read_tensors(ckpt / WEIGHTS_FILE)
    load_state_checked(model, split_prefix(weights, "model"), "model", ckpt / WEIGHTS_FILE)
    ema_state = split_prefix(weights, "ema")
    names = _param_names(model)
    if sorted(ema_state) != sorted(names):
        raise CheckpointError(f"EMA weights in {str(ckpt / WEIGHTS_FILE)!r} do not match the network")
    try:
        state_json = json.loads((ckpt / STATE_JSON).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"training state {str(ckpt / STATE_JSON)!r} is unreadable: {exc}") from exc
    missing = [k for k in ("ema", "lr_schedule", "optimizer", "epoch", "step", "losses") if not isinstance(state_json, dict) or k not in state_json]
    if missing:
        raise CheckpointError(f"training state {str(ckpt / STATE_JSON)!r} lacks {missing}: cannot resume")
    tensors = read_tensors(ckpt / STATE_FILE)
    ema_sd = dict(state_json["ema"])
    ema_sd["shadow_params"] = [ema_state[k].to(device) for k in names]
    ema.load_state_dict(ema_sd)
    # Scheduler before optimiser: loading the optimiser restores the current lr that
    # creating the scheduler overwrote.
    lr_state = dict(state_json["lr_schedule"])
    lr_state["lr_lambdas"] = [None] * len(optimizer.param_groups)
    lr_schedule.load_state_dict(lr_state)
    opt_state: dict = {}
    for key, value in tensors.items():
        if key.startswith("optim."):
            _, pid, name = key.split(".", 2)
            opt_state.setdefault(int(pid), {})[name] = value
    for key, value in state_json["optimizer"]["scalars"].items():
        pid, name = key.split(".", 1)
        opt_state.setdefault(int(pid), {})[name] = value
    optimizer.load_state_dict(
        {"state": opt_state, "param_groups": state_json["optimizer"]["param_groups"]}
    )
    shuffle_gen.set_state(tensors["rng.shuffle"])
    noise_gen.set_state(tensors["rng.noise"].to(noise_gen.device) if noise_gen.device.type != "cpu"
                        else tensors["rng.noise"])
    return int(state_json["epoch"]), int(state_json["step"]), list(state_json["losses"])


def train_on_windows(windows, config: TrainConfig | str, out_dir, seed: int = 0, extra: dict | None = None,
                     **kwargs) -> TrainResult:
    """:func:`train_policy` on :class:`afford.data.TrainingWindows`, which must have been cut by
    ``config.data`` (so the checkpoint's recipe is the one that made its windows)."""
    if isinstance(config, str):
        config = get_preset(config)
    differences = config.data.differences(windows.recipe)
    if differences:
        raise ValueError("the windows were cut by another data recipe than the config's: "
                         + "; ".join(f"data.{d}" for d in differences))
    info = {"affordance": windows.affordance, "tool": windows.tool, "fps": windows.fps, **(extra or {})}
    if windows.tool_grasp is not None:  # the runner's tool retargeting needs the demonstrations' grasp
        info["tool_grasp"] = np.asarray(windows.tool_grasp, dtype=np.float64).round(9).tolist()
    if windows.affordance_bearing is not None:  # where the runner shows a round affordance
        info["affordance_bearing"] = round(float(windows.affordance_bearing), 9)
    if windows.quickest_reversal:  # how soon the runner lets the gripper undo a change
        info["quickest_reversal"] = {way: round(float(s), 6) for way, s in sorted(windows.quickest_reversal.items())}
    return train_policy(windows.obs, windows.actions, config, out_dir, representation=windows.representation,
                        data_hash=windows.data_hash, task=windows.task, seed=seed, extra=info,
                        frames=windows.frames, frame_index=windows.frame_index, **kwargs)


def _saved_normalizers(saved, fitted, where):
    """The checkpoint's normalisers, refused unless they are the ones this data and recipe give."""
    try:
        stored = (Normalizer.from_dict(saved["normalizer"]["obs"]),
                  Normalizer.from_dict(saved["normalizer"]["actions"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"cannot resume from {str(where)!r}: its normaliser is unusable: {exc}") from exc
    for what, old, new in zip(("obs", "actions"), stored, fitted, strict=True):
        if not old.same_as(new):
            raise CheckpointError(
                f"cannot resume from {str(where)!r}: its {what} normaliser (kinds, margin or range) "
                "differs from the one this data and recipe give"
            )
    return stored


def _flat(d: dict, prefix: str) -> dict:
    out = {}
    for key, value in d.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _check_resume_compatible(saved, config, representation, data_hash, obs_shape, act_shape, seed,
                             where):
    problems = []
    if saved.get("representation") != representation:
        problems.append(f"representation {saved.get('representation')!r} != {representation!r}")
    if saved.get("data_hash") != data_hash:
        problems.append(f"data_hash {saved.get('data_hash')!r} != {data_hash!r}")
    if saved.get("seed") != seed:
        problems.append(f"seed {saved.get('seed')!r} != {seed!r}")
    if (saved.get("state_dim"), saved.get("action_dim")) != (obs_shape[2], act_shape[2]):
        problems.append(
            f"dims (state {saved.get('state_dim')}, action {saved.get('action_dim')}) != "
            f"({obs_shape[2]}, {act_shape[2]})"
        )
    # Field by field, nested ones too, so that the message names e.g. train.data.noise_copies.
    saved_train = _flat(saved.get("train", {}), "train.")
    for key, value in _flat(config.to_dict(), "train.").items():
        if saved_train.get(key, "(absent)") != value:
            problems.append(f"{key} {saved_train.get(key, '(absent)')!r} != {value!r}")
    if problems:
        raise ValueError(
            f"cannot resume from {str(where)!r}: it was trained with different settings: "
            + "; ".join(problems)
        )


def _tensorboard_writer(out_dir: Path):
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        print("afford train: tensorboard is not installed; logging to the progress bar only",
              file=sys.stderr)
        return None
    return SummaryWriter(log_dir=str(out_dir / "tensorboard"))

