"""``afford bench <name>``: the command line of the experiments.

Every experiment is a function over a typed config (``afford.bench.table1.run(Table1Config)``,
docs/bench.md); this module only parses argv into those configs and prints the results
files they write. :data:`BENCHES` names, per sub-command, the experiment's module, its
own arguments and how they become its config; the options every cell-running experiment
shares become one :class:`afford.bench.common.Settings`. Add an experiment by writing its
module (``NAME``, ``HELP``, a frozen config, ``run(config)``) and one line here.

The micro-benchmark of the policy's size and speed is ``benchmarks/policy_speed.py``, beside
the other speed measurements.
"""

from __future__ import annotations

import argparse
import importlib
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from afford.cli.args import add_allow_dirty, add_preset
from afford.errors import InputError


@dataclass(frozen=True)
class Bench:
    module: str  # the experiment: NAME, HELP, its docstring (the --help text), a config and run(config)
    arguments: Callable[[argparse.ArgumentParser], None]  # adds its own arguments
    config: Callable[[argparse.Namespace], object]  # the parsed arguments as its config
    show_files: bool = True  # print the files run(config) wrote (report says what it did itself)


# --- parsing helpers ---------------------------------------------------------------------


def split_list(value: str, what: str = "value") -> list[str]:
    """``"a, b,c"`` as ``["a", "b", "c"]``; an empty list is refused."""
    items = [v.strip() for v in value.split(",") if v.strip()]
    if not items:
        raise InputError(f"empty {what} list")
    return items


def numbers(value: str, flag: str, cast=int, empty_ok: bool = False, example: str = "") -> list:
    """A comma-separated list of whole numbers >= 1 (``cast=int``) or numbers >= 0 (``float``);
    with ``empty_ok``, an empty string is the empty list."""
    if empty_ok and not value.strip():
        return []
    kind, floor, bound = ("whole numbers", 1, "at least 1") if cast is int else ("numbers", 0, ">= 0")
    try:
        out = [cast(v) for v in split_list(value, what=flag)]
    except ValueError as exc:
        like = f" like {example}" if example else " separated by commas"
        raise InputError(f"{flag} wants {kind}{like} (got {value!r})") from exc
    if min(out) < floor:
        raise InputError(f"{flag} must be {bound} (got {value!r})")
    return out


def training_seeds(value: str) -> tuple[int, ...]:
    try:
        seeds = tuple(dict.fromkeys(int(s) for s in split_list(value, what="training seed")))
    except ValueError as exc:
        raise InputError(f"--seeds wants whole numbers like 0,1,2 (got {value!r})") from exc
    if min(seeds) < 0:
        raise InputError(f"--seeds must be 0 or more (got {value!r})")
    return seeds


def widths(value: str) -> tuple[tuple[int, ...], ...]:
    """``"32x64,128x256"``: U-Net widths, levels joined by x."""
    if not value.strip():
        return ()
    try:
        out = tuple(tuple(int(d) for d in w.split("x")) for w in split_list(value, what="width"))
    except ValueError as exc:
        raise InputError(f"--widths wants levels joined by x, e.g. 64x128 (got {value!r})") from exc
    if any(d < 1 for w in out for d in w):
        raise InputError(f"--widths must be positive (got {value!r})")
    return out


def parse_variants(text: str, count: int, what: str) -> list[int]:
    """``"1-3,7"``: object variants, ranges or single numbers, each in 0..count-1."""
    out = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        lo, _, hi = part.partition("-")
        try:
            rng = range(int(lo), int(hi or lo) + 1)
        except ValueError as exc:
            raise InputError(f"bad {what} variant list {text!r}") from exc
        out += list(rng)
    bad = [v for v in out if not 0 <= v < count]
    if bad or not out:
        raise InputError(f"{what} variants must be in 0..{count - 1}, got {text!r}")
    return out


def one(value: str, flag: str) -> str:
    """The one name of ``value`` (``--repr oriented``); a list is refused."""
    first, *more = split_list(value, what=flag)
    if more:
        raise InputError(f"{flag} takes one representation (got {value!r}); run the bench once for each")
    return first


def _unit_interval(value: str) -> float:
    try:
        x = float(value)
    except ValueError:
        x = float("nan")
    if not 0.0 < x < 1.0:
        raise argparse.ArgumentTypeError(f"must be a number between 0 and 1, got {value!r}")
    return x


