"""A Franka arm (Panda / FR3) behind :class:`afford.compose.Robot`, through franky.

Needs ``pip install 'afford[franka]'`` (franky-control, which bundles libfranka).
franky-sim, a simulator speaking libfranka's network protocol, stands in for the
arm in the tests (``franky-sim --simulator mujoco``).

Frames. franky reports ``O_T_EE`` (its end effector in the robot base, whatever
end effector Desk is configured with) and ``F_T_EE`` (that end effector in the
flange frame). The flange is ``X_BF = O_T_EE inv(F_T_EE)``; afford's end effector
E (the tool centre between the fingertips, the frame the policies were trained
on) is ``X_BE = X_BF X_FE`` with ``X_FE`` from the config (default: the Franka
Hand's, a turn of -45 degrees about z and 0.1034 m along it, which is also what
franky-sim and the simulated Panda use). ``X_WE = X_WB X_BE``. A held tool's frame
is ``X_WE X_ET`` with the grasp offset ``X_ET`` from the config.

Control. :meth:`FrankaRobot.start` starts franky's ``CartesianImpedanceTracker``
(a torque-level Cartesian impedance controller) with the configured stiffness and
damping and paces it at the task's rate; :meth:`command` sets its target and
returns at the next tick. The gripper command is latched (> 0.5 closes) and
sent only on a change, as a non-blocking grasp or open, so a 0.5 s gripper move
never stalls a 0.1 s tick. Any franky exception stops the arm (a torque stop
that brings it to rest) and becomes a :class:`RobotError` saying what failed.

Config (TOML; every key optional)::

    host = "172.16.0.2"           # or afford ... --robot franka:HOST
    X_WB = { xyz = [0, 0, 0] }    # robot base in the world
    X_FE = { xyz = [0, 0, 0.1034], euler_xyz_deg = [0, 0, -45] }
    home_q = [0, -0.785, 0, -2.356, 0, 1.571, 0.785]   # start() moves here first
    rate_hz = 10                  # a task spec's rate_hz takes precedence
    realtime = false              # true: refuse to run without a real-time kernel (libfranka's
                                  # default on an arm); false: run anyway (franky-sim, tests)

    [impedance]
    translational_stiffness = 2000.0   # N/m
    rotational_stiffness = 150.0       # N m/rad
    damping = [89, 89, 89, 24, 24, 24] # per axis; leave out for critical damping

    [motion]
    relative_dynamics_factor = 0.15    # speed scale of start()'s homing move

    [gripper]
    open_width = 0.08                  # metres
    speed = 0.1                        # m/s
    force = 20.0                       # N of a grasp

    [tools.teapot_spout]               # grasp offset X_ET of a held tool
    xyz = [0.12, 0.0, 0.05]

    [affordances]                      # see afford.perception.live
    kind = "fixed"
    cup_handle = { xyz = [0.55, 0.1, 0.06] }
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from afford import panda
from afford.compose.rate import Pacer
from afford.compose.robot import RobotError, RobotState
from afford.files import read_toml
from afford.frames import check_pose, invert_pose

_NEVER_FREED: list = []  # franky objects that must outlive a pending asynchronous call


def franka_hand_X_FE() -> np.ndarray:
    """Flange to the Franka Hand's tool centre (as libfranka's default ``F_T_NE``):
    :func:`afford.panda.flange_to_tcp`, the offset the simulated Panda has too."""
    return panda.flange_to_tcp()


# The arm's published limits (Franka Panda and FR3 datasheets, libfranka): what a config
# may ask for. Joint limits are the envelope of the two arms; stiffnesses the FCI's
# recommended maxima for Cartesian impedance; the gripper is the Franka Hand's.
JOINT_LIMITS = ((-2.8973, -1.7837, -2.9007, -3.0718, -2.8973, -0.0175, -3.0159),
                (2.8973, 1.7837, 2.9007, -0.0698, 2.8973, 4.5169, 3.0159))
MAX_CARTESIAN_SPEED = 1.7  # m/s: the published end-effector translation limit; a spec's rate_hz * max_step
PHYSICAL_MAX = {
    "rate_hz": (1000.0, "Hz (the 1 kHz control loop)"),
    "translational_stiffness": (3000.0, "N/m"),
    "rotational_stiffness": (300.0, "N m/rad"),
    "gripper_open_width": (0.08, "m"),
    "gripper_speed": (0.1, "m/s"),
    "gripper_force": (140.0, "N (the Franka Hand's maximum)"),
}


@dataclass(frozen=True)
class FrankaConfig:
    host: str = ""
    X_WB: np.ndarray = field(default_factory=lambda: np.eye(4))
    X_FE: np.ndarray = field(default_factory=franka_hand_X_FE)
    tools: dict = field(default_factory=dict)  # name -> X_ET grasp offset
    home_q: tuple | None = None
    rate_hz: float = 10.0
    realtime: bool = False  # franky.RealtimeConfig.Enforce if True, else Ignore
    translational_stiffness: float = 2000.0
    rotational_stiffness: float = 150.0
    damping: tuple | None = None  # 6 values [x, y, z, rx, ry, rz]; None = critical
    relative_dynamics_factor: float = 0.15
    gripper_open_width: float = 2 * panda.FINGER_TRAVEL  # the Franka Hand's 80 mm stroke
    gripper_speed: float = 0.1
    gripper_force: float = 20.0
    affordances: dict = field(default_factory=dict)  # the [affordances] table
    source: Path | None = None

    def __post_init__(self):
        for name in ("rate_hz", "translational_stiffness", "rotational_stiffness",
                     "gripper_open_width", "gripper_speed", "gripper_force"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and np.isfinite(v) and v > 0):
                raise ValueError(f"{self._where()}{name} must be a positive number, got {v!r}")
            if v > PHYSICAL_MAX[name][0]:
                raise ValueError(f"{self._where()}{name} must be at most {PHYSICAL_MAX[name][0]:g} "
                                 f"{PHYSICAL_MAX[name][1]}, got {v!r}")
        if not 0 < self.relative_dynamics_factor <= 1:
            raise ValueError(f"{self._where()}motion.relative_dynamics_factor must be in (0, 1], "
                             f"got {self.relative_dynamics_factor!r}")
        if self.damping is not None:
            d = np.asarray(self.damping, dtype=np.float64)
            if d.shape != (6,) or not np.all(np.isfinite(d)) or np.any(d < 0):
                raise ValueError(f"{self._where()}impedance.damping must be 6 numbers >= 0, got {self.damping!r}")
        if self.home_q is not None:
            q = np.asarray(self.home_q, dtype=np.float64)
            if q.shape != (7,) or not np.all(np.isfinite(q)):
                raise ValueError(f"{self._where()}home_q must be 7 joint angles (radians), got {self.home_q!r}")
            outside = [j for j in range(7) if not JOINT_LIMITS[0][j] <= q[j] <= JOINT_LIMITS[1][j]]
            if outside:
                j = outside[0]
                raise ValueError(f"{self._where()}home_q joint {j + 1} is {q[j]:g} rad, outside the arm's limits "
                                 f"[{JOINT_LIMITS[0][j]:g}, {JOINT_LIMITS[1][j]:g}] rad")

    def _where(self) -> str:
        return f"{self.source}: " if self.source else ""


_TOP_KEYS = {"host", "X_WB", "X_FE", "home_q", "rate_hz", "realtime", "impedance", "motion", "gripper",
             "tools", "affordances"}


def franka_config_from_dict(data: dict, source: Path | None = None) -> FrankaConfig:
    from afford.perception.config import pose_from_spec

    where = f"{source}: " if source else ""
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise ValueError(f"{where}unknown key(s) {sorted(unknown)}; known: {sorted(_TOP_KEYS)}")

    def table(name, keys):
        t = data.get(name, {})
        if not isinstance(t, dict):
            raise ValueError(f"{where}[{name}] must be a table")
        bad = set(t) - set(keys)
        if bad:
            raise ValueError(f"{where}[{name}] has unknown key(s) {sorted(bad)}; known: {sorted(keys)}")
        return t

    imp = table("impedance", ("translational_stiffness", "rotational_stiffness", "damping"))
    mot = table("motion", ("relative_dynamics_factor",))
    grip = table("gripper", ("open_width", "speed", "force"))
    tools = {k: pose_from_spec(v, f"{where}tools.{k}") for k, v in table("tools", data.get("tools", {})).items()}
    if "ee" in tools:
        raise ValueError(f"{where}tools.ee is the end effector itself; name held tools differently")
    d = FrankaConfig()
    return FrankaConfig(
        host=str(data.get("host", "")),
        X_WB=pose_from_spec(data["X_WB"], f"{where}X_WB") if "X_WB" in data else d.X_WB,
        X_FE=pose_from_spec(data["X_FE"], f"{where}X_FE") if "X_FE" in data else d.X_FE,
        tools=tools,
        home_q=tuple(float(v) for v in data["home_q"]) if "home_q" in data else None,
        rate_hz=float(data.get("rate_hz", d.rate_hz)),
        realtime=_bool(data.get("realtime", d.realtime), f"{where}realtime"),
        translational_stiffness=float(imp.get("translational_stiffness", d.translational_stiffness)),
        rotational_stiffness=float(imp.get("rotational_stiffness", d.rotational_stiffness)),
        damping=tuple(float(v) for v in imp["damping"]) if "damping" in imp else None,
        relative_dynamics_factor=float(mot.get("relative_dynamics_factor", d.relative_dynamics_factor)),
        gripper_open_width=float(grip.get("open_width", d.gripper_open_width)),
        gripper_speed=float(grip.get("speed", d.gripper_speed)),
        gripper_force=float(grip.get("force", d.gripper_force)),
        affordances=dict(data.get("affordances", {})),
        source=source,
    )


def _bool(value, what: str) -> bool:
    if not isinstance(value, bool):
        raise ValueError(f"{what} must be true or false, got {value!r}")
    return value


def load_franka_config(path=None, host: str | None = None) -> FrankaConfig:
    """The config at ``path`` (defaults without one); ``host`` overrides its ``host``."""
    if path is None:
        cfg = FrankaConfig()
    else:
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"robot config not found: {path}")
        cfg = franka_config_from_dict(read_toml(path), source=path)
    if host:
        cfg = replace(cfg, host=host)
    if not cfg.host:
        raise ValueError("no Franka host: give --robot franka:HOST or host = \"...\" in the robot config")
    return cfg


def import_franky():
    try:
        import franky
    except ImportError as exc:
        raise ImportError(
            "the Franka adapter needs franky: pip install 'afford[franka]' (franky-control)"
        ) from exc
    return franky


# seconds a connection attempt may hang before it is an error: franky-sim on a loaded 2-core
# machine took over 10 s to accept a client; a real arm answers in well under a second
CONNECT_TIMEOUT_S = 30.0


class FrankaRobot:
    """A Franka arm through franky's Cartesian impedance tracker (see the module docstring).

    ``perception`` is an affordance source (``update(t) -> (affordances, lost)``,
    ``close()``); without one the config's ``[affordances]`` table builds it.
    ``rate_hz`` (the task spec's) overrides the config's.
    """

    def __init__(self, config: FrankaConfig, perception=None, rate_hz: float | None = None):
        self.config = config if rate_hz is None else replace(config, rate_hz=float(rate_hz))
        if perception is None and config.affordances:
            from afford.perception.live import affordance_source_from_dict

            base = config.source.parent if config.source else None
            perception = affordance_source_from_dict(config.affordances, base,
                                                     where=f"{config._where()}[affordances]")
        self.perception = perception
        self.franky = import_franky()
        self.robot = None
        self.gripper = None
        self.tracker = None
        self._X_FE_inv = invert_pose(config.X_FE)
        self._latched: bool | None = None  # gripper: True = closed, as last sent
        self._gripper_future = None
        self._t0: float | None = None
        self._F_T_EE = None
        self.last_state = None
        self.ticks: list[float] = []  # measured tick periods, seconds
        self.pacer: Pacer | None = None  # holds rate_hz on the wall clock (afford.compose.rate)

    # ------------------------------------------------------------ lifecycle
    def connect(self, timeout: float = CONNECT_TIMEOUT_S) -> None:
        """Connect to the arm and the gripper (no motion). libfranka waits forever for a
        robot that accepts no connection (another client holds it), so give up after
        ``timeout`` seconds."""
        import threading

        if self.robot is not None:
            return
        f = self.franky
        result: dict = {}

        def attempt():
            try:
                rt = f.RealtimeConfig.Enforce if self.config.realtime else f.RealtimeConfig.Ignore
                result["robot"] = f.Robot(self.config.host, realtime_config=rt)
                result["gripper"] = f.Gripper(self.config.host)
            except Exception as exc:  # franky's NetworkException, IncompatibleVersionException...
                result["error"] = exc

        worker = threading.Thread(target=attempt, daemon=True)
        worker.start()
        worker.join(timeout)
        if worker.is_alive():
            raise RobotError(f"franka: no connection to {self.config.host!r} within {timeout:.0f} s "
                             f"(is the robot on, FCI enabled, and no other client connected?)")
        if "error" in result:
            raise RobotError(f"franka: cannot connect to {self.config.host!r}: {result['error']}") from result["error"]
        self.robot, self.gripper = result["robot"], result["gripper"]

    def recover(self) -> bool:
        """franky's automatic error recovery; ``True`` if the robot has no errors afterwards."""
        self.connect()
        try:
            if self.robot.has_errors:
                self.robot.recover_from_errors()
            return not self.robot.has_errors
        except Exception as exc:
            raise RobotError(f"franka: error recovery failed: {exc}") from exc

    def start(self) -> None:
        """Connect, recover from errors, move to ``home_q`` (if configured), open the
        gripper and start the impedance tracker at the configured stiffness."""
        self.connect()
        if not self.recover():
            raise RobotError(f"franka: the robot reports errors that recovery did not clear: "
                             f"{self.robot.state.current_errors}")
        try:
            self._move_home()
            self.gripper.move(self.config.gripper_open_width, self.config.gripper_speed)
            self._latched = False
            self._start_tracker()
        except Exception as exc:
            self._safe_stop()
            raise RobotError(f"franka: could not start control: {exc}") from exc
        self._F_T_EE = np.array(self.robot.state.F_T_EE.matrix)
        self._t0 = None

    def home(self, subtask: str) -> None:
        """Before a ``home_first`` sub-task, or one begun again (``restart_drop``): end the
        impedance tracker, move to ``home_q`` (franky's joint motion; the gripper stays as
        it is) and track targets again."""
        if self.config.home_q is None:
            raise RobotError(f"franka: the spec homes the arm before {subtask} (home_first, or a restart_drop "
                             f"that begins it again there), but {self.config.source or 'the config'} sets no home_q")
        if self.robot is None:
            raise RobotError("franka: home() before start()")
        self.stop()
        try:
            self._move_home()
            self._start_tracker()
        except Exception as exc:
            self._safe_stop()
            raise RobotError(f"franka: homing before {subtask} failed: {exc}; the arm was stopped") from exc

    def _move_home(self) -> None:
        if self.config.home_q is not None:
            self.robot.relative_dynamics_factor = self.config.relative_dynamics_factor
            self.robot.move(self.franky.JointMotion(list(self.config.home_q)))

    def _start_tracker(self) -> None:
        kwargs = {}
        if self.config.damping is not None:
            kwargs["damping"] = np.asarray(self.config.damping, dtype=np.float64)
        self.tracker = self.franky.CartesianImpedanceTracker(
            self.robot, translational_stiffness=self.config.translational_stiffness,
            rotational_stiffness=self.config.rotational_stiffness, **kwargs)
        # The tracker only measures its ticks (no period): its own schedule catches up after
        # a late tick, sending the missed ones back to back. afford's Pacer drops them.
        self.tracker.tick()
        self.pacer = Pacer(1.0 / self.config.rate_hz)

    def stop(self) -> None:
        """Bring the arm to rest (torque stop) and end the tracker; the connection stays."""
        tracker, self.tracker = self.tracker, None
        if tracker is not None:
            try:
                tracker.stop()
            except Exception:  # it faulted already: make sure nothing moves
                self._robot_stop()

    def close(self) -> None:
        """Stop the arm and wait (briefly) until it is at rest, let a gripper move finish,
        close the perception source and release the connection (libfranka serves one
        client at a time). Safe to repeat."""
        self._safe_stop()  # a stopped arm may still be decelerating when stop() returns
        fut, self._gripper_future = self._gripper_future, None
        if fut is not None and not fut.wait(5.0):
            # Destroying a gripper whose move is still running crashes libfranka: keep both.
            _NEVER_FREED.append((self.gripper, fut))
        del fut
        if self.perception is not None:
            self.perception.close()
        self.robot = self.gripper = None  # franky closes the connection with the object

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    # ------------------------------------------------------------ Robot protocol
    def X_BE_now(self, state=None) -> np.ndarray:
        state = state if state is not None else self.robot.state
        O_T_EE = np.array(state.O_T_EE.matrix)
        F_T_EE = np.array(state.F_T_EE.matrix)
        return O_T_EE @ invert_pose(F_T_EE) @ self.config.X_FE

    def observe(self) -> RobotState:
        if self.robot is None:
            raise RobotError("franka: observe() before start()")
        try:
            state = self.robot.state
            width = float(self.gripper.width)
        except Exception as exc:
            self._safe_stop()
            raise RobotError(f"franka: reading the robot state failed: {exc}; the arm was stopped") from exc
        self.last_state = state
        t_robot = float(state.time.to_sec())
        if self._t0 is None:
            self._t0 = t_robot
        t = t_robot - self._t0
        X_WE = self.config.X_WB @ self.X_BE_now(state)
        tools = {"ee": X_WE.copy(), **{k: X_WE @ X_ET for k, X_ET in self.config.tools.items()}}
        affordances, lost = ({}, frozenset()) if self.perception is None else self.perception.update(t)
        closed = float(np.clip(1.0 - width / self.config.gripper_open_width, 0.0, 1.0))
        return RobotState(t=t, X_WE=X_WE, gripper=closed, tools=tools, affordances=affordances,
                          X_WB=self.config.X_WB.copy(), lost=frozenset(lost))

    def command(self, X_BE_target, gripper) -> None:
        if self.tracker is None:
            raise RobotError("franka: command() while not started (call start(), or the arm was stopped)")
        try:
            X = check_pose(X_BE_target, "X_BE_target", tol=1e-4)
            g = float(gripper)
            if not np.isfinite(g):
                raise ValueError(f"gripper command must be a finite number, got {gripper!r}")
        except (TypeError, ValueError) as exc:
            self._safe_stop()
            raise RobotError(f"franka: refused command ({exc}); the arm was stopped") from exc
        f = self.franky
        try:
            # The tracker follows franky's end effector (Desk's), not afford's E.
            O_T_EE = X @ self._X_FE_inv @ self._F_T_EE
            self.tracker.set_target(f.Affine(O_T_EE))
            self._gripper(g > 0.5)
            # Wait out the period first, then ask whether the controller is still in control:
            # a fault or a preemption shows in ``is_in_control`` only some time after it.
            self.ticks.append(float(self.pacer.wait()))
            if self.tracker.tick() is None:  # the controller is no longer in control: it faulted
                self.robot.join_motion(timeout=1.0)  # raises the stored ControlException
                raise RobotError("the impedance controller stopped without an error")
        except RobotError as exc:
            self._safe_stop()
            raise RobotError(f"franka: {exc}; the arm was stopped") from exc
        except Exception as exc:  # ControlException, CommandException, NetworkException...
            self._safe_stop()
            raise RobotError(f"franka: control failed ({type(exc).__name__}: {exc}); "
                             f"the arm was stopped") from exc

    wall_clock = True  # ticks are wall-clock time: the runner predicts while a chunk executes

    def take_overruns(self) -> list[dict]:
        """The late ticks since the last call (``Pacer.overruns``): each dropped, not caught up."""
        return self.pacer.take_overruns() if self.pacer is not None else []

    @property
    def gripper_busy(self) -> bool:
        """A gripper move sent by :meth:`command` is still running."""
        fut = self._gripper_future
        return fut is not None and not fut.wait(0.0)

    def begin_subtask(self, name: str) -> None:
        pass  # nothing to attribute on a real arm; kept so logs can hook here

    # ------------------------------------------------------------ internals
    def _gripper(self, close: bool) -> None:
        """Send the latched gripper command when it changes, without blocking the tick.
        While a move runs nothing is sent; the command is passed every tick, so the
        latest one goes out as soon as the gripper is free."""
        if self.gripper_busy or close == self._latched:
            return
        c = self.config
        if close:  # a grasp succeeds at any width, so an object in the hand is not an error
            self._gripper_future = self.gripper.grasp_async(0.0, c.gripper_speed, c.gripper_force,
                                                            epsilon_inner=c.gripper_open_width,
                                                            epsilon_outer=c.gripper_open_width)
        else:
            self._gripper_future = self.gripper.move_async(c.gripper_open_width, c.gripper_speed)
        self._latched = close

    def _robot_stop(self) -> None:
        try:
            self.robot.stop()
        except Exception:
            pass

    def _safe_stop(self) -> None:
        """Stop whatever runs and wait (briefly) until the arm is at rest."""
        self.stop()
        if self.robot is None:
            return
        try:
            self.robot.join_motion(timeout=2.0)
        except Exception:
            pass
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            try:
                if float(np.max(np.abs(self.robot.state.dq))) < 1e-2:
                    return
            except Exception:
                return
            time.sleep(0.02)


def parse_robot_arg(value: str) -> tuple[str, str | None]:
    """``"sim"`` -> ("sim", None); ``"franka:HOST"`` -> ("franka", HOST)."""
    if value == "sim":
        return "sim", None
    kind, _, host = value.partition(":")
    if kind == "franka":
        return "franka", host or None
    raise ValueError(f"--robot must be 'sim' or 'franka:HOST', got {value!r}")
