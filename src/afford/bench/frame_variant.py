"""``afford bench frame-variant``: the paper's oriented frame vs the gravity-aligned one.

The paper turns the affordance frame by the minimal rotation toward the tool
(Algorithm 1); the authors' released code turns it about the world vertical
only. Same demonstrations, same seeds, both on ind and ood layouts.
"""

from __future__ import annotations

NAME = "frame-variant"
HELP = "paper (minimal rotation) vs gravity-aligned oriented frame"


def add_arguments(p) -> None:
    from afford.bench.common import add_common_arguments

    p.add_argument("--tasks", default="cup_rearrangement,utilise_teapot",
                   help="rows (default cup_rearrangement,utilise_teapot)")
    p.add_argument("--demos", type=int, default=10, help="demonstrations per sub-task (default 10)")
    add_common_arguments(p)


def run(args) -> int:
    from afford.bench.common import TASK_GROUPS, split_list
    from afford.bench.table1 import representation_table

    path = representation_table(
        args, NAME.replace("-", "_"), "Oriented frame variants: minimal rotation vs gravity-aligned",
        tasks=split_list(args.tasks, TASK_GROUPS, "task"), reprs=("oriented_paper", "oriented"),
        layouts=("ind", "ood"), paper=None,
        note="Not in the paper: its text uses the minimal rotation, its released code the yaw-only turn.")
    print(path.read_text())
    return 0