# --- what the cell-running experiments share ------------------------------------------------


def add_common_arguments(p, episodes: int = 20, out: str | None = None, train_seed: bool = True) -> None:
    """The options every cell-running experiment takes; ``train_seed=False`` for one that
    chooses its own training seeds (``--seeds``)."""
    from afford.bench.common import Settings
    from afford.compose.spec import ON_JUMP

    d = Settings()
    out = out or d.out
    p.add_argument("--episodes", type=int, default=episodes, help=f"evaluation episodes per cell (default {episodes})")
    p.add_argument("--cache", default=d.cache,
                   help=f"recordings, policies and finished cells; rerunning resumes (default {d.cache})")
    p.add_argument("--out", default=out, help=f"folder for <name>.md/.csv/.png (default {out})")
    p.add_argument("--workers", type=int, default=None, help="parallel processes (default: all cores)")
    p.add_argument("--epochs", type=int, default=None, help="override the training preset's epochs")
    add_preset(p)
    if train_seed:
        p.add_argument("--train-seed", type=int, default=d.train_seed,
                       help="seed of every sub-policy's training: initial weights, batches, noisy copies "
                            f"(default {d.train_seed}); another seed trains and evaluates every cell again")
    p.add_argument("--noise-copies", type=int, default=d.noise_copies,
                   help=f"noisy copies of every training window (default {d.noise_copies}, as the authors)")
    p.add_argument("--on-jump", choices=ON_JUMP, default=d.on_jump,
                   help="what the safety filter does with a target beyond max_step/max_turn: clamp it "
                        "(move at most max_step toward it, like an impedance controller; default, as "
                        "afford run) or refuse it (hold and re-plan)")
    p.add_argument("--threshold", type=_unit_interval, default=None,
                   help="progress threshold that switches every sub-task (default: each sub-task's own, "
                        "afford.sim.SUBTASKS)")
    add_allow_dirty(p)
    p.add_argument("--reuse-stale", action="store_true",
                   help="reuse cached cells, policies and recordings made by other code than today's "
                        "(the results file says how many); default: make them again")


def settings(args, **fixed):
    """The shared options as Settings; ``fixed`` adds fields no option sets (the paper's seeds)."""
    from afford.bench.common import Settings

    return Settings(episodes=args.episodes, cache=args.cache, out=args.out, workers=args.workers,
                    preset=args.preset, epochs=args.epochs, noise_copies=args.noise_copies, on_jump=args.on_jump,
                    threshold=args.threshold, allow_dirty=args.allow_dirty, reuse_stale=args.reuse_stale,
                    **({"train_seed": args.train_seed} if "train_seed" in args else {}), **fixed)


def _demos(p, what: str = "demonstrations per sub-task") -> None:
    p.add_argument("--demos", type=int, default=10, help=f"{what} (default 10)")


def _repr(p) -> None:
    p.add_argument("--repr", default="oriented", help="representation (default oriented)")


# --- one parser and one config per experiment ---------------------------------------------


def _table1_args(p):
    from afford.bench.table1 import DEFAULT_REPRS, DEFAULT_TASKS

    tasks, reprs = ",".join(DEFAULT_TASKS), ",".join(DEFAULT_REPRS)
    p.add_argument("--tasks", default=tasks, help=f"rows (default {tasks})")
    p.add_argument("--reprs", default=reprs, help=f"representations (default {reprs})")
    _demos(p)
    p.add_argument("--layouts", default="ind,ood", help="layouts (default ind,ood)")
    add_common_arguments(p)


def _table1(args):
    from afford.bench.table1 import Table1Config

    return Table1Config(tuple(split_list(args.tasks, "task")), tuple(split_list(args.reprs, "representation")),
                        args.demos, tuple(split_list(args.layouts, "layout")), settings(args))


def _seeds_args(p):
    from afford.bench.seeds import DEFAULT_TASKS

    tasks = ",".join(DEFAULT_TASKS)
    p.add_argument("--tasks", default=tasks, help=f"rows (default {tasks})")
    _repr(p)
    p.add_argument("--seeds", default="0,1,2",
                   help="training seeds (default 0,1,2; seed 0 is what every other bench trains unless told --train-seed)")
    _demos(p)
    p.add_argument("--layouts", default="ind,ood", help="layouts (default ind,ood)")
    add_common_arguments(p, train_seed=False)


