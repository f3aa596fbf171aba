"""``afford train``: train one diffusion sub-policy on a demonstration dataset."""

from __future__ import annotations

import argparse
import fcntl
import os
import sys
from contextlib import contextmanager
from pathlib import Path

from afford.cli.args import (
    add_preset,
    nonnegative_float,
    nonnegative_int,
    output_dir,
    positive_int,
    seed_int,
)
from afford.data.recipe import NOISE_COPIES, NOISE_SIGMA, POSITION_MARGIN
from afford.policy.config import IMAGE_PRESET
from afford.sim.subtasks import SUBTASK_DATA, SUBTASKS, subtask_data, subtask_epochs

LOCK_NAME = "train.lock"  # in --out, held while a run trains


def _departures(field: str) -> str:
    """``"T3: 0.003, T7: 0.003 by default"``: the sub-tasks whose own recipe sets ``field``
    (``afford.sim.subtasks``, each sub-task's ``data``), for the help text."""
    own = [f"{t}: {d[field]}" for t, d in SUBTASK_DATA.items() if field in d]
    return ", ".join(own) + " by default" if own else "the same for every sub-task"


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "train",
        help="train a diffusion sub-policy on a dataset (resumable checkpoints)",
        description=(
            "Train a state-based Diffusion Policy on the windows of one sub-task. Writes "
            "OUT/checkpoint (safetensors weights + config.json) every --checkpoint-every "
            "epochs and at the end; --resume continues exactly where a run stopped. "
            "Use `accelerate launch -m afford train ...` for several GPUs."
        ),
    )
    p.add_argument("--data", required=True, help="dataset directory")
    p.add_argument("--repr", dest="representation", default="oriented",
                   help="state/action representation (default oriented; image: the image-based baseline, "
                        "which needs a recording with camera frames, `afford collect --images`)")
    p.add_argument("--task", help="sub-task label (default: every segment; they must share an affordance)")
    add_preset(p, also=f"; {IMAGE_PRESET} for --repr image")
    p.add_argument("--out", required=True, help="run directory")
    scaled = ", ".join(f"{t} {s.epochs_scale:g}x" for t, s in SUBTASKS.items() if s.epochs_scale != 1)
    p.add_argument("--epochs", type=positive_int,
                   help=f"override the epochs (default: the preset's, times the --task's own scale: {scaled})")
    p.add_argument("--batch-size", type=positive_int, help="override the preset's batch size")
    p.add_argument("--checkpoint-every", type=positive_int, help="epochs between checkpoints")
    p.add_argument("--seed", type=seed_int, default=0)
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    # The data recipe (afford.data.DataRecipe); its defaults are the only defaults.
    p.add_argument("--noise-copies", type=nonnegative_int,
                   help=f"noisy copies of each demo (default {NOISE_COPIES}, as the authors' code)")
    p.add_argument("--noise-sigma", type=nonnegative_float,
                   help=f"pose noise of the copies, m / rad (default {NOISE_SIGMA}; "
                        f"{_departures('noise_sigma')})")
    p.add_argument("--subsample", type=positive_int, help="keep every k-th step (default 1)")
    p.add_argument("--obs-horizon", type=positive_int, help="observations the policy sees (default 2)")
    p.add_argument("--action-execute", type=positive_int, help="actions executed per 16-step chunk (default 8)")
    p.add_argument("--position-margin", type=nonnegative_float,
                   help=f"normaliser room around the demonstrated positions, as a fraction of their "
                        f"span (default {POSITION_MARGIN})")
    p.add_argument("--progress-input", action=argparse.BooleanOptionalAction, default=None,
                   help="also condition the policy on its own predicted progress (a memory of how far "
                        "the sub-task has got; docs/policy.md, 'Progress as an input'); default: on for "
                        f"{', '.join(t for t, d in SUBTASK_DATA.items() if d.get('progress_input'))}, "
                        "off for the other sub-tasks")
    p.add_argument("--end-windows", type=nonnegative_int,
                   help="windows past the last Diffusion-Policy window, observing the demonstrations' "
                        "final steps with a chunk that holds at progress 1 (default 0; "
                        f"{_departures('end_windows')}; at most 7 with the default horizons)")
    p.add_argument("--tensorboard", action="store_true", help="log to OUT/tensorboard (needs tensorboard)")
    p.add_argument("--cpu", action="store_true", help="train on the CPU even if a GPU is present")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_train)


