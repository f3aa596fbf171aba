"""Scripted, human-like demonstrators: the machinery and the shared pieces of the plans.

Each sub-task's own plan is its module's ``plan`` (``afford.sim.subtasks``);
``afford.sim.subtasks.make_demonstrator`` builds a :class:`Demonstrator` from it. Here:
the phases and their runner, and what several plans share (the operator's style, a
handle grasp from above, the turn of a handle, a placement). A demonstrator sees only the observation (true object poses, the EE pose, the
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
from afford.sim.catalog import CONTROL_DT
from afford.sim.layouts import TURNED_HANDLE

DOWN = np.array([0.0, 0.0, -1.0])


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

    def replan(self) -> None:
        """Plan the sub-task afresh on the next ``act``, from where the hand is then (as a
        person redoes what a disturbance undid), keeping only what its start fixed (the
        direction a turn's goal is measured from, ``TURNED_FROM``)."""
        self.phases, self.i, self.done = None, 0, False
        self.ctx = {k: v for k, v in self.ctx.items() if k == TURNED_FROM}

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


def const_goal(X):
    X = X.copy()
    return lambda obs: X


def offset_goal(fn, dz=0.0, dp=None):
    def g(obs):
        X = fn(obs).copy()
        X[2, 3] += dz
        if dp is not None:
            X[:3, 3] += dp
        return X
    return g


def operator_style(rng):
    """Per-episode operator style: speed factor, pauses, noise level."""
    return {
        "v": rng.uniform(0.10, 0.18),
        "w": rng.uniform(0.7, 1.1),
        "noise": rng.uniform(0.0005, 0.0015),
        "pause": lambda: rng.uniform(0.0, 0.5),
    }


def pause(ctx, rng, st, gripper):
    """Hold the last commanded pose for a random moment (operator hesitation)."""
    return Phase(None, gripper, duration=st["pause"](), min_ticks=1)


# ---------------------------------------------------------------- handle grasps and turns (T1, T3, T6)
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


def lift_phases(ctx, rng, st, lift: float) -> list:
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


def plan_handle_grasp(aff: str, yaw_bias: float = 0.6, normal: bool = False):
    """Grasp the handle A from above; ``normal`` tips the gripper onto A's z (the
    standing spoon), so the object sits in the hand as if it had been lying flat.
    The hand first comes over A as at the homed start, so the grasp is made from the
    same posture whatever an earlier sub-task left (a composite's wrist may be wound)."""
    def plan(obs, rng, ctx):
        st = operator_style(rng)
        X_grasp0 = topdown_grasp(obs.affordances[aff], obs.X_WE, yaw_bias)
        if normal:
            X_grasp0 = _tilt_to_normal(X_grasp0, obs.affordances[aff])
        dz, pre_h, side, lift = handle_grasp_style(rng)

        def grasp(o):
            X = topdown_grasp(o.affordances[aff], o.X_WE)
            X[:3, :3] = X_grasp0[:3, :3]  # keep the chosen yaw branch
            X[2, 3] += dz
            return X

        over = homed_over(obs.affordances[aff])
        phases = [
            Phase(const_goal(over), 0.0, speed=st["v"], ang_speed=st["w"], min_ticks=5),
            Phase(offset_goal(grasp, dz=pre_h + 0.03, dp=side), 0.0, speed=st["v"],
                  ang_speed=st["w"], noise=st["noise"], min_ticks=12),
            Phase(offset_goal(grasp, dz=pre_h), 0.0, speed=st["v"] * 0.6, min_ticks=5),
            pause(ctx, rng, st, 0.0),
            Phase(grasp, 0.0, duration=pre_h / (st["v"] * 0.45), min_ticks=8),
            Phase(grasp, lambda a: a, duration=rng.uniform(0.5, 0.8), min_ticks=4),
            Phase(grasp, 1.0, duration=rng.uniform(0.2, 0.4), min_ticks=2),
        ]
        return phases + lift_phases(ctx, rng, st, lift)
    return plan


def wrap(a: float) -> float:
    return (a + np.pi) % (2 * np.pi) - np.pi


def handle_bearing(obs, aff: str, center: str) -> float:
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


def handle_grasp_style(rng) -> tuple:
    """A handle grasp's per-episode offsets: height ``dz`` at the bar, the pre-grasp
    height ``pre_h``, a horizontal ``side`` offset on the way down, the ``lift``."""
    dz = rng.uniform(-0.003, 0.003)
    pre_h = rng.uniform(0.07, 0.12)
    side = rng.normal(0, 0.01, 3)
    side[2] = 0
    return dz, pre_h, side, rng.uniform(0.06, 0.10)


def advance_turn(ctx, target: float):
    """One tick of the turn: ``ctx["phi"]`` (where the hand takes the handle) moves
    toward ``target`` at ``TURN_SPEED``."""
    step = TURN_SPEED * CONTROL_DT
    ctx["phi"] += float(np.clip(target - ctx["phi"], -step, step))


def turn_phase(goal, gripper: float, duration: float, ctx, aff: str, center: str) -> Phase:
    """The turn: ``goal`` is commanded as it moves, until the handle is within
    ``TURN_DONE`` of ``ctx["goal"]`` (or ``duration`` runs out)."""
    ph = Phase(goal, gripper, duration=duration, min_ticks=3)
    ph.track = True
    ph.done_when = lambda o: abs(wrap(handle_bearing(o, aff, center) - ctx["goal"])) < TURN_DONE
    return ph


TURNED_FROM = "turned_from"  # ctx key: the direction a turn's goal is measured from (turn_goal)
# ctx key: the turn goes on until the handle, not the hand, is at the goal (a slip
# demonstration's: SlipDemonstrator); the plain demonstrator's hand stops where its plan ends
FOLLOW_HANDLE = "follow_handle"


def turn_goal(obs, aff: str, obj: str, rng, ctx: dict | None = None) -> float:
    """Where (world yaw from the object's axis) T1's and T3's turns leave the handle.

    Set in the policy's own frame: ``TURNED_HANDLE`` (given relative to the robot's
    bearing) measured from the horizontal direction from the handle to the hand, the
    oriented frame's x-axis at t0. Both start homed, short of the object, so that
    direction points back toward the robot; the two differ by up to about 20 deg for
    the cup (its handle is 7 cm off its axis) and 50 for the teapot (10.5 cm). A goal
    from the robot's bearing would differ from demonstration to demonstration by that
    much in the frame, where the policy cannot see why (measured: the learned T3 turned
    the teapot a median 25 deg from the demonstrator's goal on the same layout).

    The direction is noted in ``ctx`` (under ``TURNED_FROM``) the first time: a plan made
    again later in the sub-task (:meth:`Demonstrator.replan`, the hand then over the
    object) turns toward the goal the sub-task began with, which is also what its success
    predicate measures from (``predicates.note_turn_start``)."""
    d = obs.X_WE[:3, 3] - obs.affordances[aff][:3, 3]
    toward = math.atan2(d[1], d[0])
    if ctx is not None:
        toward = ctx.setdefault(TURNED_FROM, toward)
    return toward + TURNED_HANDLE[obj] - np.pi + rng.uniform(-0.08, 0.08)


def hand_down(y_dir: np.ndarray, p) -> np.ndarray:
    """A hand pointing down at ``p`` whose fingers close along the horizontal ``y_dir``."""
    return make_pose(np.column_stack([np.cross(y_dir, DOWN), y_dir, DOWN]), p)


def wrist_sweep(obs, closing_yaw: float, s: float, delta: float) -> tuple[float, float]:
    """Joint 7 where a down-pointing hand closes along ``s`` times ``closing_yaw``, and
    after it then turns by ``delta`` about the vertical (the hand turns with the object)."""
    y = s * np.array([math.cos(closing_yaw), math.sin(closing_yaw), 0.0])
    x = np.cross(y, DOWN)
    q7_start = predicted_q7(float(obs.q[6]), obs.X_WE, math.atan2(x[1], x[0]))
    return q7_start, q7_start - delta


def turning_side(obs, closing_yaw: float, delta: float, yaw_bias: float) -> float:
    """Which way (+1/-1) the fingers' closing axis points (along ``closing_yaw`` or
    against it) for a hand that then turns by ``delta`` about the vertical: the one that
    keeps joint 7 inside its range over the whole sweep and ends nearest the
    comfortable wrist yaw (bearing + ``yaw_bias``)."""
    best = None
    for s in (1.0, -1.0):
        q7_start, q7_end = wrist_sweep(obs, closing_yaw, s, delta)
        margin = math.radians(155) - max(abs(q7_start), abs(q7_end))
        cost = abs(q7_end - comfortable_q7(yaw_bias))
        key = (margin < 0, -margin if margin < 0 else cost)
        if best is None or key < best[0]:
            best = (key, s)
    return best[1]


def bearing_from_base(obs, p) -> float:
    d = np.asarray(p)[:2] - obs.X_WB[:2, 3]
    return math.atan2(d[1], d[0])


# ---------------------------------------------------------------- placements (T2, T5)
WRIST_EASY = math.radians(100)  # |joint 7| a placement keeps the wrist within while carrying


def plan_place(obj_base: str, target: str, clearance: float, max_off: float):
    """Carry the held object over ``target``, lower it, release it, lift off and unwind
    the wrist. The grasp is kept, but a wrist wound past WRIST_EASY by the grasp (a
    long rotate-and-grasp) is eased back by turning the held object about the vertical,
    which placing on a round saucer or a spot allows."""
    def plan(obs, rng, ctx):
        st = operator_style(rng)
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
            Phase(const_goal(up), 1.0, speed=st["v"] * 0.7, min_ticks=5),
            Phase(lambda o: ee_for_base(o, hover + 0.04), 1.0, speed=st["v"],
                  noise=st["noise"], min_ticks=10),
            Phase(lambda o: ee_for_base(o, hover), 1.0, speed=st["v"] * 0.5, min_ticks=5),
            pause(ctx, rng, st, 1.0),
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


REDO_MIN_TURN = math.radians(20)  # a smaller turn is not undone (the disturbance's UNDO_MIN_TURN)


class RedoDemonstrator:
    """A demonstration that shows a redo: ``inner``, with ``obj`` turned back to its starting
    yaw once ``inner`` reaches phase ``at_phase`` (the object turned at least
    ``REDO_MIN_TURN``), then planned again from where the hand is (:meth:`Demonstrator.replan`).

    Its progress is not linear in time: :meth:`progress_knots` labels each step by where a
    plain demonstration would be, rising to the undo, dropping back to where the redo
    takes up the plan again (the first attempt's phase 1, the hand over the object) and
    rising to 1, so the states of the redo carry the progress the plain demonstrations
    give the same states (measured: linear labels cost the undisturbed T1 6 of 19;
    docs/journal.md)."""

    def __init__(self, env, inner: Demonstrator, obj: str, at_phase: int):
        self.env, self.inner, self.obj, self.at_phase = env, inner, obj, int(at_phase)
        self.yaw0: float | None = None
        self.tick = 0  # act calls so far: the index of this act's recorded step
        self.undone = False
        self.ticks: dict[str, int] = {}  # "again": first attempt's phase 1, "undo", "back": the redo's at_phase

    @property
    def done(self) -> bool:
        return self.inner.done

    def _yaw(self) -> float:
        X = self.env.body_pose(self.obj)
        return float(np.arctan2(X[1, 0], X[0, 0]))

    def act(self, obs):
        t, self.tick = self.tick, self.tick + 1
        if self.yaw0 is None:
            self.yaw0 = self._yaw()
        inner = self.inner
        if inner.phases is not None and inner.i >= 1 and not self.undone:
            self.ticks.setdefault("again", t)
        if inner.phases is not None and inner.i >= self.at_phase:
            if "undo" in self.ticks:
                self.ticks.setdefault("back", t)
            elif not self.undone:
                self.undone = True
                if abs(wrap(self.yaw0 - self._yaw())) >= REDO_MIN_TURN:
                    X = self.env.body_pose(self.obj)
                    self.env.place_object(self.obj, X[0, 3], X[1, 3], self.yaw0)
                    inner.replan()
                    self.ticks["undo"] = t
                    # this step's observation was made before the undo: hold one tick
                    return inner.X_last.copy(), float(np.clip(inner.g_last, 0.0, 1.0))
        return inner.act(obs)

    def progress_knots(self, T: int) -> list | None:
        """``[[step, progress], ...]`` over the T-step segment it demonstrated (``np.interp``
        between them), or None where nothing was undone (progress linear, as for any)."""
        k = self.ticks
        if not {"again", "undo", "back"} <= set(k) or k["back"] >= T - 1:
            return None
        again, undo, back = k["again"], k["undo"] + 1, k["back"]  # step undo+1 first sees it undone
        end = undo + (T - 1 - back)  # the last step of the plain demonstration it stands for
        return [[0, 0.0], [undo - 1, (undo - 1) / end], [undo, again / end], [back, undo / end],
                [T - 1, 1.0]]


class SlipDemonstrator:
    """A demonstration in which the object slips as the hand takes it: ``inner``, with
    ``obj`` turned about its axis by ``slip`` radians once ``inner`` reaches phase
    ``at_phase`` (T1: the fingers open round the cup's wall, about to close), as a pinch
    closing off-centre turns a cup. Its turn follows the handle (``FOLLOW_HANDLE``), so it
    turns the cup the further (or the less) by the slip; the states after it show the
    handle where the fingers did not put it. Once only: a redo planned later does not slip."""

    def __init__(self, env, inner: Demonstrator, obj: str, at_phase: int, slip: float):
        self.env, self.inner, self.obj, self.at_phase, self.slip = env, inner, obj, int(at_phase), float(slip)
        self.slipped = False
        inner.ctx[FOLLOW_HANDLE] = True

    def __getattr__(self, name):  # the rest is the inner demonstrator's (a redo wraps this)
        return getattr(self.__dict__["inner"], name)

    def act(self, obs):
        inner = self.inner
        if not self.slipped and inner.phases is not None and inner.i >= self.at_phase:
            self.slipped = True
            X = self.env.body_pose(self.obj)
            self.env.place_object(self.obj, X[0, 3], X[1, 3], _yaw(X) + self.slip)
        return inner.act(obs)