def _seeds(args):
    from afford.bench.seeds import SeedsConfig

    return SeedsConfig(tuple(split_list(args.tasks, "task")), one(args.repr, "--repr"), training_seeds(args.seeds),
                       args.demos, tuple(split_list(args.layouts, "layout")), settings(args))


def _demo_sweep(p, epochs: str) -> None:
    """The row, layouts and training budget of a sweep over demonstration counts."""
    p.add_argument("--task", default="cup_rearrangement", help="task row (default cup_rearrangement)")
    p.add_argument("--layouts", default="ind,ood", help="evaluation layouts (default ind,ood)")
    p.add_argument("--budget", choices=("steps", "epochs"), default="steps",
                   help="steps: every count trains for the same number of optimiser steps (default); "
                        f"epochs: every count trains for {epochs}")


def _sample_efficiency_args(p):
    p.add_argument("--demos", default="10,20,30,50", help="demonstration counts (default 10,20,30,50)")
    p.add_argument("--reprs", default="oriented,affordance", help="representations (default oriented,affordance)")
    _demo_sweep(p, "the preset's epochs")
    add_common_arguments(p)


def _sample_efficiency(args):
    from afford.bench.sample_efficiency import SampleEfficiencyConfig

    counts = numbers(args.demos, "--demos", example="10,20,30,50")
    return SampleEfficiencyConfig(tuple(counts), tuple(split_list(args.reprs, "representation")),
                                  split_list(args.task, "task")[0], tuple(split_list(args.layouts, "layout")),
                                  args.budget, settings(args))


def _image_baseline_args(p):
    p.add_argument("--demos", default="10,30,100",
                   help="the image-based policy's demonstration counts (default 10,30,100; the paper's point is 300)")
    p.add_argument("--image-preset", default="image",
                   help="the image-based policy's preset: image (a small CNN per camera, for a CPU; default) "
                        "or image_resnet (ResNet-18 encoders, for a GPU); --preset trains the oriented policy")
    p.add_argument("--oriented-demos", type=int, default=10,
                   help="demonstrations of the oriented policy it is measured against (default 10, as the paper)")
    _demo_sweep(p, "the image preset's epochs")
    add_common_arguments(p)


def _image_baseline(args):
    from afford.bench.image_baseline import ImageBaselineConfig

    counts = numbers(args.demos, "--demos", example="10,30,100")
    return ImageBaselineConfig(tuple(counts), split_list(args.task, "task")[0],
                               tuple(split_list(args.layouts, "layout")), args.image_preset, args.oriented_demos,
                               args.budget, settings(args))


def _failure_modes_args(p):
    p.add_argument("--reprs", default="oriented,affordance", help="representations (default oriented,affordance)")
    p.add_argument("--layouts", default="ind,ood", help="layouts pooled together (default ind,ood)")
    _demos(p)
    add_common_arguments(p)


def _failure_modes(args):
    from afford.bench.failure_modes import FailureModesConfig

    return FailureModesConfig(tuple(split_list(args.reprs, "representation")),
                              tuple(split_list(args.layouts, "layout")), args.demos, settings(args))


def _frame_variant_args(p):
    p.add_argument("--tasks", default="cup_rearrangement,utilise_teapot",
                   help="rows (default cup_rearrangement,utilise_teapot)")
    _demos(p)
    add_common_arguments(p)


def _frame_variant(args):
    from afford.bench.frame_variant import FrameVariantConfig

    return FrameVariantConfig(tuple(split_list(args.tasks, "task")), args.demos, settings(args))


def _intra_category_args(p):
    from afford.sim.catalog import LAYOUTS

    p.add_argument("--cups", default="1-10", help="unseen cup variants, a range or list (default 1-10)")
    p.add_argument("--teapots", default="1-3", help="unseen teapot variants (default 1-3)")
    _repr(p)
    p.add_argument("--layout", default="ind", choices=LAYOUTS, help="layout (default ind)")
    _demos(p)
    add_common_arguments(p, episodes=5)


def _intra_category(args):
    from afford.bench.intra_category import IntraCategoryConfig
    from afford.sim.objects import CUP_VARIANTS, TEAPOT_VARIANTS

    return IntraCategoryConfig(tuple(parse_variants(args.cups, CUP_VARIANTS, "cup")),
                               tuple(parse_variants(args.teapots, TEAPOT_VARIANTS, "teapot")),
                               args.repr, args.layout, args.demos, settings(args))


