"""``afford record``: teleoperated demonstrations into an afford dataset."""

from __future__ import annotations

import argparse
import sys

from afford.cli.args import seed_int


def register(subparsers) -> None:
    from afford.teleop.devices import KEYBOARD_HELP

    p = subparsers.add_parser(
        "record", help="record teleoperated demonstrations (keyboard or SpaceMouse) on the simulator or a Franka",
        description=(
            "Drive the simulator or a Franka arm with the keyboard or a SpaceMouse and write each "
            "kept episode into DIR exactly as `afford collect` does (appending to an existing "
            "dataset). Mark the end of each sub-task with `n`. In the simulator a sub-task is "
            "kept only if the simulator judges it a success; on the arm, finishing keeps it.\n\n"
            + KEYBOARD_HELP
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--robot", default="sim", help="sim (default) or franka:HOST")
    p.add_argument("--robot-config", default=None, help="Franka config TOML (with --robot franka:HOST)")
    p.add_argument("--teleop", default="keyboard", choices=["keyboard", "spacemouse"],
                   help="input device (default keyboard)")
    p.add_argument("--task", required=True,
                   help="sub-task(s) in order, comma-separated: simulator names (T1,T2) or "
                        "NAME:AFFORDANCE:TOOL for other sub-tasks on the arm")
    p.add_argument("--out", required=True, help="dataset directory (created, or appended to)")
    p.add_argument("--episodes", type=int, default=1, help="episodes to keep (default 1)")
    p.add_argument("--layout", default="ind", help="simulator layout (default ind)")
    p.add_argument("--seed", type=seed_int, default=0, help="simulator seed of the first episode")
    p.add_argument("--max-steps", type=int, default=3000, help="ticks per episode at most (default 3000)")
    p.add_argument("--step", type=float, default=0.01, help="metres per key press (default 0.01)")
    p.add_argument("--turn", type=float, default=0.05, help="radians per key press (default 0.05)")
    p.add_argument("--speed", type=float, default=0.1, help="SpaceMouse full-scale speed, m/s (default 0.1)")
    p.add_argument("--no-realtime", action="store_true",
                   help="in the simulator, step as fast as it can instead of in real time (input typed "
                        "ahead from a file, a script)")
    p.add_argument("--keep-failed", action="store_true",
                   help="also keep simulator episodes that the success predicates reject")
    p.add_argument("--view", nargs="?", const="spawn", default=None, metavar="RRD",
                   help="stream the frames to the rerun viewer, or save them to RRD")
    p.set_defaults(func=_run)


def parse_tasks(value: str) -> tuple[list[str], dict]:
    from afford.sim import SUBTASKS

    names, specs = [], {}
    for item in [v.strip() for v in value.split(",") if v.strip()]:
        parts = item.split(":")
        if len(parts) == 3 and all(parts):
            name, aff, tool = parts
        elif len(parts) == 1 and item in SUBTASKS:
            name, aff, tool = item, SUBTASKS[item].affordance, SUBTASKS[item].tool
            specs[name] = {"instruction": SUBTASKS[item].instruction}
        else:
            raise ValueError(f"--task item {item!r} is neither a simulator sub-task {sorted(SUBTASKS)} "
                             f"nor NAME:AFFORDANCE:TOOL")
        if name in names:
            raise ValueError(f"--task names {name!r} twice")
        names.append(name)
        specs[name] = {"affordance": aff, "tool": tool, **specs.get(name, {})}
    if not names:
        raise ValueError(f"empty --task {value!r}")
    return names, specs


def _run(args) -> int:
    from afford.robots.franka import parse_robot_arg
    from afford.teleop.devices import KEYBOARD_HELP, KeyboardTeleop, SpaceMouseTeleop
    from afford.teleop.recorder import record_teleop_episodes

    def fail(msg, code=2):
        print(f"afford record: {msg}", file=sys.stderr)
        return code

    if args.episodes < 1 or args.max_steps < 1:
        return fail(f"--episodes and --max-steps must be >= 1, got {args.episodes} and {args.max_steps}")
    for flag, value in (("--step", args.step), ("--turn", args.turn), ("--speed", args.speed)):
        if not value > 0 or value != value or value == float("inf"):
            return fail(f"{flag} must be a positive number, got {value}")
    try:
        tasks, specs = parse_tasks(args.task)
        kind, _host = parse_robot_arg(args.robot)
    except ValueError as exc:
        return fail(exc)
    judge_for = None
    if kind == "sim":
        from afford.compose.rate import Paced
        from afford.robots import SimRobot
        from afford.sim import CONTROL_DT, TeaWorld

        unknown = [t for t in tasks if specs[t] != _sim_spec(t)]
        if unknown:
            return fail(f"the simulator records only its own sub-tasks; {unknown} are not")
        env = TeaWorld(layout=args.layout)
        rate = 1.0 / CONTROL_DT

        def make_episode_robot(i):
            seed = args.seed + i
            robot = SimRobot(env, env.reset(seed=seed, tasks=tuple(tasks)))
            # In real time, as a person drives it (the simulator alone steps as fast as it can).
            return (robot if args.no_realtime else Paced(robot, rate)), seed

        def judge_for(robot):
            return lambda name: (bool(robot.env.subtask_success(name)), str(robot.env.outcome(name)))
    else:
        from afford.cli.robot import make_franka

        try:
            arm = make_franka(args)
        except (ValueError, FileNotFoundError, ImportError) as exc:
            return fail(exc, 1)
        rate = arm.config.rate_hz

        def make_episode_robot(i):
            return arm, None
    view = None
    if args.view is not None:
        from afford.viz import RunView

        view = RunView.open(args.view, name=f"record {args.task}")
    try:
        device = (KeyboardTeleop(step=args.step, turn=args.turn) if args.teleop == "keyboard"
                  else SpaceMouseTeleop(rate_hz=rate, speed=args.speed))
    except (ImportError, RuntimeError) as exc:
        return fail(exc, 1)
    print(KEYBOARD_HELP, file=sys.stderr)
    status = sys.stderr.isatty()  # a person at a terminal: the target and the hand on one line

    def on_step(state, target, subtask):
        if view is not None:
            view.observed(state)
            view.commanded(target)
        if status:
            print("\r" + target_line(subtask, target, state), end="", file=sys.stderr, flush=True)
    from afford.compose.robot import RobotError

    try:
        res = record_teleop_episodes(args.out, make_episode_robot, device, specs, tasks, args.episodes,
                                     fps=rate, layout=args.layout if kind == "sim" else "",
                                     judge_for=judge_for, keep_failed=args.keep_failed,
                                     print_fn=lambda m: print(("\n" if status else "") + m, file=sys.stderr),
                                     max_steps=args.max_steps, on_step=on_step)
    except (ValueError, RobotError) as exc:
        return fail(exc, 1)
    finally:
        device.close()
        if view is not None:
            view.close()
    print(f"{args.out}: saved {len(res.saved)} episode(s) {res.saved}; dropped {len(res.discarded)}")
    return 0


def target_line(subtask: str, target, state) -> str:
    """One status line while recording: the target the keys move and the hand following it."""
    t, e = target[:3, 3], state.X_WE[:3, 3]
    return (f"{subtask}  target x {t[0]:+.3f} y {t[1]:+.3f} z {t[2]:+.3f} m   hand x {e[0]:+.3f} "
            f"y {e[1]:+.3f} z {e[2]:+.3f} m   gripper {state.gripper:.2f}  ")


def _sim_spec(name: str) -> dict | None:
    from afford.sim import SUBTASKS

    s = SUBTASKS.get(name)
    return None if s is None else {"affordance": s.affordance, "tool": s.tool, "instruction": s.instruction}
