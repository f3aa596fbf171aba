"""Loading a trained policy and sampling action chunks. Needs no training code."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import torch

from afford.data.normalize import Normalizer
from afford.frames import check_pose
from afford.frames.representations import (
    ACTION_GRIPPER,
    ACTION_PROGRESS,
    IMAGE_REPRESENTATIONS,
    make_representation,
)
from afford.policy.checkpoint import (
    WEIGHTS_FILE,
    CheckpointError,
    load_state_checked,
    read_config,
    read_tensors,
    resolve_checkpoint,
    split_prefix,
)
from afford.policy.config import SchedulerConfig, VisionConfig
from afford.policy.network import NetworkConfig, horizon_problem
from afford.policy.schedulers import make_sampler
from afford.policy.vision import make_policy_network, vision_cond_dim

# Chunks sampled at once per step of one environment, of which the one that best continues
# the last chunk is executed (docs/policy.md, "Keeping to the plan"); 1: plain sampling.
COHERENT_CANDIDATES = 8


class Policy:
    """A diffusion sub-policy: raw state history in, raw action steps out.

    ``act(obs_history)`` takes the last ``obs_horizon`` (=2) raw states, ``(2, D)``
    or ``(B, 2, D)`` for B environments at once (one network call per denoising
    step), and returns the executed steps ``(8, 11)`` / ``(B, 8, 11)`` (float64,
    unnormalised; gripper and progress clipped to [0, 1]). ``predict_chunk``
    returns the whole 16-step chunk.

    For one environment ``act`` keeps to its own plan: it samples ``candidates`` chunks
    at once and returns the one that best continues the chunk it chose last time
    (backward coherence, as in Bidirectional Decoding, Liu et al. 2024), so that
    consecutive chunks do not flip between the modes of an ambiguous state (a pinch
    let go of, or kept). ``reset()`` forgets the plan: call it when a sub-task starts
    and whenever the steps returned were not all executed.

    An image-based policy (``cameras`` not empty) also takes ``images``: camera ->
    ``(obs_horizon, H, W, 3)`` uint8 (or ``(B, obs_horizon, H, W, 3)``), the frames of the
    observed steps; the image encoders run once per call, the denoiser once per step.
    """

    def __init__(self, model: torch.nn.Module, config: dict, device="cpu", jit: bool = True,
                 candidates: int = COHERENT_CANDIDATES):
        if isinstance(candidates, bool) or not isinstance(candidates, int) or candidates < 1:
            raise ValueError(f"candidates must be a whole number >= 1, got {candidates!r}")
        self.candidates = candidates  # chunks sampled per step of one environment (1: plain sampling)
        self._plan = None  # the chosen chunk's steps after those returned, (m, 11) raw
        self.config = config
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        for p in self.model.parameters():
            p.requires_grad_(False)
        self.vision = VisionConfig.of_checkpoint(config)
        denoiser = self.model.denoiser if self.vision is not None else self.model
        self._net = self._trace(denoiser) if jit else denoiser
        norm = config["normalizer"]
        self.obs_normalizer = Normalizer.from_dict(norm["obs"])
        self.action_normalizer = Normalizer.from_dict(norm["actions"])
        self.scheduler_config = SchedulerConfig.from_dict(config["scheduler"])
        self._samplers: dict = {}
        self._sampler(None, None)  # build the default sampler once, at load time
        self._generator = torch.Generator(device=self.device).manual_seed(0)

    def _trace(self, model):
        """A frozen TorchScript trace: about half the per-call Python overhead of eager
        mode at batch 1. Falls back to the eager module if tracing fails."""
        c = model.config
        example = (
            torch.zeros(1, self.action_horizon, c.action_dim, device=self.device),
            torch.zeros(1, dtype=torch.long, device=self.device),
            torch.zeros(1, c.cond_dim, device=self.device),
        )
        try:
            with torch.inference_mode(), warnings.catch_warnings():
                warnings.simplefilter("ignore")
                return torch.jit.freeze(torch.jit.trace(model, example))
        except Exception as exc:  # any tracing failure: stay eager, just slower
            warnings.warn(f"policy: TorchScript tracing failed ({exc}); using eager mode",
                          stacklevel=3)
            return model

    # -- loading -------------------------------------------------------------------
    @classmethod
    def load(cls, path, expect_representation: str | None = None, device="cpu", weights="ema",
             jit: bool = True, candidates: int | None = None):
        """Load ``path`` (a checkpoint directory or a training run directory).

        ``weights`` is ``"ema"`` (default, for evaluation) or ``"model"`` (raw).
        ``expect_representation`` makes loading fail unless the checkpoint was trained
        on that state/action representation. ``candidates`` (default
        ``COHERENT_CANDIDATES``) chunks are sampled per step to keep to the plan; 1
        samples one, as plain Diffusion Policy does.
        """
        if weights not in ("ema", "model"):
            raise ValueError(f"weights must be 'ema' or 'model', got {weights!r}")
        ckpt = resolve_checkpoint(path)
        config = read_config(ckpt)
        validate_config(config, ckpt)
        if expect_representation is not None and config["representation"] != expect_representation:
            raise CheckpointError(
                f"checkpoint {str(ckpt)!r} was trained on representation "
                f"{config['representation']!r}, expected {expect_representation!r}"
            )
        model = make_policy_network(NetworkConfig.from_dict(config["network"]), VisionConfig.of_checkpoint(config))
        tensors = read_tensors(ckpt / WEIGHTS_FILE)
        load_state_checked(model, split_prefix(tensors, weights), weights, ckpt / WEIGHTS_FILE)
        return cls(model, config, device=device, jit=jit,
                   candidates=COHERENT_CANDIDATES if candidates is None else candidates)

    # -- properties ------------------------------------------------------------------
    @property
    def representation(self) -> str:
        return self.config["representation"]

    @property
    def state_dim(self) -> int:
        return int(self.config["state_dim"])

    @property
    def action_dim(self) -> int:
        return int(self.config["action_dim"])

    @property
    def obs_horizon(self) -> int:
        return int(self.config["obs_horizon"])

    @property
    def action_horizon(self) -> int:
        return int(self.config["action_horizon"])

    @property
    def action_execute(self) -> int:
        return int(self.config["action_execute"])

    @property
    def task(self):
        return self.config.get("task")

    @property
    def data_hash(self) -> str:
        return self.config.get("data_hash", "")

    @property
    def tool_grasp(self) -> np.ndarray | None:
        """The demonstrations' mean hand-to-tool pose ``X_ET`` (4, 4) when the tool was an
        object in the hand; None when the tool was the hand itself, or for a checkpoint
        trained before it was recorded."""
        grasp = self.config.get("tool_grasp")
        return None if grasp is None else np.asarray(grasp, dtype=np.float64)

    @property
    def affordance_bearing(self) -> float | None:
        """The demonstrations' mean bearing of the affordance from the tool at the sub-task's
        start (radians, :func:`afford.frames.bearing`); None for a checkpoint trained before it
        was recorded, or where the demonstrations had none."""
        angle = self.config.get("affordance_bearing")
        return None if angle is None else float(angle)

    @property
    def quickest_reversal(self) -> dict[str, float]:
        """Per way the gripper goes (``"open"``, ``"close"``), the shortest time (s) the
        demonstrations took from one gripper change to the next, made that way; empty for a
        checkpoint trained before it was recorded, or demonstrations that never reversed."""
        return {way: float(s) for way, s in (self.config.get("quickest_reversal") or {}).items()}

    @property
    def progress_input(self) -> bool:
        """Whether the policy is also conditioned on its own progress: the last dimension of
        each observed step, which the runner fills with what the policy predicted for it."""
        return bool(self.config.get("progress_input", False))

    @property
    def cameras(self) -> tuple[str, ...]:
        """The cameras an image-based policy sees (empty for every other policy)."""
        return () if self.vision is None else self.vision.cameras

    @property
    def image_size(self) -> tuple[int, int] | None:
        """(height, width) of the images an image-based policy takes; None for the others."""
        return None if self.vision is None else self.vision.image_size

    @property
    def denoising_steps(self) -> int:
        """How many network forwards one default :meth:`act` makes: its sampler's steps."""
        _, timesteps, _ = self._sampler(None, None)
        return len(timesteps)

    def __repr__(self) -> str:
        return (
            f"Policy(representation={self.representation!r}, task={self.task!r}, "
            f"state_dim={self.state_dim}, preset={self.config.get('preset')!r}, "
            f"epoch={self.config.get('epoch')})"
        )

    # -- sampling ------------------------------------------------------------------
    def _sampler(self, sampler, steps, eta=None):
        key = (sampler or self.scheduler_config.sampler, steps, eta)
        if key not in self._samplers:
            config = self.scheduler_config
            if eta is not None:
                config = dataclasses.replace(config, ddim_eta=float(eta))
            scheduler, timesteps, kwargs = make_sampler(config, sampler, steps)
            self._samplers[key] = (scheduler, [t.to(self.device) for t in timesteps], kwargs)
        return self._samplers[key]

    def _check_obs(self, obs_history) -> tuple[np.ndarray, bool]:
        obs = np.asarray(
            obs_history.detach().cpu().numpy() if torch.is_tensor(obs_history) else obs_history,
            dtype=np.float64,
        )
        single = obs.ndim == 2
        if single:
            obs = obs[None]
        if obs.ndim != 3 or obs.shape[1] != self.obs_horizon or obs.shape[0] < 1:
            raise ValueError(
                f"obs_history must have shape ({self.obs_horizon}, {self.state_dim}) or "
                f"(B, {self.obs_horizon}, {self.state_dim}), got {np.shape(obs_history)}"
            )
        if obs.shape[2] != self.state_dim:
            raise ValueError(
                f"obs_history state dimension must be {self.state_dim} for representation "
                f"{self.representation!r}, got {obs.shape[2]} (shape {np.shape(obs_history)})"
            )
        if not np.all(np.isfinite(obs)):
            raise ValueError("obs_history contains NaN or inf")
        return obs, single

    def _check_images(self, images, batch: int, single: bool) -> torch.Tensor | None:
        """``images`` as (B, obs_horizon, cameras, H, W, 3) uint8, checked against the
        cameras and size this policy was trained on; None for a policy without cameras."""
        if self.vision is None:
            if images:
                raise ValueError(f"this {self.representation!r} policy sees no camera images; got {sorted(images)}")
            return None
        if not isinstance(images, dict):
            raise ValueError(f"this image-based policy needs images of cameras {list(self.cameras)} "
                             f"(camera -> frames of the observed steps), got {type(images).__name__}")
        missing = [c for c in self.cameras if c not in images]
        if missing:
            raise ValueError(f"this policy was trained on cameras {list(self.cameras)}; the images lack "
                             f"{missing} (given: {sorted(images)})")
        want = (self.obs_horizon, *self.image_size, 3)
        stacked = []
        for cam in self.cameras:
            a = np.asarray(images[cam])
            a = a[None] if single else a
            if a.dtype != np.uint8 or tuple(a.shape) != (batch, *want):
                raise ValueError(f"camera {cam!r} images must be uint8 {want if single else (batch, *want)} "
                                 f"(observed steps, height, width, RGB), got {a.dtype} {np.shape(images[cam])}")
            stacked.append(a)
        return torch.from_numpy(np.stack(stacked, axis=2)).to(self.device)

    def predict_chunk(self, obs_history, seed=None, generator=None, sampler=None, steps=None,
                      eta=None, images=None):
        """The full ``(B, 16, 11)`` (or ``(16, 11)``) raw action chunk.

        ``seed`` (int) or ``generator`` (a ``torch.Generator`` on the policy's device)
        makes sampling reproducible; without either the policy's own generator
        (seeded 0 at load) advances. ``sampler`` is ``"ddim"`` (fast, default) or
        ``"ddpm"`` (all 100 training steps); ``steps`` and ``eta`` override the DDIM step
        count and noise (0 deterministic, 1 default).
        """
        obs, single = self._check_obs(obs_history)
        pixels = self._check_images(images, obs.shape[0], single)
        actions = self._sample(obs, seed, generator, sampler, steps, eta, pixels)
        return actions[0] if single else actions

    def _sample(self, obs: np.ndarray, seed, generator, sampler, steps, eta, pixels=None,
                repeat: int = 1) -> np.ndarray:
        """``(B * repeat, 16, 11)`` raw chunks for a checked ``(B, 2, D)`` history and its
        checked images (predict_chunk's arguments), each history ``repeat`` times."""
        if seed is not None and generator is not None:
            raise ValueError("pass seed or generator, not both")
        if seed is not None:
            generator = torch.Generator(device=self.device).manual_seed(int(seed))
        elif generator is None:
            generator = self._generator
        scheduler, timesteps, step_kwargs = self._sampler(sampler, steps, eta)
        with torch.inference_mode():
            cond = torch.from_numpy(self.obs_normalizer.normalize(obs).reshape(obs.shape[0], -1))
            cond = cond.to(self.device, torch.float32)
            if pixels is not None:
                cond = self.model.condition(cond, pixels)
            cond = cond.repeat_interleave(repeat, dim=0)
            batch = cond.shape[0]
            x = torch.randn(
                (batch, self.action_horizon, self.action_dim),
                generator=generator,
                device=self.device,
            )
            for t in timesteps:
                eps = self._net(x, t.expand(batch), cond)
                x = scheduler.step(eps, t, x, generator=generator, **step_kwargs).prev_sample
        actions = self.action_normalizer.unnormalize(x.double().cpu().numpy())
        # Gripper command and self-progress live in [0, 1]; sampling noise can overshoot.
        np.clip(actions[..., ACTION_GRIPPER], 0.0, 1.0, out=actions[..., ACTION_GRIPPER])
        np.clip(actions[..., ACTION_PROGRESS], 0.0, 1.0, out=actions[..., ACTION_PROGRESS])
        return actions

    def act(self, obs_history, seed=None, generator=None, sampler=None, steps=None, eta=None, images=None):
        """The executed steps of the chunk: ``(8, 11)`` or ``(B, 8, 11)``.

        The chunk starts at the first observation (Diffusion Policy alignment), so
        the executed steps start at index ``obs_horizon - 1``, the current step. For one
        environment (``(2, D)`` in) with ``candidates > 1``, the chunk is the candidate
        that keeps nearest the plan of the last call (see the class); a batch is sampled
        plainly and leaves the plan alone.
        """
        start, end = self.obs_horizon - 1, self.obs_horizon - 1 + self.action_execute
        if self.candidates == 1 or np.ndim(obs_history) != 2:
            chunk = self.predict_chunk(obs_history, seed=seed, generator=generator,
                                       sampler=sampler, steps=steps, eta=eta, images=images)
            return chunk[..., start:end, :]
        obs, _ = self._check_obs(obs_history)  # checked once, as the caller passed it
        pixels = self._check_images(images, 1, True)
        chunks = self._sample(obs, seed, generator, sampler, steps, eta, pixels, repeat=self.candidates)
        chosen = chunks[coherent_choice(chunks[:, start:], self._plan, self.action_normalizer)]
        self._plan = chosen[end:]
        return chosen[start:end]

    def reset(self) -> None:
        """Forget the plan (a new sub-task, or steps that were not all executed)."""
        self._plan = None


