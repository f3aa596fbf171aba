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
    """A scheduler with its timesteps already set: ``(scheduler, timesteps, step_kwargs)``.

    ``ddpm`` always runs every training step (the reference, slow sampler);
    ``ddim`` runs ``steps`` (default ``config.num_inference_steps``) steps with
    ``eta=config.ddim_eta`` (0: deterministic DDIM, 1: as much fresh noise as DDPM).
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
        scheduler = DDIMScheduler(**common, set_alpha_to_one=True,
                                  timestep_spacing=config.timestep_spacing)
        n = config.num_inference_steps if steps is None else int(steps)
        if not 1 <= n <= config.num_train_timesteps:
            raise ValueError(f"ddim steps must be in [1, {config.num_train_timesteps}], got {n}")
        scheduler.set_timesteps(n)
    else:
        raise ValueError(f"sampler must be 'ddim' or 'ddpm', got {sampler!r}")
    step_kwargs = {"eta": config.ddim_eta} if sampler == "ddim" else {}
    return scheduler, scheduler.timesteps.clone(), step_kwargs
