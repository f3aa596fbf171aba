"""Record -> train -> evaluate, cached on disk so interrupted experiments resume.

Every artefact lives under one cache folder and is named by what made it:

* ``demos/<tasks>-<layout>-s<seed>``: a scripted recording (``afford.data.record``
  resumes it episode by episode);
* ``policies/<task>-<repr>-<n>demos-<preset>[-<non-default options>]-s<seed>``
  (:attr:`PolicyRecipe.name`): a trained sub-policy (``train_policy(..., resume=True)``
  continues a killed run; ``<name>.lock`` beside it keeps a second trainer waiting);
* finished evaluation cells are cached by the caller (``afford.bench.engine.cells``).

Each recording and policy carries a provenance stamp (``afford.bench.engine.provenance``:
``demos/<name>.provenance.json``, ``policies/<name>/provenance.json``). One made by other
code inputs than today's is *stale*: it is moved aside to ``<name>.stale-<hash>`` (nothing
is deleted) and made again, unless ``reuse_stale`` keeps it.
Evaluation itself (``evaluate``, ``make_spec``) lives in ``afford.evaluation``.
"""

from __future__ import annotations

import fcntl
import json
import os
from collections.abc import Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from afford.bench.engine import provenance
from afford.data.recipe import NOISE_COPIES  # 5, as the authors
from afford.evaluation import DEMO_SEED0
from afford.policy.config import DEFAULT_PRESET, IMAGE_PRESET, get_preset
from afford.sim.subtasks import subtask_data, subtask_epochs, subtask_preset


def _tag(tasks: Sequence[str]) -> str:
    return "+".join(tasks)


def limit_threads(n: int = 1) -> None:
    """One BLAS/torch thread per worker process: cells run in parallel across cores."""
    import torch

    os.environ.setdefault("OMP_NUM_THREADS", str(n))
    torch.set_num_threads(n)