def coherent_choice(candidates: np.ndarray, plan: np.ndarray | None, normalizer: Normalizer) -> int:
    """Index of the candidate ``(K, n, 11)`` whose first steps lie nearest ``plan`` ``(m, 11)``.

    The distance is summed over the ``m`` overlapping steps in the units the network
    samples in (positions scaled to the demonstrations' range, 6D rotations as they are,
    gripper and progress from [0, 1] to [-1, 1]), so no one dimension's units decide.
    Without a plan: the first."""
    if plan is None or len(plan) == 0:
        return 0
    m = min(len(plan), candidates.shape[1])
    gap = normalizer.normalize(candidates[:, :m]) - normalizer.normalize(plan[:m])[None]
    return int(np.argmin(np.linalg.norm(gap, axis=-1).sum(axis=-1)))


def build_policy_config(
    representation: str,
    network: NetworkConfig,
    scheduler: SchedulerConfig,
    obs_normalizer: Normalizer,
    action_normalizer: Normalizer,
    obs_horizon: int,
    action_horizon: int,
    action_execute: int,
    **extra,
) -> dict:
    """The checkpoint config a :class:`Policy` needs (training adds provenance fields)."""
    return {
        "representation": representation,
        "state_dim": obs_normalizer.dim,
        "action_dim": action_normalizer.dim,
        "obs_horizon": obs_horizon,
        "action_horizon": action_horizon,
        "action_execute": action_execute,
        "network": network.to_dict(),
        "scheduler": scheduler.to_dict(),
        "normalizer": {"obs": obs_normalizer.to_dict(), "actions": action_normalizer.to_dict()},
        **extra,
    }