def _start_states_args(p):
    from afford.bench.start_states import DEFAULT_REPRS
    from afford.sim.catalog import LAYOUTS

    reprs, layouts = ",".join(DEFAULT_REPRS), ",".join(LAYOUTS)
    p.add_argument("--task", default="T1", help="sub-task whose start states are compared (default T1)")
    p.add_argument("--reprs", default=reprs, help=f"representations (default {reprs})")
    p.add_argument("--layouts", default=layouts, help=f"evaluation layouts (default {layouts})")
    _demos(p, "demonstration starts to compare with")
    p.add_argument("--episodes", type=int, default=20, help="evaluation starts per layout (default 20)")
    p.add_argument("--out", default="results", help="folder for start_states.md/.csv (default results)")
    add_allow_dirty(p)


def _start_states(args):
    from afford.bench.start_states import StartStatesConfig

    return StartStatesConfig(args.task, tuple(split_list(args.reprs, "representation")),
                             tuple(split_list(args.layouts, "layout")), args.demos, args.episodes, args.out,
                             args.allow_dirty)


def _disturbance_args(p):
    from afford.bench.engine.hooks import SHIFT_FRAMES, TARGETS

    def defaults(field, fmt):
        return ", ".join(f"{k} {fmt(getattr(s, field))}" for k, s in TARGETS.items())

    p.add_argument("--subtask", choices=tuple(TARGETS), default="T1",
                   help="the sub-task disturbed: T1 (rotate and grasp: the cup is turned back to its "
                        "starting yaw part-way through the turn) or T2 (the saucer is moved while the "
                        "held cup is carried to it); default T1")
    _repr(p)
    _demos(p)
    p.add_argument("--at", type=float, default=None,
                   help="seconds after the hand let go of the cup (T1) or into the sub-task (T2) when the "
                        f"object is moved (default {defaults('at_s', str)})")
    p.add_argument("--shift", default=None,
                   help="how far the object is pushed, 'dx,dy' in centimetres, in --shift-frame (default "
                        + defaults("shift", lambda v: ",".join(f"{x * 100:g}" for x in v)) + ")")
    p.add_argument("--shift-frame", choices=SHIFT_FRAMES, default=None,
                   help="frame of --shift: world, or approach (x away from the gripper, y to its left); "
                        f"default {defaults('frame', str)}")
    p.add_argument("--turn", type=float, default=None,
                   help="how far the object is turned, degrees (default: T1 turns the cup back by what "
                        "it was turned since T1 began, T2 does not turn the saucer)")
    p.add_argument("--time-limit", type=float, default=None,
                   help="seconds the disturbed sub-task may run, in both the disturbed and the undisturbed "
                        "cell (default: its spec's, 30 s for T1 and 20 s for T2; a redo after the "
                        "disturbance takes longer than one attempt: benchmarks/demonstrator_recovery.py)")
    p.add_argument("--redo-every", type=int, default=0, metavar="K",
                   help="every K-th demonstration of the disturbed sub-task shows a redo, as "
                        "`afford collect --redo-every` records it (T1; default 0: none)")
    add_common_arguments(p)


def disturbance_from_args(args):
    """The sub-task's default push with the given options applied."""
    from afford.bench.engine.hooks import Disturbance

    shift = None
    if args.shift is not None:
        try:
            dx, dy = (float(v) / 100 for v in args.shift.split(","))
        except ValueError as exc:
            raise InputError(f"--shift must be 'dx,dy' in centimetres, got {args.shift!r}") from exc
        shift = (dx, dy)
    if args.at is not None and not args.at >= 0:
        raise InputError(f"--at must be >= 0 seconds, got {args.at}")
    turn = None if args.turn is None else math.radians(args.turn)
    undo = None if args.turn is None else False  # an explicit turn replaces T1's undo
    return Disturbance.default(args.subtask, at_s=args.at, shift=shift, turn_rad=turn, frame=args.shift_frame,
                               undo=undo)


def _disturbance(args):
    from afford.bench.disturbance import DisturbanceConfig

    return DisturbanceConfig(disturbance_from_args(args), args.repr, args.demos, settings(args),
                             time_limit=args.time_limit, redo_every=args.redo_every)


