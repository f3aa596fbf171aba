"""Scripted, human-like demonstrators for the seven sub-tasks.

A demonstrator sees only the observation (true object poses, the EE pose, the
gripper, and what a teleoperator would see of tea/sugar) and produces 10 Hz EE pose
targets. Each is a sequence of phases; a phase moves from where the previous one
ended to a goal recomputed from the current observation every tick, with a
minimum-jerk profile. Variation per episode: speed, approach heights and offsets,
pauses, and small smoothed noise on the free-space phases.
"""

from __future__ import annotations

import math

import numpy as np

from afford.frames import invert_pose, make_pose, so3
from afford.frames.so3 import rotation_error
from afford.sim import objects as ob
from afford.sim.catalog import CONTROL_DT
from afford.sim.layouts import TURNED_HANDLE

DOWN = np.array([0.0, 0.0, -1.0])
SPOON_SCOOP = 0.125  # grasp point to scoop along the spoon (objects.SPOON_SCOOP_X)


def _minjerk(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s**3 * (10 - 15 * s + 6 * s * s)


def _interp(X0, X1, a: float) -> np.ndarray:
    R = so3.interpolate(X0[:3, :3], X1[:3, :3], a)
    return make_pose(R, X0[:3, 3] + a * (X1[:3, 3] - X0[:3, 3]))


def _yaw(X: np.ndarray) -> float:
    return math.atan2(X[1, 0], X[0, 0])


def predicted_q7(q7_now: float, X_WE: np.ndarray, yaw: float) -> float:
    """Joint 7 after a down-pointing hand turns the short way from ``X_WE``'s yaw to
    ``yaw`` (joint 7 turns the hand about its down-pointing axis: +q7 is -yaw)."""
    return q7_now - ((yaw - _yaw(X_WE) + np.pi) % (2 * np.pi) - np.pi)


def comfortable_q7(yaw_bias: float) -> float:
    """Joint 7 at the comfortable wrist yaw (bearing + ``yaw_bias``) of the homed arm,
    whose joint 7 is 45 degrees with the hand's x on the bearing."""
    return math.pi / 4 - yaw_bias


def topdown_grasp(X_WA: np.ndarray, X_WE: np.ndarray, yaw_bias: float = 0.6) -> np.ndarray:
    """Gripper pointing down at A's origin, fingers closing along A's (horizontal) y.

    Of the two symmetric solutions, take the one whose yaw is closest to the arm's
    comfortable wrist yaw (radial bearing + ``yaw_bias``), which keeps joint 7
    mid-range; a larger bias leaves joint 7 room for a later tilt (pouring)."""
    y = X_WA[:3, 1].copy()
    y[2] = 0.0
    y /= np.linalg.norm(y)
    bearing = math.atan2(X_WA[1, 3], X_WA[0, 3])
    best, best_cost = None, np.inf
    for s in (1.0, -1.0):
        yE = s * y
        xE = np.cross(yE, DOWN)
        yaw = math.atan2(xE[1], xE[0])
        cost = abs((yaw - (bearing + yaw_bias) + np.pi) % (2 * np.pi) - np.pi)
        if cost < best_cost:
            best, best_cost = np.column_stack([xE, yE, DOWN]), cost
    return make_pose(best, X_WA[:3, 3])


class Phase:
    def __init__(self, goal, gripper, duration=None, speed=0.15, ang_speed=1.0,
                 noise=0.0, min_ticks=3, min_duration=0.0):
        self.goal = goal  # obs -> X_WE goal
        self.gripper = gripper  # float or callable(alpha) -> float
        self.duration = duration  # seconds, or None: from distance and speed
        self.min_duration = min_duration  # seconds the phase takes at least
        self.speed, self.ang_speed = speed, ang_speed
        self.noise = noise
        self.min_ticks = min_ticks
        self.done_when = None  # optional obs -> bool ending the phase early
        self.track = False  # True: command the (smoothly moving) goal itself


class Demonstrator:
    """Runs phases built by a task planner; ``act(obs)`` -> (X_WE_target, gripper)."""

    def __init__(self, task: str, rng: np.random.Generator, planner):
        self.task = task
        self.rng = rng
        self.planner = planner
        self.ctx: dict = {}
        self.phases: list[Phase] | None = None
        self.i = 0
        self.k = 0
        self.n = 0
        self.X_start = None
        self.X_last = None
        self.g_last = None
        self._noise = np.zeros(3)
        self.done = False
        self.ticks = 0

    def act(self, obs):
        if self.phases is None:
            self.phases = self.planner(obs, self.rng, self.ctx)
            self.X_last = obs.X_WE.copy()
            self.g_last = float(obs.gripper > 0.5)
            self._begin(obs)
        ph = self.phases[self.i]
        self.k += 1
        a = _minjerk(self.k / self.n)
        X = self._goal(ph, obs) if ph.track else _interp(self.X_start, self._goal(ph, obs), a)
        self._noise = 0.8 * self._noise + self.rng.normal(0, ph.noise, 3) if ph.noise else \
            0.5 * self._noise
        X[:3, 3] += self._noise * math.sin(math.pi * a)  # vanishes at both ends
        g = ph.gripper(a) if callable(ph.gripper) else ph.gripper
        self.X_last, self.g_last = X, g
        self.ticks += 1
        finished = self.k >= self.n or (ph.done_when is not None and ph.done_when(obs))
        if finished:
            self.i += 1
            if self.i >= len(self.phases):
                self.done = True
                self.i = len(self.phases) - 1
            else:
                self._begin(obs)
        return X, float(np.clip(g, 0.0, 1.0))

    def _goal(self, ph, obs):
        return self.X_start if ph.goal is None else ph.goal(obs)

    def _begin(self, obs):
        ph = self.phases[self.i]
        self.X_start = self.X_last.copy()
        goal = self._goal(ph, obs)
        if ph.duration is not None:
            T = ph.duration
        else:
            dist = np.linalg.norm(goal[:3, 3] - self.X_start[:3, 3])
            ang = np.linalg.norm(rotation_error(goal[:3, :3], self.X_start[:3, :3]))
            T = max(dist / ph.speed, ang / ph.ang_speed, ph.min_duration)
        self.n = max(ph.min_ticks, int(math.ceil(T / CONTROL_DT)))
        self.k = 0


def _const(X):
    X = X.copy()
    return lambda obs: X


def _offset(fn, dz=0.0, dp=None):
    def g(obs):
        X = fn(obs).copy()
        X[2, 3] += dz
        if dp is not None:
            X[:3, 3] += dp
        return X
    return g


def _style(rng):
    """Per-episode operator style: speed factor, pauses, noise level."""
    return {
        "v": rng.uniform(0.10, 0.18),
        "w": rng.uniform(0.7, 1.1),
        "noise": rng.uniform(0.0005, 0.0015),
        "pause": lambda: rng.uniform(0.0, 0.5),
    }


def _pause(ctx, rng, st, gripper):
    """Hold the last commanded pose for a random moment (operator hesitation)."""
    return Phase(None, gripper, duration=st["pause"](), min_ticks=1)


# ---------------------------------------------------------------- T1 / T3: handle grasps
def _tilt_to_normal(X_grasp: np.ndarray, X_WA: np.ndarray) -> np.ndarray:
    """Tip a top-down grasp so the gripper points along -z of A (the smallest turn)."""
    down = X_grasp[:3, 2]
    target = -X_WA[:3, 2]
    axis = np.cross(down, target)
    s, c = np.linalg.norm(axis), float(down @ target)
    if s < 1e-9:
        return X_grasp
    X = X_grasp.copy()
    X[:3, :3] = so3.exp(axis / s * math.atan2(s, c)) @ X_grasp[:3, :3]
    return X


def _lift(ctx, rng, st, lift: float) -> list:
    """Lift what was just grasped straight up by ``lift`` metres, then hold a moment."""
    def lifted(o):
        X = ctx.setdefault("lift_from", o.X_WE.copy()).copy()
        X[2, 3] += lift
        return X
    return [Phase(lifted, 1.0, duration=lift / (st["v"] * 0.5), min_ticks=8),
            Phase(lifted, 1.0, duration=rng.uniform(0.2, 0.6), min_ticks=2)]


def homed_over(X_WA: np.ndarray, z: float = 0.30) -> np.ndarray:
    """The homed start's hand (pointing down, x along the bearing) over A at height ``z``."""
    b = math.atan2(X_WA[1, 3], X_WA[0, 3])
    x = np.array([math.cos(b), math.sin(b), 0.0])
    return make_pose(np.column_stack([x, np.cross(DOWN, x), DOWN]), [X_WA[0, 3], X_WA[1, 3], z])


def _plan_handle_grasp(aff: str, yaw_bias: float = 0.6, normal: bool = False):
    """Grasp the handle A from above; ``normal`` tips the gripper onto A's z (the
    standing spoon), so the object sits in the hand as if it had been lying flat.
    The hand first comes over A as at the homed start, so the grasp is made from the
    same posture whatever an earlier sub-task left (a composite's wrist may be wound)."""
    def plan(obs, rng, ctx):
        st = _style(rng)
        X_grasp0 = topdown_grasp(obs.affordances[aff], obs.X_WE, yaw_bias)
        if normal:
            X_grasp0 = _tilt_to_normal(X_grasp0, obs.affordances[aff])
        dz, pre_h, side, lift = _handle_grasp_style(rng)

        def grasp(o):
            X = topdown_grasp(o.affordances[aff], o.X_WE)
            X[:3, :3] = X_grasp0[:3, :3]  # keep the chosen yaw branch
            X[2, 3] += dz
            return X

        over = homed_over(obs.affordances[aff])
        phases = [
            Phase(_const(over), 0.0, speed=st["v"], ang_speed=st["w"], min_ticks=5),
            Phase(_offset(grasp, dz=pre_h + 0.03, dp=side), 0.0, speed=st["v"],
                  ang_speed=st["w"], noise=st["noise"], min_ticks=12),
            Phase(_offset(grasp, dz=pre_h), 0.0, speed=st["v"] * 0.6, min_ticks=5),
            _pause(ctx, rng, st, 0.0),
            Phase(grasp, 0.0, duration=pre_h / (st["v"] * 0.45), min_ticks=8),
            Phase(grasp, lambda a: a, duration=rng.uniform(0.5, 0.8), min_ticks=4),
            Phase(grasp, 1.0, duration=rng.uniform(0.2, 0.4), min_ticks=2),
        ]
        return phases + _lift(ctx, rng, st, lift)
    return plan


def _wrap(a: float) -> float:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _handle_bearing(obs, aff: str, center: str) -> float:
    """Direction (world yaw) from the object's axis to its handle."""
    d = obs.affordances[aff][:3, 3] - obs.affordances[center][:3, 3]
    return math.atan2(d[1], d[0])


# Gripper command while the fingers straddle and drag the handle: fully open, because the
# runner binarises commands at 0.5 (as the authors do); a half-closed hook recorded here
# would be executed as an open one, so demonstrations and execution would differ.
HOOK_GRIP = 0.0
HOOK_LEAD = math.radians(14)  # the fingers run this far ahead of the handle they push
TURN_SPEED = 0.6  # rad/s of the dragged handle about the object's axis
TURN_DONE = math.radians(4)  # the turn ends once the handle is this close to its goal


def _handle_grasp_style(rng) -> tuple:
    """A handle grasp's per-episode offsets: height ``dz`` at the bar, the pre-grasp
    height ``pre_h``, a horizontal ``side`` offset on the way down, the ``lift``."""
    dz = rng.uniform(-0.003, 0.003)
    pre_h = rng.uniform(0.07, 0.12)
    side = rng.normal(0, 0.01, 3)
    side[2] = 0
    return dz, pre_h, side, rng.uniform(0.06, 0.10)


def _advance_turn(ctx, target: float):
    """One tick of the turn: ``ctx["phi"]`` (where the hand takes the handle) moves
    toward ``target`` at ``TURN_SPEED``."""
    step = TURN_SPEED * CONTROL_DT
    ctx["phi"] += float(np.clip(target - ctx["phi"], -step, step))


def _turn_phase(goal, gripper: float, duration: float, ctx, aff: str, center: str) -> Phase:
    """The turn: ``goal`` is commanded as it moves, until the handle is within
    ``TURN_DONE`` of ``ctx["goal"]`` (or ``duration`` runs out)."""
    ph = Phase(goal, gripper, duration=duration, min_ticks=3)
    ph.track = True
    ph.done_when = lambda o: abs(_wrap(_handle_bearing(o, aff, center) - ctx["goal"])) < TURN_DONE
    return ph


def _turn_goal(obs, aff: str, obj: str, rng) -> float:
    """Where (world yaw from the object's axis) T1's and T3's turns leave the handle.

    Set in the policy's own frame: ``TURNED_HANDLE`` (given relative to the robot's
    bearing) measured from the horizontal direction from the handle to the hand, the
    oriented frame's x-axis at t0. Both start homed, short of the object, so that
    direction points back toward the robot; the two differ by up to about 20 deg for
    the cup (its handle is 7 cm off its axis) and 50 for the teapot (10.5 cm). A goal
    from the robot's bearing would differ from demonstration to demonstration by that
    much in the frame, where the policy cannot see why (measured: the learned T3 turned
    the teapot a median 25 deg from the demonstrator's goal on the same layout)."""
    d = obs.X_WE[:3, 3] - obs.affordances[aff][:3, 3]
    return math.atan2(d[1], d[0]) + TURNED_HANDLE[obj] - np.pi + rng.uniform(-0.08, 0.08)


def _hand_down(y_dir: np.ndarray, p) -> np.ndarray:
    """A hand pointing down at ``p`` whose fingers close along the horizontal ``y_dir``."""
    return make_pose(np.column_stack([np.cross(y_dir, DOWN), y_dir, DOWN]), p)


def _wrist_sweep(obs, closing_yaw: float, s: float, delta: float) -> tuple[float, float]:
    """Joint 7 where a down-pointing hand closes along ``s`` times ``closing_yaw``, and
    after it then turns by ``delta`` about the vertical (the hand turns with the object)."""
    y = s * np.array([math.cos(closing_yaw), math.sin(closing_yaw), 0.0])
    x = np.cross(y, DOWN)
    q7_start = predicted_q7(float(obs.q[6]), obs.X_WE, math.atan2(x[1], x[0]))
    return q7_start, q7_start - delta


def _turning_side(obs, closing_yaw: float, delta: float, yaw_bias: float) -> float:
    """Which way (+1/-1) the fingers' closing axis points (along ``closing_yaw`` or
    against it) for a hand that then turns by ``delta`` about the vertical: the one that
    keeps joint 7 inside its range over the whole sweep and ends nearest the
    comfortable wrist yaw (bearing + ``yaw_bias``)."""
    best = None
    for s in (1.0, -1.0):
        q7_start, q7_end = _wrist_sweep(obs, closing_yaw, s, delta)
        margin = math.radians(155) - max(abs(q7_start), abs(q7_end))
        cost = abs(q7_end - comfortable_q7(yaw_bias))
        key = (margin < 0, -margin if margin < 0 else cost)
        if best is None or key < best[0]:
            best = (key, s)
    return best[1]


def _bearing(obs, p) -> float:
    d = np.asarray(p)[:2] - obs.X_WB[:2, 3]
    return math.atan2(d[1], d[0])


def _pinch_sweep(obs, c, r_wall: float, phi0: float, off: float, s: float, delta: float) -> tuple[float, float]:
    """Joint 7 as the pinch closes on the wall ``off`` round from the handle at ``phi0``
    (about the axis ``c``, radius ``r_wall``; closing axis sign ``s``) and after it has
    turned the cup by ``delta``. The hand's yaw is shared between joint 7 and joint 1,
    and joint 1 follows the hand's bearing from the base (measured: a 30 deg bearing
    change moved joint 7 30 deg more than the yaw alone says)."""
    def at(phi):
        return c[:2] + r_wall * np.array([math.cos(phi), math.sin(phi)])

    q7_start, q7_end = _wrist_sweep(obs, phi0 + off, s, delta)
    start_shift = _wrap(_bearing(obs, at(phi0 + off)) - _bearing(obs, obs.X_WE[:3, 3]))
    turn_shift = _wrap(_bearing(obs, at(phi0 + off + delta)) - _bearing(obs, at(phi0 + off)))
    return q7_start + start_shift, q7_end + start_shift + turn_shift


# Joint 7's prediction misses what the arm's other joints take up as it reaches and
# turns, so a pinch plans this far inside the limit (166 deg).
PINCH_Q7_RANGE = math.radians(140)
PINCH_LONG_WAY = math.radians(40)  # a turn this close to half a circle may go the long way
PINCH_SHORTFALL = math.radians(30)  # the most a turn stops early where the wrist runs out
# joint 7's mean speed while the hand comes to the pinch (rad/s): a minimum-jerk move
# peaks at 1.9 times it, and the arm's other joints add up to ~30% (measured), which
# keeps a long spin under joint 7's 2.61 rad/s limit
WRIST_SPIN_SPEED = 0.9


def _pinch_grip(obs, c, r_wall: float, phi0: float, goal: float, yaw_bias: float) -> tuple[float, float, float]:
    """How the pinch turns the cup from the handle's ``phi0`` to ``goal`` (world yaws from
    the cup's axis ``c``, whose wall is ``r_wall`` from it): (the turn, radians; where the
    fingers take the wall, radians from the handle; the closing axis's sign, +/-1). The
    fingers take the wall behind the handle as it turns (ahead of it the cup lags the
    hand and the turn falls short), ``PINCH_FROM_HANDLE`` from it, or
    ``PINCH_NEAR_HANDLE`` where only that fits.

    One continuous rule: the shorter way round, or, for a turn of nearly half a circle,
    the longer one (the wrist turns with the cup, and a long turn fits only some
    starts); of the grips, one whose whole sweep keeps joint 7 within
    ``PINCH_Q7_RANGE`` (where none makes the whole turn, the turn stops up to
    ``PINCH_SHORTFALL`` early: a person turns as far as the wrist goes), and of those
    the one that spins the wrist least on the way in (a long spin trips joint 7's speed
    limit) and ends nearest the comfortable wrist yaw."""
    short = float(_wrap(goal - phi0))
    turns = [short]
    if abs(short) > np.pi - PINCH_LONG_WAY:
        turns.append(short - math.copysign(2 * np.pi, short))
    q7_now, comfort = float(obs.q[6]), comfortable_q7(yaw_bias)
    best = None
    for delta in turns:
        for near, from_handle in enumerate((PINCH_FROM_HANDLE, PINCH_NEAR_HANDLE)):
            off = -math.copysign(from_handle, delta)
            for s in (1.0, -1.0):
                q7_start, q7_end = _pinch_sweep(obs, c, r_wall, phi0, off, s, delta)
                end = float(np.clip(q7_end, -PINCH_Q7_RANGE, PINCH_Q7_RANGE))
                shortfall = abs(q7_end - end)
                over = max(abs(q7_start) - PINCH_Q7_RANGE, shortfall - PINCH_SHORTFALL)
                cost = abs(q7_start - q7_now) + abs(end - comfort) + abs(delta) - abs(short) + shortfall
                key = (over > 0, max(over, 0.0), shortfall > 0, near, cost)
                if best is None or key < best[0]:
                    best = (key, (delta - math.copysign(min(shortfall, PINCH_SHORTFALL), delta), off, s))
    return best[1]


GRASP_SIDE = 1.0  # how the dragged handle is always grasped: fingers along +tangent
REGRASP_RISE = 0.04  # m the open hand first rises off the bar to take that grasp


def _plan_rotate_and_grasp(aff: str, center: str, obj: str, yaw_bias: float = 0.6):
    """Rotate and grasp by a drag (T3: the teapot's body is solid; T1 pinches the cup,
    ``_plan_pinch_rotate_and_grasp``): straddle the handle's outer bar with the open
    fingers, drag it round the object's axis (by contact: the gripper stays below the grasp
    command, so nothing welds) until it points where ``_turn_goal`` says (in its frame),
    then close on it and lift.

    The strategy is one continuous rule, the same in every demonstration: the shorter
    way round, and of the two finger orientations the one that keeps joint 7 inside its
    range over the whole sweep and ends nearest the comfortable wrist yaw (bearing +
    ``yaw_bias``). The handle is always grasped the same way round (``GRASP_SIDE``, the
    comfortable one): where the drag needed the other orientation, the open hand rises
    off the bar, comes over the handle as at the homed start (a half turn of the wrist
    in place runs the arm into joint 4's limit) and comes down the other way round. The
    later sub-tasks see only the tool's pose, never the hand's, so two grasps of one
    teapot would give them two hand poses for one state (issue 15: the learned pour spun
    the wrist half a circle at its first step)."""
    def plan(obs, rng, ctx):
        st = _style(rng)
        c0 = obs.affordances[center][:3, 3]
        phi0 = _handle_bearing(obs, aff, center)
        delta = _wrap(_turn_goal(obs, aff, obj, rng) - phi0)
        ctx["goal"] = phi0 + delta
        r_bar = float(np.linalg.norm((obs.affordances[aff][:3, 3] - c0)[:2]))
        sgn = 1.0 if delta >= 0 else -1.0

        side_sign = _turning_side(obs, phi0 + np.pi / 2, delta, yaw_bias)  # fingers tangential

        def at(o, phi, dz=0.0, side=side_sign):
            c = o.affordances[center][:3, 3]
            p = c + r_bar * np.array([math.cos(phi), math.sin(phi), 0.0])
            p[2] = o.affordances[aff][2, 3] + dz
            return _hand_down(side * np.array([-math.sin(phi), math.cos(phi), 0.0]), p)

        ctx["phi"] = phi0

        def drag(o):
            _advance_turn(ctx, ctx["goal"] + sgn * HOOK_LEAD)
            return at(o, ctx["phi"])

        def grasp(o):
            X = at(o, _handle_bearing(o, aff, center), side=GRASP_SIDE)
            X[2, 3] += dz
            return X

        def off_bar(o):  # the open hand straight up off the bar
            return at(o, _handle_bearing(o, aff, center), REGRASP_RISE)

        dz, pre_h, side, lift = _handle_grasp_style(rng)
        turn = _turn_phase(drag, HOOK_GRIP, abs(delta) / TURN_SPEED + 4.0, ctx, aff, center)
        ctx["regrasp"] = side_sign != GRASP_SIDE
        regrasp = [  # up, over the handle as at the homed start, down the other way round
            Phase(off_bar, HOOK_GRIP, speed=st["v"] * 0.6, min_ticks=5),
            Phase(lambda o: homed_over(o.affordances[aff]), HOOK_GRIP, speed=st["v"],
                  ang_speed=st["w"], min_ticks=8),
            Phase(_offset(grasp, dz=pre_h + 0.03), HOOK_GRIP, speed=st["v"], ang_speed=st["w"],
                  min_ticks=8),
            Phase(grasp, HOOK_GRIP, speed=st["v"] * 0.45, min_ticks=5),
        ] if ctx["regrasp"] else []
        phases = [
            Phase(_offset(lambda o: at(o, phi0), dz=pre_h + 0.03, dp=side), 0.0, speed=st["v"],
                  ang_speed=st["w"], noise=st["noise"], min_ticks=12),
            Phase(lambda o: at(o, phi0, pre_h), 0.0, speed=st["v"] * 0.6, min_ticks=5),
            _pause(ctx, rng, st, 0.0),
            Phase(lambda o: at(o, phi0), 0.0, duration=pre_h / (st["v"] * 0.45), min_ticks=8),
            Phase(lambda o: at(o, phi0), HOOK_GRIP, duration=0.4, min_ticks=3),  # settle on the bar
            turn,
            *regrasp,
            Phase(grasp, HOOK_GRIP, duration=rng.uniform(0.6, 0.9), min_ticks=6),
            Phase(grasp, lambda a: HOOK_GRIP + (1 - HOOK_GRIP) * a,
                  duration=rng.uniform(0.5, 0.8), min_ticks=4),
            Phase(grasp, 1.0, duration=rng.uniform(0.2, 0.4), min_ticks=2),
        ]
        return phases + _lift(ctx, rng, st, lift)
    return plan


PINCH_FROM_HANDLE = math.radians(60)  # the pinch grips the wall this far round from the handle
PINCH_NEAR_HANDLE = math.radians(45)  # or this far, where only that keeps joint 7 in range
RIM_FROM_BAR = 0.033  # handle bar to the middle of the wall, radially (cups: 28-38 mm)


def _plan_pinch_rotate_and_grasp(aff: str, center: str, rim: str, obj: str, yaw_bias: float = 0.6):
    """Rotate and grasp a hollow object (the cup, T1) by a pinch: the open fingers come
    down over the wall 60 deg round from the handle (45 where only that keeps the wrist in
    range), on the side it turns away from, one finger inside and one outside, closing
    radially; the closed hand turns the object about its axis by friction alone (only a
    grasp of the handle attaches anything in the simulator) until the handle points
    where ``layouts.TURNED_HANDLE`` says; then it lets go, rises over the rim and grasps
    the handle from above.

    A pinch holds however the object slides, where the open fingers dragging the
    handle's 1 cm bar (``_plan_rotate_and_grasp``) lose it at a centimetre's error: the
    wall sits anywhere in the 8 cm between the fingers. One continuous rule, as there:
    the shorter way round, and the grip that keeps joint 7 in range (``_pinch_grip``)."""
    def plan(obs, rng, ctx):
        st = _style(rng)
        c0 = obs.affordances[center][:3, 3]
        phi0 = _handle_bearing(obs, aff, center)
        r_wall = float(np.linalg.norm((obs.affordances[aff][:3, 3] - c0)[:2])) - RIM_FROM_BAR
        delta, off, side_sign = _pinch_grip(obs, c0, r_wall, phi0, _turn_goal(obs, aff, obj, rng), yaw_bias)
        ctx["goal"] = phi0 + delta
        z_pinch = obs.affordances[aff][2, 3] + rng.uniform(-0.004, 0.004)
        z_over_rim = obs.affordances[rim][2, 3] + 0.03

        def pinch(c, phi, z=None):
            """The pinch on the wall while the handle is at ``phi`` round the axis ``c``."""
            u = np.array([math.cos(phi + off), math.sin(phi + off), 0.0])
            p = c + r_wall * u
            p[2] = z_pinch if z is None else z
            return _hand_down(side_sign * u, p)

        def start(o, dz=0.0):
            return pinch(o.affordances[center][:3, 3], phi0, z_pinch + dz)

        ctx["phi"] = phi0

        def turn(o):  # about the axis where it stood as the fingers closed
            c = ctx.setdefault("axis", o.affordances[center][:3, 3].copy())
            _advance_turn(ctx, ctx["goal"])
            return pinch(c, ctx["phi"])

        def grasp(o):  # from above, fingers tangential; the side that keeps joint 7 in range
            X_WA = o.affordances[aff]
            phi = _handle_bearing(o, aff, center)
            if "grasp_side" not in ctx:  # chosen once, from the wrist the turn left
                ctx["grasp_side"] = _turning_side(o, phi + np.pi / 2, 0.0, yaw_bias)
            tangent = np.array([-math.sin(phi), math.cos(phi), 0.0])
            return _hand_down(ctx["grasp_side"] * tangent, X_WA[:3, 3] + [0.0, 0.0, dz])

        def over_handle(o):
            X = grasp(o)
            X[2, 3] = max(X[2, 3] + 0.03, z_over_rim)
            return X

        dz, pre_h, side, lift = _handle_grasp_style(rng)
        turning = _turn_phase(turn, 1.0, abs(delta) / TURN_SPEED + 3.0, ctx, aff, center)
        spin = abs(_pinch_sweep(obs, c0, r_wall, phi0, off, side_sign, delta)[0] - float(obs.q[6]))
        phases = [
            Phase(_offset(start, dz=pre_h + 0.03, dp=side), 0.0, speed=st["v"],
                  ang_speed=st["w"], noise=st["noise"], min_ticks=12,
                  min_duration=spin / WRIST_SPIN_SPEED),
            Phase(lambda o: start(o, pre_h), 0.0, speed=st["v"] * 0.6, min_ticks=5),
            _pause(ctx, rng, st, 0.0),
            Phase(start, 0.0, duration=pre_h / (st["v"] * 0.45), min_ticks=8),
            Phase(start, 1.0, duration=0.5, min_ticks=4),  # pinch the wall
            turning,
            Phase(lambda o: pinch(ctx["axis"], ctx["phi"]), 0.0, duration=0.5, min_ticks=4),  # let go
            Phase(lambda o: pinch(ctx["axis"], ctx["phi"], z_over_rim), 0.0, speed=st["v"] * 0.6,
                  min_ticks=5),
            Phase(over_handle, 0.0, speed=st["v"], ang_speed=st["w"], min_ticks=8),
            Phase(grasp, 0.0, speed=st["v"] * 0.45, min_ticks=5),
            Phase(grasp, lambda a: a, duration=rng.uniform(0.5, 0.8), min_ticks=4),
            Phase(grasp, 1.0, duration=rng.uniform(0.2, 0.4), min_ticks=2),
        ]
        return phases + _lift(ctx, rng, st, lift)
    return plan


# ---------------------------------------------------------------- T2 / T5: placements
WRIST_EASY = math.radians(100)  # |joint 7| a placement keeps the wrist within while carrying


def _plan_place(obj_base: str, target: str, clearance: float, max_off: float):
    """Carry the held object over ``target``, lower it, release it, lift off and unwind
    the wrist. The grasp is kept, but a wrist wound past WRIST_EASY by the grasp (a
    long rotate-and-grasp) is eased back by turning the held object about the vertical,
    which placing on a round saucer or a spot allows."""
    def plan(obs, rng, ctx):
        st = _style(rng)
        X_EB = invert_pose(obs.X_WE) @ obs.affordances[obj_base]  # EE -> object base
        q7 = float(obs.q[6])
        ease = math.copysign(max(0.0, abs(q7) - WRIST_EASY), q7)  # +yaw turns joint 7 down
        R_E = so3.rotation_about([0, 0, 1], ease) @ obs.X_WE[:3, :3]
        off = rng.uniform(-max_off, max_off, 3)
        off[2] = 0
        hover = rng.uniform(0.05, 0.09)

        def ee_for_base(o, h):
            p_goal = o.affordances[target][:3, 3] + off + np.array([0, 0, h])
            # EE pose putting the held object's base at p_goal with the grasp kept
            p = p_goal - R_E @ X_EB[:3, 3]
            return make_pose(R_E, p)

        up = obs.X_WE.copy()
        up[2, 3] += rng.uniform(0.04, 0.08)
        release_h = clearance + rng.uniform(0.0, 0.004)
        phases = [
            Phase(_const(up), 1.0, speed=st["v"] * 0.7, min_ticks=5),
            Phase(lambda o: ee_for_base(o, hover + 0.04), 1.0, speed=st["v"],
                  noise=st["noise"], min_ticks=10),
            Phase(lambda o: ee_for_base(o, hover), 1.0, speed=st["v"] * 0.5, min_ticks=5),
            _pause(ctx, rng, st, 1.0),
            Phase(lambda o: ee_for_base(o, release_h), 1.0, duration=hover / (st["v"] * 0.4),
                  min_ticks=8),
            Phase(lambda o: ee_for_base(o, release_h), lambda a: 1 - a,
                  duration=rng.uniform(0.4, 0.7), min_ticks=4),
        ]

        def retreat(o):
            X = ctx.setdefault("retreat_from", o.X_WE.copy()).copy()
            X[2, 3] += ctx.setdefault("retreat_h", rng.uniform(0.07, 0.11))
            return X

        def unwind(o):
            # clear of the object, turn the empty hand back to the homed start's joint 7,
            # as an operator does before the next grasp
            if "unwind_to" not in ctx:
                X = retreat(o)
                turn = float(o.q[6]) - math.pi / 4
                X[:3, :3] = so3.rotation_about([0, 0, 1], turn) @ X[:3, :3]
                ctx["unwind_to"] = X
            return ctx["unwind_to"].copy()
        phases.append(Phase(retreat, 0.0, duration=rng.uniform(1.0, 1.5), min_ticks=8))
        phases.append(Phase(unwind, 0.0, ang_speed=0.9, min_ticks=3))
        return phases
    return plan


# ---------------------------------------------------------------- T4: pour
POUR_LEAVE = (0.08, 0.04)  # metres aside and up that the poured teapot leaves the cup
POUR_RISE = 0.03  # metres the spout rises while the cup fills (the height tells how much is in)
THROW_PER_RISE = 0.4  # metres back per metre up that keep the longer-falling stream in the cup


def _plan_pour(obs, rng, ctx):
    st = _style(rng)
    X_ES = invert_pose(obs.X_WE) @ obs.tools["teapot_spout"]
    X_SE = invert_pose(X_ES)
    R_S0 = obs.tools["teapot_spout"][:3, :3].copy()
    h = R_S0[:, 0].copy()
    h[2] = 0
    h /= np.linalg.norm(h)
    axis = np.cross([0.0, 0.0, 1.0], h)  # +angle lowers the spout
    above = rng.uniform(0.02, 0.03)
    back = rng.uniform(0.018, 0.024)  # the stream's throw, as an operator learns it
    ramp = math.radians(rng.uniform(1.0, 1.4)) * CONTROL_DT  # tilt per tick while it flows
    target_ml = rng.uniform(115.0, 140.0)
    ctx["tilt"], ctx["flowing"] = 0.0, False

    def spout_goal(o, tilt, filled=0.0):
        # ``filled`` (share of the target in the cup) raises the spout: a pour held at one
        # pose looks the same with the cup empty and full, and a state-based policy could
        # not tell when to stop
        rise = filled * POUR_RISE
        p = (o.affordances["cup_center"][:3, 3] - (back + THROW_PER_RISE * rise) * h
             + np.array([0, 0, above + rise]))
        R = so3.rotation_about(axis, tilt) @ R_S0
        return make_pose(R, p) @ X_SE

    def pour_goal(o):
        # tilt quickly until tea flows, then on slowly and steadily (never holding), to the
        # target amount: the pot drains to about the level its tilt leaves above the spout,
        # so the tilt, which is in the state, tells how much has been poured
        if o.scene["tea_flow_ml_s"] > 0:
            ctx["flowing"] = True
        step = ramp if ctx["flowing"] else math.radians(rng.uniform(0.6, 1.2))
        ctx["tilt"] = min(ctx["tilt"] + step, math.radians(85))
        return spout_goal(o, ctx["tilt"], min(1.0, o.scene["tea_in_cup_ml"] / target_ml))

    lift = obs.X_WE.copy()
    lift[2, 3] += rng.uniform(0.05, 0.08)
    start_tilt = math.radians(rng.uniform(12, 18))
    pour = Phase(pour_goal, 1.0, duration=20.0, min_ticks=1)
    pour.track = True
    pour.done_when = lambda o: o.scene["tea_in_cup_ml"] >= target_ml

    # aside = the oriented frame's y at the start (x: from the cup toward the spout)
    to_spout = obs.tools["teapot_spout"][:2, 3] - obs.affordances["cup_center"][:2, 3]
    aside = np.array([-to_spout[1], to_spout[0], 0.0]) / np.linalg.norm(to_spout)

    def leave_cup(o):
        X = spout_goal(o, 0.0, 1.0)
        X[:3, 3] += POUR_LEAVE[0] * aside + np.array([0, 0, POUR_LEAVE[1]])
        return X

    def start_tilt_goal(o):
        ctx["tilt"] = start_tilt
        return spout_goal(o, start_tilt)

    return [
        Phase(_const(lift), 1.0, speed=st["v"] * 0.6, min_ticks=5),
        Phase(_offset(lambda o: spout_goal(o, 0.0), dz=0.05), 1.0, speed=st["v"],
              noise=st["noise"], min_ticks=10),
        Phase(lambda o: spout_goal(o, 0.0), 1.0, speed=st["v"] * 0.5, min_ticks=6),
        Phase(start_tilt_goal, 1.0, speed=st["v"] * 0.5, ang_speed=0.6, min_ticks=8),
        pour,
        # set the teapot upright while moving it up and aside: upright over the cup is where
        # the tilt began, and a state-based policy back there could not tell (the tea in the
        # cup is in no state) whether it had poured yet
        Phase(leave_cup, 1.0, duration=rng.uniform(1.4, 1.8), min_ticks=8),
        Phase(leave_cup, 1.0, duration=rng.uniform(0.5, 0.8), min_ticks=5),
    ]


# ---------------------------------------------------------------- T6 / T7: spoon
STIR_END_DEPTH = 0.008  # the scoop's depth below the rim as the stir ends (it counts below 0.004)
LEAVE_SHIFT = 0.03  # the stirred spoon leaves the cup this far toward where it is laid


def _spoon_pose_for_scoop(o, X_ES, p_scoop, heading, tilt):
    """EE pose that puts the scoop at p_scoop, the spoon's x along ``heading``
    (horizontal) pitched down by ``tilt`` (scoop lower than the handle)."""
    z = np.array([0.0, 0.0, 1.0])
    x = heading / np.linalg.norm(heading)
    y = np.cross(z, x)
    R0 = np.column_stack([x, y, z])
    R = so3.rotation_about(y, tilt) @ R0
    return make_pose(R, p_scoop) @ invert_pose(X_ES)


def _plan_t6(obs, rng, ctx):
    # grasp the standing spoon square to its flat side and lift it straight up: the
    # scoop leaves the sugar level enough (< 30 degrees) to keep its load
    return _plan_handle_grasp("spoon_handle", normal=True)(obs, rng, ctx)


def _plan_t7(obs, rng, ctx):
    st = _style(rng)
    X_ES = invert_pose(obs.X_WE) @ obs.tools["spoon_scoop"]
    h = obs.tools["spoon_scoop"][:3, 0].copy()
    h[2] = 0
    h /= np.linalg.norm(h)
    carry_tilt = math.radians(rng.uniform(12, 18))
    stir_tilt = math.radians(rng.uniform(46, 50))
    depth = rng.uniform(0.018, 0.024)
    radius = rng.uniform(0.010, 0.012)  # 7-9 mm drew circles the learned stir kept missing
    revs = rng.uniform(3.0, 3.6)  # room above the predicate's 2 for a policy that stirs slower
    period = rng.uniform(1.2, 1.6)
    # one stirring strategy for every demonstration: counter-clockwise seen from above,
    # starting on the side of the cup the spoon comes from (the oriented frame's +x)
    direction = 1.0
    to_tool = obs.tools["spoon_scoop"][:2, 3] - obs.affordances["cup_center"][:2, 3]
    phase0 = math.atan2(to_tool[1], to_tool[0]) + rng.uniform(-0.2, 0.2)

    def at_cup(o, dz, tilt, ang=None):
        c = o.affordances["cup_center"][:3, 3].copy()
        p = c + np.array([0, 0, dz])
        if ang is not None:
            p[:2] += radius * np.array([math.cos(ang), math.sin(ang)])
        return _spoon_pose_for_scoop(o, X_ES, p, h, tilt)

    stir_T = revs * period
    n_stir = int(math.ceil(stir_T / CONTROL_DT))
    ctx["stir_k"] = 0

    def stir(o):
        # spiral up while stirring: the scoop's height tells how far the stir has got, where
        # a flat circle comes back to the same states every revolution
        ctx["stir_k"] += 1
        f = min(ctx["stir_k"], n_stir) / n_stir
        ang = phase0 + direction * 2 * np.pi * f * revs
        return at_cup(o, -depth + f * (depth - STIR_END_DEPTH), stir_tilt, ang)

    # lay the spoon along a chord of the saucer beside the cup so that the scoop and
    # the spoon's centre of mass both rest on the saucer (the handle overhangs). The
    # operator picks the side of the cup and a small turn of the spoon that keep the
    # spoon clear of the cup (radius judged from the handle's distance) and its handle,
    # and the hand clear of the teapot.
    chord = rng.uniform(0.030, 0.034)  # half the scoop-to-COM distance (~0.064 m)
    gap = rng.uniform(0.020, 0.024)

    def choose_spot(o, c):
        axis = o.affordances["cup_center"][:3, 3].copy()
        axis[2] = c[2]
        handle = o.affordances["cup_handle"][:3, 3].copy()
        handle[2] = c[2]
        r_cup = np.linalg.norm(handle - axis) - 0.026  # a handle sticks out >= 26 mm
        pot = [o.affordances["teapot_base"][:3, 3], o.tools["teapot_spout"][:3, 3],
               o.affordances["teapot_handle"][:3, 3]]
        pot = [np.array([q[0], q[1], c[2]]) for q in pot]
        best = None
        for turn in (0.0, 0.35, -0.35, 0.7, -0.7):
            hd = so3.rotation_about([0, 0, 1], turn) @ h
            right = np.array([hd[1], -hd[0], 0.0])
            for sd in (right, -right):
                mid = axis + sd * (r_cup + gap)  # chord middle, beside the cup
                mid -= hd * float((mid - c) @ hd)  # centre the chord on the saucer
                scoop, com = mid + hd * chord, mid - hd * chord
                hand = scoop - hd * SPOON_SCOOP
                on = max(np.linalg.norm(scoop - c), np.linalg.norm(com - c))
                cup_clear = min(np.linalg.norm(handle - hand), np.linalg.norm(handle - mid))
                pot_clear = min(np.linalg.norm(q - hand) for q in pot)
                score = (min(cup_clear, 0.08) + min(pot_clear, 0.16) - 0.02 * abs(turn)
                         - 10.0 * max(0.0, on - 0.076))
                if best is None or score > best[0]:
                    best = (score, scoop - c, hd)
        return best[1], best[2]

    def spot(o):
        """Where the scoop is laid, from the saucer's centre, and the spoon's heading there
        (chosen once, when first needed)."""
        if "spot" not in ctx:
            ctx["spot"], ctx["heading"] = choose_spot(o, o.affordances["saucer_center"][:3, 3])
        return ctx["spot"], ctx["heading"]

    def place(o, dz):
        offset, heading = spot(o)
        p = o.affordances["saucer_center"][:3, 3] + offset + np.array([0, 0, dz])
        return _spoon_pose_for_scoop(o, X_ES, p, heading, 0.0)

    def leave_cup(o):
        offset, _ = spot(o)
        toward = offset[:2] / np.linalg.norm(offset[:2])
        X = at_cup(o, 0.08, 0.0)
        X[:2, 3] += LEAVE_SHIFT * toward
        return X

    rel_h = ob.SPOON_THICK / 2 + 0.003 + rng.uniform(0.0, 0.004)
    stir_phase = Phase(stir, 1.0, duration=stir_T, min_ticks=n_stir)
    stir_phase.track = True
    return [
        Phase(lambda o: at_cup(o, 0.08, carry_tilt), 1.0, speed=st["v"], ang_speed=st["w"],
              noise=st["noise"], min_ticks=12),
        # tilt into the stirring pose at 0.3 rad/s: the tilted spoon puts the wrist near
        # its singularity (joint 6 ~ 160 deg), where 0.6 rad/s drove joint 5 to its
        # velocity limit whenever the spoon's heading lay beyond the demonstrated range
        Phase(lambda o: at_cup(o, 0.05, stir_tilt), 1.0, speed=st["v"] * 0.5,
              ang_speed=0.3, min_ticks=8),
        Phase(lambda o: at_cup(o, -depth, stir_tilt, phase0), 1.0, speed=st["v"] * 0.35,
              min_ticks=8),
        stir_phase,
        # leave the cup rising, levelling and moving toward the saucer spot: the tilted pose
        # over the cup is where the dip began, and a state-based policy that met it again
        # after the stir could not tell whether it had stirred yet
        Phase(leave_cup, 1.0, speed=st["v"] * 0.4, ang_speed=0.3, min_ticks=8),
        Phase(lambda o: place(o, 0.06), 1.0, speed=st["v"], ang_speed=0.45,
              noise=st["noise"], min_ticks=12),
        Phase(lambda o: place(o, rel_h), 1.0, speed=st["v"] * 0.4, min_ticks=8),
        Phase(lambda o: place(o, rel_h), lambda a: 1 - a, duration=rng.uniform(0.4, 0.7),
              min_ticks=4),
        Phase(lambda o: place(o, rel_h + 0.08), 0.0, duration=rng.uniform(1.0, 1.4),
              min_ticks=8),
    ]


PLANNERS = {
    "T1": _plan_pinch_rotate_and_grasp("cup_handle", "cup_base", "cup_center", "cup"),
    "T2": _plan_place("cup_base", "saucer_center", clearance=0.006, max_off=0.006),
    "T3": _plan_rotate_and_grasp("teapot_handle", "teapot_base", "teapot", yaw_bias=0.6 + np.pi / 2),
    "T4": _plan_pour,
    "T5": _plan_place("teapot_base", "teapot_place", clearance=0.006, max_off=0.01),
    "T6": _plan_t6,
    "T7": _plan_t7,
}


def make_demonstrator(task: str, rng: np.random.Generator | None = None) -> Demonstrator:
    """Scripted demonstrator for sub-task ``task`` ('T1'..'T7')."""
    if task not in PLANNERS:
        raise ValueError(f"unknown sub-task {task!r}; expected one of {tuple(PLANNERS)}")
    if rng is None:
        rng = np.random.default_rng()
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy Generator, got {type(rng).__name__}")
    return Demonstrator(task, rng, PLANNERS[task])