def read_stamp(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def current_checkpoint(policy_dir: Path, reuse_stale: bool = False) -> dict:
    """The config of the checkpoint in ``policy_dir`` (its ``epoch``, whether ``complete``),
    or ``{}`` where there is none or other training code made it (a stale folder keeps its
    old checkpoint until its training job sets it aside) unless ``reuse_stale``."""
    policy_dir = Path(policy_dir)
    if not reuse_stale and provenance.is_stale(read_stamp(policy_dir / "provenance.json"), "training"):
        return {}
    for name in ("checkpoint", "checkpoint.old"):
        try:
            return json.loads((policy_dir / name / "config.json").read_text())
        except (OSError, ValueError):
            continue
    return {}


def write_json_atomic(path: Path, value, indent: int | None = None) -> None:
    """``value`` as JSON at ``path``, complete or absent (never half-written); the
    temporary file carries the pid, so two processes writing one path never share it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(json.dumps(value, indent=indent))
        os.replace(tmp, path)
    except BaseException:  # an interrupt or a full disk leaves no half-written file behind
        tmp.unlink(missing_ok=True)
        raise


def write_stamp(path: Path, stamp: dict) -> None:
    write_json_atomic(path, stamp, indent=1)


def _set_aside(path: Path, stamp: dict | None) -> None:
    """Move a stale artefact out of the way (kept, never deleted)."""
    old = (stamp or {}).get("source_sha256", "unknown")
    target, k = path.with_name(f"{path.name}.stale-{old}"), 1
    while target.exists():
        target, k = path.with_name(f"{path.name}.stale-{old}-{k}"), k + 1
    os.replace(path, target)


def demos_stamp_path(out: Path) -> Path:
    return out.with_name(out.name + ".provenance.json")


def demos_dir(cache, tasks: Sequence[str], layout: str = "ind", seed: int = DEMO_SEED0, cup: int = 0,
              teapot: int = 0, images: tuple = (), redo_every: int = 0) -> Path:
    """The folder of a recording in ``cache`` (``images``: the (height, width) of its camera
    frames; ``redo_every``: every that many-th demonstration shows a redo)."""
    objects = "" if (cup, teapot) == (0, 0) else f"-c{cup}p{teapot}"
    frames = f"-img{images[0]}x{images[1]}" if images else ""
    redo = f"-redo{redo_every}" if redo_every else ""
    return Path(cache) / "demos" / f"{_tag(tasks)}-{layout}{objects}{frames}{redo}-s{seed}"


def ensure_demos(cache, tasks: Sequence[str], demos: int, layout: str = "ind", seed: int = DEMO_SEED0,
                 cup: int = 0, teapot: int = 0, progress: bool = True, reuse_stale: bool = False,
                 images: tuple = (), redo_every: int = 0) -> Path:
    """A dataset of ``demos`` successful scripted episodes of ``tasks`` (recorded once), with the
    front and wrist cameras' frames at ``images`` = (height, width) where given, and every
    ``redo_every``-th demonstration a redo (``afford collect --redo-every``)."""
    from afford.data.record import record_sim_demonstrations
    from afford.data.storage import read_episodes_meta
    from afford.sim import TeaWorld

    images = tuple(images or ())
    out = demos_dir(cache, tasks, layout, seed, cup, teapot, images, redo_every)
    # Two benches sharing a cache may ask for the same recording: the second waits for the
    # first to finish it, then finds it complete (the lock dies with a killed recorder).
    with _cache_lock(out):
        stamp_path = demos_stamp_path(out)
        stamp = read_stamp(stamp_path)
        if out.exists() and not reuse_stale and provenance.is_stale(stamp, "recording"):
            _set_aside(out, stamp)
            if stamp_path.exists():
                _set_aside(stamp_path, stamp)
            stamp = None
        # Complete already: answer at once (the dataset writer's lock is for recording only)
        rows = read_episodes_meta(out)
        if sum(bool(r["success"]) for r in rows if list(r.get("afford/tasks", r["tasks"])) == list(tasks)) >= demos:
            return out
        if stamp is None or not rows:  # a fresh recording (one that resumes keeps the stamp it began with)
            write_stamp(stamp_path, provenance.stamp("recording", tasks=list(tasks), layout=layout, seed=seed,
                                                     **({"images": list(images)} if images else {}),
                                                     **({"redo_every": redo_every} if redo_every else {})))
        env = TeaWorld(layout=layout, cup=cup, teapot=teapot, **({"image_size": images} if images else {}))
        record_sim_demonstrations(out, env, tasks, demos, seed=seed, layout=layout, progress=progress,
                                  images=bool(images), redo_every=redo_every)
        return out


@dataclass(frozen=True)
class PolicyRecipe:
    task: str
    representation: str
    demos: int
    preset: str | None = None  # None: the sub-task's own (``default_preset``)
    epochs: int | None = None
    seed: int = 0
    noise_copies: int = NOISE_COPIES
    overrides: tuple = ()  # extra TrainConfig fields as (name, value) pairs, e.g. tiny test networks;
    # "data.<field>" names a data-recipe field, e.g. ("data.obs_horizon", 3)
    data_tag: str = ""  # names the recording when it is not the default one (object variants)

    def __post_init__(self):
        if self.preset is None:  # the folder names the preset it resolves to
            object.__setattr__(self, "preset", default_preset(self.task, self.representation))

    @property
    def train_epochs(self) -> int:
        """The epochs it trains for: its own, else its preset's scaled by its sub-task
        (``SubTask.epochs_scale``: T4 trains twice the preset's)."""
        return int(self.epochs) if self.epochs else subtask_epochs(self.task, get_preset(self.preset).epochs)

    @property
    def name(self) -> str:
        # the epochs show wherever they are not the preset's: a sub-task's own scale names
        # its folder too, so a policy trained for the preset's epochs is never taken for it
        trains = self.train_epochs
        shown = self.epochs or (trains if trains != get_preset(self.preset).epochs else None)
        epochs = f"-e{shown}" if shown else ""
        noise = f"-n{self.noise_copies}" if self.noise_copies != NOISE_COPIES else ""
        extra = "".join(f"-{k}{_short(v)}" for k, v in self.overrides)
        data = f"-{self.data_tag}" if self.data_tag else ""
        return (f"{self.task}-{self.representation}-{self.demos}demos{data}-{self.preset}{epochs}{noise}"
                f"{extra}-s{self.seed}")


def default_preset(task: str | None, representation: str) -> str:
    """The preset a sub-policy trains with where none is named: the image preset for an
    image-based one, else its sub-task's own (``SubTask.preset``: T1's is ``cpu``), else
    the default (``fast``)."""
    from afford.frames import IMAGE_REPRESENTATIONS

    if representation in IMAGE_REPRESENTATIONS:
        return IMAGE_PRESET
    return subtask_preset(task, DEFAULT_PRESET)


def preset_label(preset: str | None, tasks: Sequence[str] | None = None) -> str:
    """``preset``, or for None the presets ``tasks`` (all sub-tasks where not given) train
    with by default, for reports: ``"fast (T1: cpu)"``."""
    if preset is not None:
        return preset
    from afford.sim.subtasks import SUBTASK_PRESETS

    own = [f"{t}: {SUBTASK_PRESETS[t]}" for t in (tasks or SUBTASK_PRESETS) if t in SUBTASK_PRESETS]
    return DEFAULT_PRESET + (f" ({', '.join(own)})" if own else "")


def _short(value) -> str:
    if isinstance(value, (tuple, list)):
        return "x".join(str(v) for v in value)
    return str(value)


def ensure_policy(cache, data_dir, recipe: PolicyRecipe, progress: bool = True,
                  reuse_stale: bool = False) -> Path:
    """Train (or finish training) the sub-policy of ``recipe`` on ``data_dir``; returns its folder.

    ``<folder>/provenance.json`` stamps the training code and the recording it learnt
    from; a folder stamped by other training code, or trained on other windows than the
    recording gives now (it was recorded again, by changed demonstrators), is set aside
    and trained afresh unless ``reuse_stale``."""
    from afford.data import load_training_windows
    from afford.policy.checkpoint import CheckpointError, read_config, resolve_checkpoint
    from afford.policy.train import train_on_windows

    out = Path(cache) / "policies" / recipe.name
    config = recipe_config(recipe)
    # A recording may hold more episodes than this recipe asks for (sample-efficiency sweeps
    # extend one recording): train on its first ``demos`` episodes.
    windows = load_training_windows(data_dir, representation=recipe.representation, task=recipe.task,
                                    recipe=config.data, seed=recipe.seed, episodes=recipe.demos,
                                    cameras=config.vision.cameras if config.vision else ())
    # Two benches sharing a cache may ask for the same policy: the second waits for the
    # first to finish, then finds it complete (the lock dies with a killed trainer).
    with _cache_lock(out):
        stamp = read_stamp(out / "provenance.json")
        if out.exists() and not reuse_stale and provenance.is_stale(stamp, "training"):
            _set_aside(out, stamp)
        try:
            saved = read_config(resolve_checkpoint(out))
        except CheckpointError:
            saved = {}
        if saved and not reuse_stale and saved.get("data_hash") != windows.data_hash:
            _set_aside(out, stamp)
        elif saved.get("complete"):
            return out
        resume = (out / "checkpoint").exists() or (out / "checkpoint.old").exists()
        if not resume or not (out / "provenance.json").exists():
            write_stamp(out / "provenance.json",
                        provenance.stamp("training", recipe=recipe.name,
                                         recording=read_stamp(demos_stamp_path(Path(data_dir)))))
        train_on_windows(windows, config, out, seed=recipe.seed, resume=resume,
                         progress=progress, cpu=True, extra={"demos": recipe.demos})
    return out


def recipe_config(recipe: PolicyRecipe):
    """The TrainConfig ``recipe`` trains with: its preset, epochs (``train_epochs``) and
    overrides, and its sub-task's data recipe with its noisy copies."""
    from dataclasses import replace

    config = replace(get_preset(recipe.preset), epochs=recipe.train_epochs)
    # Overrides name TrainConfig fields, data-recipe fields as "data.<field>" and the
    # noise schedule's as "scheduler.<field>".
    data = {k[len("data."):]: v for k, v in recipe.overrides if k.startswith("data.")}
    schedule = {k[len("scheduler."):]: v for k, v in recipe.overrides if k.startswith("scheduler.")}
    train = {k: v for k, v in recipe.overrides if not k.startswith(("data.", "scheduler."))}
    if schedule:
        train["scheduler"] = replace(config.scheduler, **schedule)
    if train:
        config = replace(config, **train)
    return config.replace(data={**subtask_data(recipe.task), "noise_copies": recipe.noise_copies, **data})


@contextmanager
def _cache_lock(folder: Path):
    """An exclusive ``flock`` beside a cached recording or policy ``folder`` (not inside: a
    stale folder is set aside)."""
    folder.parent.mkdir(parents=True, exist_ok=True)
    with open(folder.with_name(folder.name + ".lock"), "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