def _moving_base_args(p):
    from afford.sim.catalog import LAYOUTS

    _repr(p)
    _demos(p)
    p.add_argument("--layout", default="ind", choices=LAYOUTS, help="layout (default ind)")
    add_common_arguments(p)


def _moving_base(args):
    from afford.bench.moving_base import MovingBaseConfig

    return MovingBaseConfig(args.repr, args.demos, args.layout, settings=settings(args))


def _perception_args(p):
    _repr(p)
    _demos(p)
    p.add_argument("--layouts", default="ind,ood", help="layouts (default ind,ood)")
    add_common_arguments(p)


def _perception(args):
    from afford.bench.perception import PerceptionConfig

    return PerceptionConfig(args.repr, args.demos, tuple(split_list(args.layouts, "layout")), settings(args))


def _recipe_args(p):
    p.add_argument("--tasks", default="T1,T3,T6,T7", help="sub-tasks, comma-separated (default T1,T3,T6,T7)")
    _repr(p)
    _demos(p)
    p.add_argument("--layouts", default="ind,ood", help="evaluation layouts (default ind,ood)")
    p.add_argument("--presets", default="fast,cpu",
                   help="training presets side by side, comma-separated (default fast,cpu: the new "
                        "recipe and the one it replaced); --preset is ignored here")
    p.add_argument("--budgets", default="30,60,90,120",
                   help="training epochs to try with every preset (default 30,60,90,120)")
    p.add_argument("--widths", default="",
                   help="U-Net widths to try around the first preset, levels joined by x (e.g. 32x64,128x256)")
    p.add_argument("--obs-horizons", default="", help="observation histories to try around the first preset (e.g. 3)")
    p.add_argument("--executes", default="",
                   help="executed steps per 16-step chunk to try around the first preset (e.g. 14)")
    p.add_argument("--margins", default="",
                   help="normaliser position margins to try around the first preset, share of the span per side "
                        "(e.g. 0.5)")
    add_common_arguments(p)


def _recipe(args):
    from afford.bench.recipe import RecipeConfig

    return RecipeConfig(
        tasks=tuple(split_list(args.tasks, "sub-task")), repr=split_list(args.repr, "representation")[0],
        demos=args.demos, layouts=tuple(split_list(args.layouts, "layout")),
        presets=tuple(split_list(args.presets, "preset")), budgets=tuple(numbers(args.budgets, "--budgets")),
        widths=widths(args.widths), obs_horizons=tuple(numbers(args.obs_horizons, "--obs-horizons", empty_ok=True)),
        executes=tuple(numbers(args.executes, "--executes", empty_ok=True)),
        margins=tuple(numbers(args.margins, "--margins", float, empty_ok=True)), settings=settings(args))


def _paper_args(p):
    from afford.bench.paper import DEFAULT_PARTS, PARTS, PaperConfig

    d = PaperConfig()
    p.add_argument("--parts", default=",".join(DEFAULT_PARTS),
                   help=f"parts to run, from {','.join(PARTS)} (default {','.join(DEFAULT_PARTS)})")
    p.add_argument("--tasks", default=",".join(d.tasks), help="Table 1's and the robustness sets' rows (default all)")
    p.add_argument("--reprs", default=",".join(d.reprs), help=f"Table 1's frames (default {','.join(d.reprs)})")
    p.add_argument("--robustness-reprs", default=None,
                   help="frames on the robustness sets (default: --reprs, Table 1's frames)")
    p.add_argument("--seeds", default="0,1,2", help="training seeds of the oriented base rows (default 0,1,2); every other part trains "
                        "with --train-seed")
    p.add_argument("--sample-demos", default="10,20,30,50",
                   help="sample efficiency's demonstration counts (default 10,20,30,50)")
    _demos(p)
    p.add_argument("--dry-run", action="store_true", help="print the plan and its time estimate, run nothing")
    p.add_argument("--timings-from", default="",
                   help="more bench caches, comma-separated, whose checkpoints and cells time the estimate "
                        "(the --cache is always read)")
    add_common_arguments(p, out="results/paper")


def _paper(args):
    from afford.bench.engine.seed_ranges import REPORT_SEED0
    from afford.bench.paper import PaperConfig

    return PaperConfig(parts=tuple(split_list(args.parts, "part")), tasks=tuple(split_list(args.tasks, "task")),
                       reprs=tuple(split_list(args.reprs, "representation")),
                       robustness_reprs=tuple(split_list(args.robustness_reprs or args.reprs, "representation")),
                       seeds=training_seeds(args.seeds),
                       sample_demos=tuple(numbers(args.sample_demos, "--sample-demos", example="10,20,30,50")),
                       demos=args.demos, settings=settings(args, seed0=REPORT_SEED0), dry_run=args.dry_run,
                       timings_from=tuple(split_list(args.timings_from, "cache")) if args.timings_from.strip()
                       else ())