@contextmanager
def _out_lock(out):
    """Hold ``OUT/train.lock`` (an exclusive ``flock``) while training: a second ``afford
    train`` on the same --out is refused (exit 2) instead of both writing one folder. The
    lock dies with its process; with ``accelerate launch`` only the first rank takes it."""
    if os.environ.get("RANK", os.environ.get("LOCAL_RANK", "0")) != "0":
        yield
        return
    from afford.errors import InputError

    path = Path(out) / LOCK_NAME
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            who = fh.read().strip() or "another process"
            raise InputError(f"--out {str(out)!r} is being trained by another afford train ({who}); "
                             "wait for it, or choose another --out") from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()}\n")
        fh.flush()
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _train(args) -> int:
    from afford.bench.engine.pipeline import default_preset
    from afford.data import load_training_windows
    from afford.data.check import check_dataset
    from afford.errors import InputError
    from afford.policy.config import get_preset
    from afford.policy.train import train_on_windows

    output_dir(args.out)
    if args.preset is None:  # e.g. T1 trains with cpu
        args.preset = default_preset(args.task, args.representation)
    try:
        overrides = {k: v for k, v in (("epochs", args.epochs), ("batch_size", args.batch_size),
                                       ("checkpoint_every", args.checkpoint_every)) if v is not None}
        data = {k: v for k, v in (("noise_copies", args.noise_copies), ("noise_sigma", args.noise_sigma),
                                  ("subsample", args.subsample), ("obs_horizon", args.obs_horizon),
                                  ("action_execute", args.action_execute),
                                  ("position_margin", args.position_margin),
                                  ("progress_input", args.progress_input),
                                  ("end_windows", args.end_windows)) if v is not None}
        data = {**subtask_data(args.task), **data}  # e.g. T7 conditions on its progress
        if args.epochs is None:  # e.g. T4 trains twice the preset's epochs
            overrides["epochs"] = subtask_epochs(args.task, get_preset(args.preset).epochs)
        config = get_preset(args.preset, **overrides, **({"data": data} if data else {}))
        problems = check_dataset(args.data, max_per_kind=1)  # train only on what `dataset check` accepts
        if problems:
            raise InputError(f"--data {args.data}: {len(problems)} problem(s), first: {problems[0]} "
                             f"(see `afford dataset check {args.data}`)")
        w = load_training_windows(args.data, representation=args.representation, task=args.task,
                                  recipe=config.data, seed=args.seed,
                                  cameras=config.vision.cameras if config.vision else ())
        with _out_lock(args.out):
            print(f"afford train: {len(w.obs)} windows of task {w.task!r} ({w.affordance}/{w.tool}), "
                  f"representation {w.representation!r}, state dim {w.state_dim}, preset {args.preset!r}, "
                  f"{config.epochs} epochs, {config.data.noise_copies} noisy copies", file=sys.stderr)
            result = train_on_windows(
                w, config, args.out, seed=args.seed, resume=args.resume, progress=not args.quiet,
                tensorboard=args.tensorboard, cpu=args.cpu, extra={"dataset": str(args.data)},
            )
    except (ValueError, FileNotFoundError) as exc:
        print(f"afford train: error: {exc}", file=sys.stderr)
        return 2
    print(f"{result.checkpoint}: {result.epochs} epochs, {result.steps} steps, "
          f"{result.parameters} parameters, final loss {result.final_loss:.4f}, "
          f"{result.seconds:.1f} s this run")
    return 0