# What a trained checkpoint's config can hold: positions (metres, in any frame the
# representations use) within a few arm reaches, a margin of at most ten spans, a gripper
# reversal no slower than a sub-task's longest time limit (afford.compose.spec).
MAX_POSITION_M = 5.0
MAX_MARGIN = 10.0
MAX_REVERSAL_S = 24 * 3600.0


def _normaliser_problem(norm: Normalizer) -> str | None:
    """Why ``norm`` cannot be one ``Normalizer.fit`` wrote (None if it can)."""
    kinds = np.array(norm.kinds)
    if np.any(norm.high < norm.low):
        i = int(np.argmax(norm.high < norm.low))
        return f"dimension {i}: high {norm.high[i]:g} is below low {norm.low[i]:g}"
    for kind, lo, hi in (("rot6d", -1.0, 1.0), ("unit", 0.0, 1.0)):
        sel = kinds == kind
        if np.any(norm.low[sel] != lo) or np.any(norm.high[sel] != hi):
            return f"{kind} dimensions must span [{lo:g}, {hi:g}]"
    pos = kinds == "position"
    if np.any(np.abs(norm.low[pos]) > MAX_POSITION_M) or np.any(np.abs(norm.high[pos]) > MAX_POSITION_M):
        return f"position bounds must lie within {MAX_POSITION_M:g} m, got {norm.low[pos].tolist()}..{norm.high[pos].tolist()}"
    if not (math.isfinite(norm.margin) and 0 <= norm.margin <= MAX_MARGIN):
        return f"margin must be in [0, {MAX_MARGIN:g}], got {norm.margin!r}"
    return None