def _report_args(p):
    from afford.bench.report import DEFAULT_DOCUMENTS

    p.add_argument("--check", action="store_true",
                   help="change nothing; fail (exit 2) naming each block that differs from results/")
    p.add_argument("--documents", default=",".join(DEFAULT_DOCUMENTS),
                   help=f"documents to render, relative to --root (default {','.join(DEFAULT_DOCUMENTS)})")
    p.add_argument("--root", default=".", help="the checkout holding them and results/ (default .)")


def _report(args):
    from afford.bench.report import ReportConfig

    return ReportConfig(args.root, tuple(split_list(args.documents, "document")), args.check)


# One line per experiment, in the order they appear in --help.
BENCHES = [
    Bench("afford.bench.paper", _paper_args, _paper),
    Bench("afford.bench.report", _report_args, _report, show_files=False),
    Bench("afford.bench.table1", _table1_args, _table1),
    Bench("afford.bench.seeds", _seeds_args, _seeds),
    Bench("afford.bench.sample_efficiency", _sample_efficiency_args, _sample_efficiency),
    Bench("afford.bench.image_baseline", _image_baseline_args, _image_baseline),
    Bench("afford.bench.failure_modes", _failure_modes_args, _failure_modes),
    Bench("afford.bench.frame_variant", _frame_variant_args, _frame_variant),
    Bench("afford.bench.intra_category", _intra_category_args, _intra_category),
    Bench("afford.bench.start_states", _start_states_args, _start_states),
    Bench("afford.bench.disturbance", _disturbance_args, _disturbance),
    Bench("afford.bench.moving_base", _moving_base_args, _moving_base),
    Bench("afford.bench.perception", _perception_args, _perception),
    Bench("afford.bench.recipe", _recipe_args, _recipe),
]


def register(subparsers) -> None:
    p = subparsers.add_parser("bench", help="run an experiment (the paper's tables and figures, and ours)",
                              description="Run an experiment; the policy's speed is benchmarks/policy_speed.py.")
    sub = p.add_subparsers(dest="bench_command", metavar="BENCH", required=True)
    for bench in BENCHES:
        module = importlib.import_module(bench.module)
        b = sub.add_parser(module.NAME, help=module.HELP, description=module.__doc__ or module.HELP,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        bench.arguments(b)
        b.set_defaults(func=_guarded(bench), bench=bench)


def parse_config(argv: list[str]):
    """The config that ``afford bench ARGV`` runs (``["table1", "--tasks", "T1"]``), without
    running it: what the command line makes of its words."""
    parser = argparse.ArgumentParser(prog="afford")
    register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["bench", *argv])
    check_counts(args)
    return args.bench.config(args)


# Counts every bench that has them must get at least this; checked before any work starts.
AT_LEAST = {"episodes": 1, "demos": 1, "workers": 1, "epochs": 1, "noise_copies": 0}


def check_counts(args) -> None:
    """Refuse a count below its minimum (``--episodes 0``) or an output folder that is a
    file, as an InputError."""
    from afford.cli.args import output_dir

    for flag in ("cache", "out"):
        if isinstance(getattr(args, flag, None), str):
            output_dir(getattr(args, flag), f"--{flag}")
    for name, low in AT_LEAST.items():
        value = getattr(args, name, None)
        if isinstance(value, int) and value < low:
            raise InputError(f"--{name.replace('_', '-')} must be >= {low}, got {value}")


def _guarded(bench: Bench):
    """Bad counts are refused up front, then the arguments become the experiment's config
    (whose checks raise InputError, which ``afford`` prints as one line, exit 2), then the
    experiment runs and its results files are printed. Any other exception is a bug and
    keeps its traceback."""

    def run(args) -> int:
        check_counts(args)
        config = bench.config(args)
        written = importlib.import_module(bench.module).run(config)
        if not bench.show_files:
            return 0
        for path in written if isinstance(written, tuple) else (written,):
            print(Path(path).read_text())
        return 0

    return run
