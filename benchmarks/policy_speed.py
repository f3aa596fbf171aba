"""Size and speed of the diffusion policy per preset (CPU).

Measures, side by side in one run: parameter count (11-D actions, 2 x 19-D
observations, the oriented state), one full training step at the preset's batch
(forward, backward, AdamW, EMA), and the latency of sampling one action chunk with
DDPM (all 100 training steps) versus the fast sampler (DDIM), at batch 1 and batch
32. Weights are randomly initialised: speed does not depend on their values.

Beside each time it counts the arithmetic (``torch.utils.flop_counter``: the
convolutions' and matmuls' floating-point operations) and divides it by this core's
rate on a plain float32 matmul, measured in the same run: the time the work would
take at that rate, a floor no kernel on this machine beats by much. A target below
its floor needs less arithmetic (a narrower net, fewer calls), not faster code.

    PYTHONPATH=src python benchmarks/policy_speed.py [--presets fast,cpu,paper] [--threads 1] [--json]
    PYTHONPATH=src python benchmarks/policy_speed.py --quality --presets cpu --threads 1

(Before issue 56 this was ``afford bench policy``; the numbers in docs/policy.md and
docs/journal.md that cite that command were measured with this same code.)
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from afford.cli.args import nonnegative_float, positive_int
from afford.frames import make_representation
from afford.policy.network import gflop as _gflop


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="policy_speed.py", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--presets", default="fast,cpu,paper", help="comma-separated presets (default fast,cpu,paper)")
    p.add_argument("--batch-size", type=positive_int, default=None, help="training batch (default: each preset's own)")
    p.add_argument("--min-time", type=nonnegative_float, default=1.0,
                   help="seconds each measurement repeats for, at least (default 1.0)")
    p.add_argument("--repeats", type=positive_int, default=5,
                   help="calls each measurement makes, at least (default 5)")
    p.add_argument("--state-dim", type=positive_int, default=STATE_DIM,
                   help=f"state dimension (default {STATE_DIM}, the oriented state's)")
    p.add_argument("--threads", type=positive_int, help="torch threads (default: torch's choice)")
    p.add_argument("--quality", action="store_true",
                   help="instead: train the first preset on 10 synthetic demos and report the "
                        "sampled actions' errors per sampler on those and 2 held-out demos")
    p.add_argument("--epochs", type=positive_int, help="with --quality: override the preset's epochs")
    p.add_argument("--out", default=".cache/afford-bench-policy",
                   help="with --quality: run directory (resumable; default %(default)s)")
    return p


def _timeit(fn, min_time: float, min_reps: int = 3, warmup: int = 1) -> float:
    """Median seconds per call over at least ``min_reps`` calls and ``min_time`` seconds."""
    import statistics

    for _ in range(warmup):
        fn()
    times = []
    start = time.perf_counter()
    while len(times) < min_reps or time.perf_counter() - start < min_time:
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def matmul_gflops(min_time: float, repeats: int, n: int = 512) -> float:
    """This core's float32 rate (GFLOP/s) on an ``n`` x ``n`` matmul: the floors' yardstick."""
    import torch

    a, b = torch.randn(n, n), torch.randn(n, n)
    return 2 * n**3 / _timeit(lambda: a @ b, min_time, max(repeats, 20), warmup=3) / 1e9


STATE_DIM = make_representation("oriented").state_dim


def bench_preset(name: str, batch_size=None, min_time=1.0, state_dim=STATE_DIM, repeats=5) -> dict:
    import numpy as np
    import torch
    from diffusers.training_utils import EMAModel

    from afford.data.normalize import Normalizer
    from afford.frames import ACTION_DIM, ACTION_EXECUTE, ACTION_HORIZON, OBS_HISTORY
    from afford.policy.config import get_preset
    from afford.policy.inference import Policy, build_policy_config
    from afford.policy.network import count_parameters, make_network
    from afford.policy.schedulers import make_train_scheduler
    from afford.policy.train import diffusion_loss

    cfg = get_preset(name)
    batch_size = batch_size or cfg.batch_size
    net_cfg = cfg.network(action_dim=ACTION_DIM, cond_dim=OBS_HISTORY * state_dim)
    torch.manual_seed(0)
    model = make_network(net_cfg)
    params = count_parameters(model)

    # One full training step, as train_policy runs it.
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, betas=cfg.betas,
                            weight_decay=cfg.weight_decay, **({"fused": True} if cfg.fused_adamw else {}))
    ema = EMAModel(model.parameters(), decay=cfg.ema_max_decay, use_ema_warmup=True,
                   power=cfg.ema_power, foreach=True)
    sched = make_train_scheduler(cfg.scheduler)
    gen = torch.Generator().manual_seed(0)
    a0 = torch.rand(batch_size, ACTION_HORIZON, ACTION_DIM) * 2 - 1
    cond = torch.rand(batch_size, OBS_HISTORY * state_dim) * 2 - 1

    def step():
        loss = diffusion_loss(model, sched, a0, cond, gen)
        loss.backward()
        opt.step()
        opt.zero_grad(set_to_none=True)
        ema.step(model.parameters())

    model.train()
    t_step = _timeit(step, min_time, repeats)
    step_gflop = _gflop(step)  # forward and backward (AdamW and EMA are elementwise)

    unit = Normalizer(low=-np.ones(state_dim), high=np.ones(state_dim))
    config = build_policy_config(
        "oriented", net_cfg, cfg.scheduler, unit,
        Normalizer(low=-np.ones(ACTION_DIM), high=np.ones(ACTION_DIM)),
        OBS_HISTORY, ACTION_HORIZON, ACTION_EXECUTE,
    )
    policy = Policy(model, config)
    rng = np.random.default_rng(0)
    out = {
        "preset": name,
        "parameters": params,
        "denoiser": net_cfg.denoiser,
        "down_dims": list(net_cfg.down_dims),
        "train_step_ms": t_step * 1e3,
        "train_batch": batch_size,
        "train_samples_per_s": batch_size / t_step,
        "fast_sampler": f"{cfg.scheduler.sampler}-{cfg.scheduler.num_inference_steps}",
        "ddpm_steps": cfg.scheduler.num_train_timesteps,
    }
    for b in (1, 32):
        obs = rng.uniform(-1, 1, (b, OBS_HISTORY, state_dim))
        for key, sampler in (("ddpm", "ddpm"), ("fast", None)):
            out[f"{key}_b{b}_ms"] = 1e3 * _timeit(
                lambda obs=obs, sampler=sampler: policy.predict_chunk(obs, seed=0, sampler=sampler),
                min_time,
                repeats,
            )
        out[f"ratio_b{b}"] = out[f"ddpm_b{b}_ms"] / out[f"fast_b{b}_ms"]
    # What the runner calls per chunk of one environment: ``candidates`` chunks at once,
    # the one that keeps to the plan executed (docs/policy.md, "Keeping to the plan").
    one = rng.uniform(-1, 1, (OBS_HISTORY, state_dim))
    policy.act(one, seed=0)  # leaves a plan, as every call after a sub-task's first does
    out["candidates"] = policy.candidates
    out["act_b1_ms"] = 1e3 * _timeit(lambda: policy.act(one, seed=0), min_time, repeats)
    # The act's arithmetic: one eager forward at batch ``candidates`` per denoising step
    # (counted on the eager module, whose operations the traced net runs).
    steps = policy.denoising_steps
    x = torch.zeros(policy.candidates, ACTION_HORIZON, ACTION_DIM)
    t = torch.zeros(policy.candidates, dtype=torch.long)
    c = torch.zeros(policy.candidates, OBS_HISTORY * state_dim)
    model.eval()
    with torch.inference_mode():
        forward_gflop = _gflop(lambda: model(x, t, c))
    rate = matmul_gflops(min_time, repeats)
    out.update({
        "matmul_gflops": rate,
        "train_step_gflop": step_gflop,
        "train_step_floor_ms": 1e3 * step_gflop / rate,
        "act_b1_gflop": forward_gflop * steps,
        "act_b1_floor_ms": 1e3 * forward_gflop * steps / rate,
    })
    return out


def _load():
    import os

    try:
        return round(os.getloadavg()[0], 1)
    except OSError:
        return None


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    import torch

    if args.threads:
        torch.set_num_threads(args.threads)
    names = [n.strip() for n in args.presets.split(",") if n.strip()]
    from afford.policy.config import PRESETS

    for n in names:
        if n not in PRESETS:
            print(f"policy_speed.py: error: unknown preset {n!r}; choose from {sorted(PRESETS)}",
                  file=sys.stderr)
            return 2
    if args.quality:
        return _quality(args, names[0])
    results = [bench_preset(n, args.batch_size, args.min_time, args.state_dim, args.repeats)
               for n in names]
    meta = {"torch_threads": torch.get_num_threads(), "torch": torch.__version__,
            "load_average_1min": _load(),
            "note": "median of >= repeats calls and >= min_time s; random weights"}
    if args.json:
        print(json.dumps({"meta": meta, "results": results}, indent=2))
        return 0
    cols = ["preset", "params", "train step (ms)", "samples/s",
            "sampler", "DDPM b1 (ms)", "fast b1 (ms)", "ratio b1", "DDPM b32 (ms)",
            "fast b32 (ms)", "ratio b32", "runner's act b1 (ms)", "train step floor (ms)",
            "act floor (ms)"]
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in results:
        row = [f"{r['preset']} ({r['denoiser']})", f"{r['parameters']:,}",
               f"{r['train_step_ms']:.0f} (batch {r['train_batch']})",
               f"{r['train_samples_per_s']:.0f}", r["fast_sampler"],
               f"{r['ddpm_b1_ms']:.1f}", f"{r['fast_b1_ms']:.2f}", f"{r['ratio_b1']:.1f}x",
               f"{r['ddpm_b32_ms']:.1f}", f"{r['fast_b32_ms']:.2f}", f"{r['ratio_b32']:.1f}x",
               f"{r['act_b1_ms']:.2f} ({r['candidates']} candidates)",
               f"{r['train_step_floor_ms']:.0f} ({r['train_step_gflop']:.2f} GFLOP)",
               f"{r['act_b1_floor_ms']:.2f} ({r['act_b1_gflop']:.2f} GFLOP)"]
        print("| " + " | ".join(row) + " |")
    print(f"\ntorch {meta['torch']}, {meta['torch_threads']} threads, load average "
          f"{meta['load_average_1min']} when done; latency = one action chunk (median), "
          "DDPM = all training steps, fast = the preset's default sampler, the runner's act = "
          "the fast sampler's chunk kept to the plan among that many candidates; a floor = "
          "the step's or the act's convolution and matmul arithmetic at this core's float32 "
          f"matmul rate, measured here: {results[0]['matmul_gflops']:.0f} GFLOP/s")
    return 0


SAMPLERS = (("ddpm", "ddpm", None, None), ("ddim-8 eta=1", "ddim", 8, 1.0),
            ("ddim-16 eta=1", "ddim", 16, 1.0), ("ddim-8 eta=0", "ddim", 8, 0.0))


def _errors(actions_pred, actions_true):
    import numpy as np

    p, t = actions_pred[:, 1:9], actions_true[:, 1:9]  # the executed steps
    return {
        "pos_mm": float(np.linalg.norm(p[..., :3] - t[..., :3], axis=-1).mean() * 1e3),
        "rot6d": float(np.abs(p[..., 3:9] - t[..., 3:9]).mean()),
        "gripper": float(np.abs(p[..., 9] - t[..., 9]).mean()),
        "progress": float(np.abs(p[..., 10] - t[..., 10]).mean()),
    }


def _quality(args, preset: str) -> int:
    """Train ``preset`` on 10 synthetic T1 demos; errors of each sampler on train/held-out."""
    import dataclasses
    import time as _time

    import numpy as np

    from afford.data import load_training_windows, make_synthetic_episode
    from afford.policy import Policy, get_preset
    from afford.policy.checkpoint import CheckpointError, read_config, resolve_checkpoint
    from afford.policy.train import train_on_windows

    # Clean windows (no noisy copies): this bench measures fitting, not robustness.
    cfg = get_preset(preset, data={"noise_copies": 0}, **({"epochs": args.epochs} if args.epochs else {}))
    episodes = [make_synthetic_episode(i, tasks=("T1",), steps_per_task=(110, 140))
                for i in range(12)]
    train = load_training_windows(episodes[:10], representation="oriented", task="T1", recipe=cfg.data)
    held = load_training_windows(episodes[10:], representation="oriented", task="T1", recipe=cfg.data)
    t0 = _time.perf_counter()
    try:
        done = read_config(resolve_checkpoint(args.out)).get("complete")
    except CheckpointError:
        done = False
    if not done:
        r = train_on_windows(train, cfg, args.out, resume=True, cpu=True)
        train_s = r.seconds
    else:
        train_s = None
    policy = Policy.load(args.out)
    rows = []
    subset = np.arange(0, len(train.obs), 6)
    for label, sampler, steps, eta in SAMPLERS:
        for split, w, idx in (("train", train, subset), ("held-out", held, slice(None))):
            pred = policy.predict_chunk(w.obs[idx], seed=0, sampler=sampler, steps=steps, eta=eta)
            rows.append({"sampler": label, "split": split, **_errors(pred, w.actions[idx])})
    result = {"preset": preset, "config": dataclasses.asdict(cfg), "windows": len(train.obs),
              "train_seconds_this_call": train_s, "wall_s": _time.perf_counter() - t0,
              "final_loss": read_config(resolve_checkpoint(args.out)).get("final_loss"),
              "rows": rows}
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"preset {preset}: {len(train.obs)} windows from 10 synthetic demos, final loss "
          f"{result['final_loss']:.4f}, training {train_s if train_s is None else round(train_s)} s "
          "this call")
    print("| sampler | split | position (mm) | rot6d | gripper | progress |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['sampler']} | {r['split']} | {r['pos_mm']:.1f} | {r['rot6d']:.3f} | "
              f"{r['gripper']:.3f} | {r['progress']:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