def validate_config(config: dict, where) -> None:
    """Consistency of a checkpoint config; raises CheckpointError naming the field."""
    required = ("representation", "state_dim", "action_dim", "obs_horizon", "action_horizon",
                "action_execute", "network", "scheduler", "normalizer")
    for key in required:
        if key not in config:
            raise CheckpointError(f"checkpoint config in {str(where)!r} lacks field {key!r}")
    try:
        net = NetworkConfig.from_dict(config["network"])
        SchedulerConfig.from_dict(config["scheduler"])
        rep = make_representation(config["representation"])
    except (ValueError, TypeError, KeyError) as exc:
        raise CheckpointError(f"checkpoint config in {str(where)!r} is malformed: {exc}") from exc
    try:
        vision = VisionConfig.of_checkpoint(config)
    except (ValueError, TypeError) as exc:
        raise CheckpointError(f"checkpoint config in {str(where)!r}: vision is malformed: {exc}") from exc
    if (vision is None) != (rep.name not in IMAGE_REPRESENTATIONS):
        raise CheckpointError(f"checkpoint config in {str(where)!r}: representation {rep.name!r} "
                              f"{'needs' if vision is None else 'takes no'} image encoder (vision)")
    if not isinstance(config.get("progress_input", False), bool):
        raise CheckpointError(f"checkpoint config in {str(where)!r}: progress_input must be true or false, "
                              f"got {config['progress_input']!r}")
    # The normaliser must scale each dimension as this code does for the representation
    # (positions with a margin, 6D rotations unscaled, gripper/progress on [0, 1]).
    try:
        obs_norm = Normalizer.from_dict(config["normalizer"]["obs"])
        act_norm = Normalizer.from_dict(config["normalizer"]["actions"])
        obs_norm.check_layout(rep.observation_fields(config.get("progress_input", False)),
                              f"obs normaliser for representation {rep.name!r}")
        act_norm.check_layout(rep.action_fields, "action normaliser")
    except (ValueError, TypeError, KeyError) as exc:
        raise CheckpointError(f"checkpoint {str(where)!r} has a mismatched normaliser: {exc}") from exc
    for what, norm in (("obs", obs_norm), ("actions", act_norm)):
        problem = _normaliser_problem(norm)
        if problem:
            raise CheckpointError(f"checkpoint config in {str(where)!r}: normalizer.{what} {problem}")
    if config.get("tool_grasp") is not None:
        try:
            check_pose(np.asarray(config["tool_grasp"], dtype=np.float64), "tool_grasp")
        except (ValueError, TypeError) as exc:
            raise CheckpointError(f"checkpoint config in {str(where)!r}: {exc}") from exc
    angle = config.get("affordance_bearing")
    if angle is not None and (isinstance(angle, bool) or not isinstance(angle, (int, float))
                              or not -math.pi <= angle <= math.pi):
        raise CheckpointError(f"checkpoint config in {str(where)!r}: affordance_bearing must be an angle "
                              f"in [-pi, pi] radians, got {angle!r}")
    reversal = config.get("quickest_reversal")
    if reversal is not None and not (
            isinstance(reversal, dict) and set(reversal) <= {"open", "close"}
            and all(isinstance(s, (int, float)) and not isinstance(s, bool) and 0 < s <= MAX_REVERSAL_S
                    for s in reversal.values())):
        raise CheckpointError(f"checkpoint config in {str(where)!r}: quickest_reversal must map \"open\" "
                              f"and/or \"close\" to a number of seconds in (0, {MAX_REVERSAL_S:g}], "
                              f"got {reversal!r}")
    sd, ad, oh = config["state_dim"], config["action_dim"], config["obs_horizon"]
    checks = [
        ("network.action_dim", net.action_dim, ad),
        ("network.cond_dim", net.cond_dim, oh * sd + vision_cond_dim(vision, oh)),
        ("normalizer.obs dimension", obs_norm.dim, sd),
        ("normalizer.actions dimension", act_norm.dim, ad),
    ]
    for name, got, want in checks:
        if got != want:
            raise CheckpointError(
                f"checkpoint config in {str(where)!r}: {name} is {got} but state_dim={sd}, "
                f"action_dim={ad}, obs_horizon={oh} require {want}"
            )
    problem = horizon_problem(net, config["action_horizon"])
    if problem:
        raise CheckpointError(f"checkpoint config in {str(where)!r}: {problem}")
    if not 1 <= config["action_execute"] <= config["action_horizon"] - oh + 1:
        raise CheckpointError(
            f"checkpoint config in {str(where)!r}: action_execute {config['action_execute']} does not "
            f"fit in action_horizon {config['action_horizon']} after obs_horizon {oh}"
        )

