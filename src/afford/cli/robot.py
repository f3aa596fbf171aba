"""``afford robot check`` and the real-robot branch of ``afford run --robot franka:HOST``."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from afford.cli.args import check_results_folder, output_dir
from afford.errors import EXIT_USAGE


def register(subparsers) -> None:
    p = subparsers.add_parser("robot", help="check a real robot (Franka through franky)")
    sub = p.add_subparsers(dest="robot_command", metavar="SUBCOMMAND")
    c = sub.add_parser(
        "check", help="connect, read the state, make a small safe motion and report latencies",
        description=(
            "Connect to the arm, read its state, compare afford's tool-centre frame with the "
            "controller's end effector, start the Cartesian impedance tracker and move the "
            "end effector --move metres up and back, then report connection, state-read and "
            "control-tick latencies and the tracking error."
        ),
    )
    c.add_argument("--robot", required=True, help="franka:HOST (e.g. franka:172.16.0.2)")
    c.add_argument("--robot-config", default=None, help="Franka config TOML (docs/robot.md)")
    c.add_argument("--move", type=float, default=0.02,
                   help="metres to move up and back (0: no motion; at most 0.05; default 0.02)")
    c.add_argument("--gripper", action="store_true", help="also close and open the gripper")
    c.add_argument("--home", action="store_true", help="first move to the config's home_q")
    c.add_argument("--json", action="store_true", help="print one machine-readable JSON object")
    c.set_defaults(func=_check)
    p.set_defaults(func=lambda args: (p.print_help(), 0)[1])


def _fail(cmd: str, msg, code: int = EXIT_USAGE) -> int:
    """One line on stderr; exit 2 (bad input) unless ``code`` says otherwise (1: the arm failed)."""
    print(f"afford {cmd}: {msg}", file=sys.stderr)
    return code


def make_franka(args, rate_hz: float | None = None, home: bool = True):
    """A :class:`FrankaRobot` from ``--robot franka:HOST`` and ``--robot-config``."""
    from dataclasses import replace

    from afford.robots.franka import FrankaRobot, load_franka_config, parse_robot_arg

    kind, host = parse_robot_arg(args.robot)
    if kind != "franka":
        raise ValueError(f"--robot {args.robot!r} is not a real robot")
    config = load_franka_config(getattr(args, "robot_config", None), host=host)
    if not home:
        config = replace(config, home_q=None)
    return FrankaRobot(config, rate_hz=rate_hz)


def _ms(values) -> dict:
    a = np.asarray(values, dtype=np.float64) * 1e3
    return {"median_ms": round(float(np.median(a)), 3), "max_ms": round(float(np.max(a)), 3)}


def _check(args) -> int:
    from afford.compose.robot import RobotError
    from afford.frames import invert_pose, rotation_angle

    if not 0.0 <= args.move <= 0.05:
        return _fail("robot check", f"--move must be in [0, 0.05] metres, got {args.move}")
    try:
        robot = make_franka(args, home=args.home)
    except (ValueError, FileNotFoundError, ImportError) as exc:
        return _fail("robot check", exc)
    report: dict = {"host": robot.config.host}
    try:
        t = time.perf_counter()
        robot.connect()
        report["connect_ms"] = round((time.perf_counter() - t) * 1e3, 2)
        reads = []
        for _ in range(20):
            t = time.perf_counter()
            state = robot.robot.state
            reads.append(time.perf_counter() - t)
        report["state_read"] = _ms(reads)
        report["errors_before"] = str(state.current_errors)
        report["recovered"] = bool(robot.recover())
        F_T_EE = np.array(state.F_T_EE.matrix)
        dX = invert_pose(F_T_EE) @ robot.config.X_FE
        report["tcp_vs_controller_ee"] = {"mm": round(float(np.linalg.norm(dX[:3, 3])) * 1e3, 2),
                                          "deg": round(float(np.degrees(rotation_angle(dX[:3, :3], np.eye(3)))), 2)}
        report["q"] = np.round(np.asarray(state.q), 4).tolist()
        robot.start()
        observes = []
        for _ in range(5):
            t = time.perf_counter()
            obs = robot.observe()
            observes.append(time.perf_counter() - t)
        report["observe"] = _ms(observes)
        report["X_WE"] = np.round(obs.X_WE, 4).tolist()
        report["gripper"] = round(obs.gripper, 4)
        X_BE0 = invert_pose(obs.X_WB) @ obs.X_WE
        errors = []
        if args.move > 0:  # a 1 s ramp up, hold, a 1 s ramp down, hold
            ramp = np.concatenate([np.linspace(0, 1, 11), np.ones(5), np.linspace(1, 0, 11), np.zeros(5)])
            for s in ramp:
                target = X_BE0.copy()
                target[2, 3] += args.move * s
                robot.command(target, 0.0)
                obs = robot.observe()
                now = invert_pose(obs.X_WB) @ obs.X_WE
                errors.append(float(np.linalg.norm(now[:3, 3] - target[:3, 3])))
            report["tracking_error"] = {"median_mm": round(float(np.median(errors)) * 1e3, 2),
                                        "max_mm": round(float(np.max(errors)) * 1e3, 2),
                                        "final_mm": round(errors[-1] * 1e3, 2)}
        if args.gripper:
            for close in (1.0, 0.0):  # hold the arm still while the gripper moves (5 s at most)
                t = time.perf_counter()
                robot.command(X_BE0, close)
                while robot.gripper_busy and time.perf_counter() - t < 5.0:
                    robot.command(X_BE0, close)
                key = "gripper_close" if close else "gripper_open"
                report[key] = {"s": round(time.perf_counter() - t, 2), "state": round(robot.observe().gripper, 3)}
        if robot.ticks:
            report["tick_period"] = _ms(robot.ticks[1:] or robot.ticks)
        robot.stop()
        report["stopped"] = not bool(robot.robot.is_in_control)
    except RobotError as exc:  # the arm or its connection failed: not bad input
        return _fail("robot check", exc, code=1)
    finally:
        robot.close()
    if args.json:
        print(json.dumps(report))
        return 0
    for k, v in report.items():
        print(f"{k:>22}: {v}")
    return 0


def tracking_errors(steps) -> np.ndarray:
    """|target - EE| (metres) of every executed step, the EE read one tick after sending."""
    executed = [s for s in steps if s.status == "ok" or s.status.startswith("clamped")]
    return np.array([np.linalg.norm(np.subtract(s.target, s.ee)) for s in executed])


def _make_robot(args, spec):
    """(robot, evaluate or None) for ``--robot``: the arm, or one seeded simulator episode."""
    from afford.robots.franka import parse_robot_arg

    kind, _host = parse_robot_arg(args.robot)
    if kind == "franka":
        arm = make_franka(args, rate_hz=spec.rate_hz)
        homed = spec.homing_subtasks
        if homed and arm.config.home_q is None:  # refused before anything moves, not at the first restart
            raise ValueError(f"{spec.source or spec.name} homes the arm before {homed} (home_first, or a "
                             "restart_drop that begins it again there), but the robot config sets no home_q: "
                             "set home_q in --robot-config, or home_first = false and restart_drop = 0")
        return arm, None
    from afford.evaluation import check_sim_spec
    from afford.robots import SimRobot
    from afford.sim import TeaWorld

    check_sim_spec(spec)
    env = TeaWorld(layout=args.layout, cup=args.cup, teapot=args.teapot, mobile_base=args.mobile_base)
    robot = SimRobot(env, env.reset(seed=args.seed, tasks=spec.subtask_names))
    return robot, robot.evaluate


def _check_arm_speed(args, spec) -> None:
    """On the arm, a target may lead the EE by at most its published Cartesian speed."""
    from afford.compose.spec import SpecError
    from afford.robots.franka import MAX_CARTESIAN_SPEED, parse_robot_arg

    speed = spec.rate_hz * spec.safety.max_step
    if parse_robot_arg(args.robot)[0] == "franka" and speed > MAX_CARTESIAN_SPEED * (1 + 1e-9):
        raise SpecError(f"{spec.source or spec.name}: rate_hz = {spec.rate_hz:g} with safety.max_step = "
                        f"{spec.safety.max_step:g} m lets a target lead the arm by {speed:g} m/s, above the "
                        f"Franka's {MAX_CARTESIAN_SPEED:g} m/s: lower max_step to "
                        f"{MAX_CARTESIAN_SPEED / spec.rate_hz:.4g} m or less")


def run_on_robot(args) -> int:
    """One run of the spec on ``--robot`` (the arm; or the simulator when streaming a view),
    logs to ``--out``; the robot is closed (the arm brought to rest) however the run ends."""
    from afford.bench.engine.results import git_commit
    from afford.compose import TaskRunner, close_robot, load_spec, start_robot
    from afford.compose.report import write_result_json, write_step_log
    from afford.compose.robot import RobotError
    from afford.compose.runner import RunResult
    from afford.compose.spec import resolve_spec_path
    from afford.policy import Policy
    from afford.policy.checkpoint import CheckpointError

    try:
        spec = load_spec(resolve_spec_path(args.spec), runs_dir=args.runs)
        _check_arm_speed(args, spec)
        # The spec's name is the user's text: only its sanitised form goes into a path.
        out = output_dir(args.out or Path(args.runs) / f"run-{spec.file_name}-{args.robot.partition(':')[0]}")
        check_results_folder(out, args)
        out.mkdir(parents=True, exist_ok=True)  # up front: an interrupted run still has its logs
        policies = {s.name: Policy.load(s.policy, expect_representation=spec.representation)
                    for s in spec.subtasks}
        robot, evaluate = _make_robot(args, spec)
    except (ValueError, FileNotFoundError, CheckpointError, ImportError) as exc:
        return _fail("run", exc)  # bad input, as the simulator's afford run answers it
    steps = []
    view = None
    if getattr(args, "view", None) is not None:
        from afford.viz import RunView

        view = RunView.open(args.view, name=f"run {spec.name}")
        robot = view.wrap(robot, spec)
        policies = view.wrap_policies(policies)
    runner = TaskRunner(spec, policies, evaluate=evaluate)
    error = interrupted = None
    result = RunResult(spec=spec.name)
    try:
        try:
            start_robot(robot)
            runner.run(robot, on_step=steps.append, result=result)
        except RobotError as exc:
            error = str(exc)
        except ValueError as exc:  # e.g. an affordance the spec needs is not provided
            error = str(exc)
        except KeyboardInterrupt:
            interrupted = "interrupted: Ctrl-C (KeyboardInterrupt)"
        finally:
            close_robot(robot)  # the arm at rest first, however the run ended
            if view is not None:
                view.close()
    except KeyboardInterrupt:  # a second Ctrl-C while the arm was brought to rest: still write the logs
        interrupted = "interrupted: Ctrl-C (KeyboardInterrupt)"
    if error is not None or interrupted is not None:  # the run was cut short: keep what was executed
        result.steps = list(steps)
        if error is not None:
            result.events.append({"t": steps[-1].t if steps else 0.0,
                                  "subtask": steps[-1].subtask if steps else "", "event": "error", "reason": error})
    write_step_log(result, out / "steps.csv")
    write_result_json(result, out / "result.json")
    err = tracking_errors(result.steps)
    overruns = [e for e in result.events if e["event"] == "overrun"]
    summary = {
        "spec": spec.name, "robot": args.robot, "commit": git_commit(), "completed": result.completed,
        "stop_reason": f"error: {error}" if error else interrupted or result.stop_reason,
        "steps": len(result.steps),
        "executed_steps": int(err.size),
        "refused_steps": sum(s.status.startswith("refused") for s in result.steps),
        # late control ticks (a robot that keeps wall-clock time): each dropped, not caught up
        "overruns": {"count": len(overruns), "dropped_ticks": sum(e["dropped"] for e in overruns),
                     "max_late_s": max((e["late_s"] for e in overruns), default=0.0)},
        "tracking_error_mm": ({"median": round(float(np.median(err)) * 1e3, 2),
                               "p95": round(float(np.percentile(err, 95)) * 1e3, 2),
                               "max": round(float(np.max(err)) * 1e3, 2)} if err.size else None),
        "subtasks": [{"name": s.name, "switched": s.switched, "reason": s.reason, "restarts": s.restarts,
                      "duration_s": round(s.end_time - s.start_time, 2)} for s in result.subtasks],
        "logs": str(out),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{spec.name} on {args.robot}: {summary['stop_reason']} after {len(result.steps)} steps "
              f"({summary['refused_steps']} refused)")
        if err.size:
            t = summary["tracking_error_mm"]
            print(f"  tracking error median {t['median']} mm, p95 {t['p95']} mm, max {t['max']} mm")
        if overruns:
            o = summary["overruns"]
            print(f"  {o['count']} late tick(s), up to {o['max_late_s']:.3f} s late: {o['dropped_ticks']} "
                  "tick(s) dropped, not caught up (events in result.json)")
        print(f"logs: {out}")
    if error is not None:
        print(f"afford run: {error}", file=sys.stderr)
        return 1
    if interrupted is not None:
        print(f"afford run: {interrupted}; the arm was brought to rest, logs in {out}", file=sys.stderr)
        return 130
    return 0
