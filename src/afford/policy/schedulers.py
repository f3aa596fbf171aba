"""diffusers schedulers built from a :class:`SchedulerConfig`."""

from __future__ import annotations

from afford.policy.config import SchedulerConfig


def make_train_scheduler(config: SchedulerConfig):
    from diffusers import DDPMScheduler

    return DDPMScheduler(
        num_train_timesteps=config.num_train_timesteps,
        beta_schedule=config.beta_schedule,
        prediction_type=config.prediction_type,
        clip_sample=config.clip_sample,
    )


def make_sampler(config: SchedulerConfig, sampler: str | None = None, steps: int | None = None):
    """A scheduler with its timesteps already set: ``(scheduler, timesteps)``.

    ``ddpm`` always runs every training step (the reference, slow sampler);
    ``ddim`` runs ``steps`` (default ``config.num_inference_steps``) deterministic steps.
    """
    from diffusers import DDIMScheduler, DDPMScheduler

    sampler = config.sampler if sampler is None else sampler
    common = dict(
        num_train_timesteps=config.num_train_timesteps,
        beta_schedule=config.beta_schedule,
        prediction_type=config.prediction_type,
        clip_sample=config.clip_sample,
    )
    if sampler == "ddpm":
        scheduler = DDPMScheduler(**common)
        scheduler.set_timesteps(config.num_train_timesteps)
    elif sampler == "ddim":
        # "trailing" starts at the last training step (pure noise); the default "leading"
        # spacing would start at t=88 for 8 steps and denoise pure noise as if it were less noisy.
        scheduler = DDIMScheduler(**common, set_alpha_to_one=True, timestep_spacing="trailing")
        n = config.num_inference_steps if steps is None else int(steps)
        if not 1 <= n <= config.num_train_timesteps:
            raise ValueError(f"ddim steps must be in [1, {config.num_train_timesteps}], got {n}")
        scheduler.set_timesteps(n)
    else:
        raise ValueError(f"sampler must be 'ddim' or 'ddpm', got {sampler!r}")
    return scheduler, scheduler.timesteps.clone()
