"""Scripted demonstrations succeed, judged by the simulator's state; staged failures
are rejected by the success predicates."""

import copy
from itertools import pairwise

import numpy as np
import pytest

from afford.frames import invert_pose, rotation_angle
from afford.sim import SUBTASKS, TASK_ORDER, TeaWorld, make_demonstrator
from afford.sim.layouts import TURNED_HANDLE
from afford.sim.rollout import run_demo_episode, run_episode


@pytest.mark.parametrize("layout, seed", [("ind", 0), ("ind", 1), ("ood", 0), ("ood", 1), ("sector", 2)])
def test_full_tea_service_demo_succeeds(layout, seed):
    """All seven sub-tasks in sequence, each from where the previous one ended."""
    env = TeaWorld(layout=layout)
    r = run_demo_episode(env, TASK_ORDER, seed=seed)
    assert r.outcomes == dict.fromkeys(TASK_ORDER, "success"), r.outcomes
    assert r.measures["tea_in_cup_ml"] >= 100 and r.measures["tea_spilled_ml"] <= 10
    assert r.measures["sugar_in_cup"] and r.measures["stir_revolutions"] >= 2
    for name, n in r.ticks.items():
        assert n <= SUBTASKS[name].max_steps


@pytest.mark.parametrize("task, layout", [("T2", "ood"), ("T5", "ind"), ("T7", "ood")])
def test_isolated_subtask_start_conditions(task, layout):
    env = TeaWorld(layout=layout)
    obs = env.reset(seed=3, tasks=(task,))
    assert obs.t == 0.0
    held = {"T2": "cup", "T5": "teapot", "T7": "spoon"}[task]
    assert env.held == held
    r = run_demo_episode(env, (task,), seed=3)
    assert r.success, r.outcomes
    # the predicate starts to hold late in the demonstration, once the object is down
    # (T5 then lifts off and unwinds the wrist from the pour: its last 45%)
    assert 0.5 < r.holds_from[task] <= 1.0


@pytest.mark.parametrize("task, tool", [("T4", "teapot_spout"), ("T7", "spoon_scoop")])
def test_the_demonstration_leaves_the_cup_by_another_way_than_it_came(task, tool):
    """The pour and the stir are the demonstrations' tracked phases. Above the cup's rim,
    no pose the tool passes after them may be one it passed before them (within 1 cm and
    10 deg, relative to the cup): the tea poured and the stirring done are in no state, so
    a state-based policy back at such a pose could not tell whether it had done its work.
    (Before the demonstrations left the cup this way, 71-80% of those poses were.)"""
    env = TeaWorld(layout="ind")
    obs = env.reset(seed=0, tasks=(task,))
    demo = make_demonstrator(task, np.random.default_rng(0))
    before, after, tracked = [], [], False
    while not demo.done:
        X, g = demo.act(obs)
        phase = demo.phases[demo.i]
        obs, _ = env.step(X, g)
        X_CT = invert_pose(obs.affordances["cup_center"]) @ obs.tools[tool]
        if phase.track:
            tracked = True
        elif not tracked:
            before.append(X_CT)
        elif X_CT[2, 3] > 0.01:  # above the rim: inside the cup every pose is near the dip
            after.append(X_CT)
    assert before and len(after) >= 10
    before = np.array(before)
    near = [np.any((np.linalg.norm(before[:, :3, 3] - a[:3, 3], axis=1) < 0.01)
                   & (rotation_angle(before[:, :3, :3], a[:3, :3]) < np.radians(10))) for a in after]
    assert sum(near) <= 0.1 * len(after), f"{sum(near)} of {len(after)} poses revisit the approach"


def test_the_pour_raises_the_spout_as_the_cup_fills():
    """What T4 has poured is in the state: while the tea flows the spout climbs with the
    tea in the cup, so the spout stands about POUR_RISE higher at the end of the pour than
    where the tea began to flow, and never far below where the tea already in the cup puts
    it; and the teapot tilts further all the while (it never holds a tilt)."""
    from afford.sim.subtasks.t4_pour import POUR_RISE

    env = TeaWorld(layout="ind")
    obs = env.reset(seed=1, tasks=("T4",))
    demo = make_demonstrator("T4", np.random.default_rng(1))
    rows = []  # (tea in the cup, spout height over the cup, teapot tilt) while pouring
    while not demo.done:
        X, g = demo.act(obs)
        pouring = demo.phases[demo.i].track
        obs, _ = env.step(X, g)
        if pouring and env.tea_in_cup_ml > 0:
            rows.append((env.tea_in_cup_ml, (invert_pose(obs.affordances["cup_center"]) @ obs.tools["teapot_spout"])[2, 3],
                         env.tilt("teapot")))
    ml, z, tilt = np.array(rows).T
    assert ml[-1] >= 100 and len(rows) >= 20
    assert z[-1] - z[0] > 0.7 * POUR_RISE
    expected = z[0] + POUR_RISE * np.minimum(1.0, ml / ml[-1])  # the target is about the last amount
    assert np.all(z > expected - 0.012), np.round((z - expected)[z <= expected - 0.012], 4)
    assert np.all(np.diff(tilt) > -np.radians(0.3)) and tilt[-1] - tilt[0] > np.radians(3)


def test_holds_from_is_the_share_of_ticks_done_when_success_starts_to_last():
    from afford.sim.rollout import _holds_from

    assert _holds_from([False, False, True, True]) == 0.75
    assert _holds_from([True, False, True, True]) == 0.75  # a success that came and went counts from its return
    assert _holds_from([True, True]) == 0.5
    assert _holds_from([True, False]) is None and _holds_from([]) is None


def _run(env, demo, obs, n, edit=None):
    for _ in range(n):
        seen = edit(obs) if edit else obs
        X, g = demo.act(seen)
        obs, info = env.step(X, g)
        if demo.done:
            break
    return obs


def test_dropped_cup_fails_t1_and_t2():
    env = TeaWorld()
    obs = env.reset(seed=2, tasks=("T1",))
    obs = _run(env, make_demonstrator("T1", np.random.default_rng(2)), obs, 200)
    assert env.subtask_success("T1")
    X = obs.X_WE.copy()
    for _ in range(12):  # lift 12 cm more, then hold
        X[2, 3] += 0.01
        obs, _ = env.step(X, 1.0)
    for _ in range(15):  # let go high above the table
        obs, _ = env.step(X, 0.0)
    assert not env.subtask_success("T1")
    assert env.outcome("T1") == "dropped"
    assert not env.subtask_success("T2")


def test_tea_poured_beside_the_cup_fails_t4():
    env = TeaWorld()
    obs = env.reset(seed=1, tasks=("T4",))

    def beside(o):  # the operator mistakes where the cup is
        o = copy.copy(o)
        o.affordances = dict(o.affordances)
        X = o.affordances["cup_center"].copy()
        X[:3, 3] += [-0.12, 0.0, 0.0]
        o.affordances["cup_center"] = X
        return o

    _run(env, make_demonstrator("T4", np.random.default_rng(1)), obs, 300, beside)
    assert env.tea_spilled_ml > 50 and env.tea_in_cup_ml < 5
    assert not env.subtask_success("T4")
    assert env.outcome("T4") == "timeout"


def test_spoon_left_in_the_bowl_fails_t7():
    env = TeaWorld()
    obs = env.reset(seed=4, tasks=("T7",))

    def bowl_as_saucer(o):
        o = copy.copy(o)
        o.affordances = dict(o.affordances)
        X = o.affordances["bowl_center"].copy()
        X[2, 3] -= 0.03
        o.affordances["saucer_center"] = X
        return o

    _run(env, make_demonstrator("T7", np.random.default_rng(4)), obs, 400, bowl_as_saucer)
    for _ in range(5):
        env.step(env.observe().X_WE, 0.0)
    assert env.sugar_in_cup and env.stir_revolutions >= 2  # the rest was done
    assert env.held is None
    assert not env.subtask_success("T7")


def test_grasp_needs_both_fingers_on_the_handle():
    """Closing the gripper beside the handle does not attach the cup."""
    env = TeaWorld()
    obs = env.reset(seed=0)
    from afford.sim.demos import topdown_grasp

    X = topdown_grasp(obs.affordances["cup_handle"], obs.X_WE)
    X[:3, 3] += X[:3, 1] * 0.06  # 6 cm to the side of the handle
    X[2, 3] += 0.03
    for _ in range(30):
        obs, _ = env.step(X, 0.0)
    for _ in range(10):
        obs, _ = env.step(X, 1.0)
    assert env.held is None and obs.gripper > 0.95
    assert not env.subtask_success("T1")


def test_demos_succeed_on_other_variants():
    env = TeaWorld(layout="ood", cup=8, teapot=2)
    r = run_demo_episode(env, ("T1", "T2", "T3", "T4"), seed=5)
    assert r.success, r.outcomes
    assert r.measures["tea_in_cup_ml"] >= 100


def test_spoon_stands_in_the_bowl_until_grasped():
    """T6's start: the teaspoon stands still in the sugar until the gripper takes it;
    only lifting it out level enough loads the sugar."""
    env = TeaWorld(layout="ood")
    obs = env.reset(seed=5, tasks=("T6",))
    X_scoop0 = obs.tools["spoon_scoop"].copy()
    bowl = obs.affordances["bowl_center"][:3, 3]
    assert np.hypot(*(X_scoop0[:2, 3] - bowl[:2])) < 0.03  # scoop inside the bowl
    assert X_scoop0[2, 3] < bowl[2] - 0.01  # below the rim, in the sugar
    obs, _ = env.step(obs.X_WE, 0.0)  # the soft weld sags about 2 mm, 1 deg, at once
    X_scoop1 = obs.tools["spoon_scoop"].copy()
    np.testing.assert_allclose(X_scoop1, X_scoop0, atol=0.03)
    for _ in range(30):  # the arm holds still: the spoon must not slide or tip further
        obs, _ = env.step(obs.X_WE, 0.0)
    X = obs.tools["spoon_scoop"]
    assert np.linalg.norm(X[:3, 3] - X_scoop1[:3, 3]) < 1e-3
    turn = rotation_angle(X_scoop1[:3, :3], X[:3, :3])
    assert turn < np.radians(0.5)
    assert not env.sugar_loaded and env.held is None
    r = run_demo_episode(env, ("T6",), seed=5)
    assert r.success, r.outcomes
    assert env.held == "spoon" and env.sugar_loaded
    assert not env.data.eq_active[env.sugar_weld]  # the sugar let go of the spoon


def _turn_start(env, task: str, obj: str):
    """A start whose handle must turn more than 90 deg to reach its goal."""
    for seed in range(40):
        obs = env.reset(seed=seed, tasks=(task,))
        rel = _handle_from_robot(obs, obj) - TURNED_HANDLE[obj]
        if abs((rel + np.pi) % (2 * np.pi) - np.pi) > np.pi / 2:
            return seed, obs
    raise AssertionError("no start with the handle far from its goal")


def _handle_from_robot(obs, obj: str) -> float:
    import math

    c, h = obs.affordances[f"{obj}_base"][:2, 3], obs.affordances[f"{obj}_handle"][:2, 3]
    return math.atan2(h[1] - c[1], h[0] - c[0]) - math.atan2(c[1], c[0])


@pytest.mark.parametrize("task, obj", [("T1", "cup"), ("T3", "teapot")])
def test_rotate_and_grasp_turns_the_object_by_contact_then_grasps_it(task, obj):
    """From a handle facing away from the robot: the cup is pinched by its wall (T1) and
    the teapot's handle dragged by the open fingers (T3); nothing is attached until the
    handle has come round, then the handle is grasped."""
    import math

    from afford.sim.predicates import handle_turned

    env = TeaWorld(layout="ind")
    seed, _ = _turn_start(env, task, obj)
    assert not handle_turned(env.physics, obj)  # a grasp now would not count
    held_before_turned, closed_while_unturned, actors, last = set(), False, [], {}

    def watch(_name, _prev, _X, _g, obs):
        nonlocal closed_while_unturned
        last["obs"] = obs
        if not handle_turned(env.physics, obj):
            held_before_turned.add(env.held)
            closed_while_unturned |= obs.gripper > 0.5

    def make_actor(name, rng):
        actors.append(make_demonstrator(name, rng))
        return actors[-1]

    r = run_episode(env, (task,), seed, make_actor=make_actor, on_step=watch)
    obs, demo = last["obs"], actors[0]
    assert r.success and handle_turned(env.physics, obj)
    assert held_before_turned == {None}  # turned by contact, not welded
    assert closed_while_unturned == (task == "T1")  # the pinch closes; the drag stays open
    # within 25 deg of the turn's goal (set in the policy's frame, up to ~35 deg off
    # TURNED_HANDLE's robot bearing): the closing grasp can nudge the handle a little
    # after the turn stopped within 4 deg
    c, h = obs.affordances[f"{obj}_base"][:2, 3], obs.affordances[f"{obj}_handle"][:2, 3]
    off = math.atan2(h[1] - c[1], h[0] - c[0]) - demo.ctx["goal"]
    assert abs((off + np.pi) % (2 * np.pi) - np.pi) < math.radians(25)


@pytest.mark.parametrize("task, obj, layout", [("T1", "cup", "sector"), ("T3", "teapot", "ind")])
def test_rotate_and_grasp_is_judged_by_the_handle_turned_toward_the_gripper_as_it_began(task, obj, layout):
    """T1's and T3's predicates measure the turn from the handle toward the gripper as
    the sub-task began (where the demonstrations and the oriented frame turn it), not
    from the object toward the robot base: in ``sector`` the gripper starts 25-35 deg
    round the base from the cup's bearing, and the homed hand sees the teapot's handle,
    10.5 cm off its axis, from up to ~50 deg off the robot's bearing."""
    import math

    from afford.sim.predicates import handle_turned

    env = TeaWorld(layout=layout)
    for seed in range(20):  # a start where the two directions differ
        obs = env.reset(seed=seed, tasks=(task,))
        h, e = obs.affordances[f"{obj}_handle"][:2, 3], obs.X_WE[:2, 3]
        toward = math.atan2(e[1] - h[1], e[0] - h[0])
        c = obs.affordances[f"{obj}_base"][:2, 3]
        from_base = math.atan2(-c[1], -c[0])
        if abs((toward - from_base + np.pi) % (2 * np.pi) - np.pi) > math.radians(15):
            break
    else:
        raise AssertionError("every start has the gripper on the robot's bearing")
    assert env.physics.turn_toward[obj] == pytest.approx(toward)
    x, y, yaw0 = env.physics.layout_sample.poses[obj]
    d = h - c
    goal = toward + math.pi + TURNED_HANDLE[obj]  # TURNED_HANDLE is from the object's bearing
    for target, turned in ((goal, True), (goal + math.radians(60), False)):
        # the handle set pointing along ``target`` from the object's axis
        env.physics.place_object(obj, x, y, yaw0 + target - math.atan2(d[1], d[0]))
        env.physics.forward()
        assert handle_turned(env.physics, obj) == turned


def test_a_pinch_of_nearly_half_a_turn_keeps_the_wrist_in_range():
    """A turn of nearly half a circle that the wrist cannot make the short way round
    goes the long way (the wrist turns with the cup), takes the wall nearer the handle or
    stops a little early; only a few starts leave no grip whose planned sweep stays in
    joint 7's planning range. The fingers are always behind the handle as it turns."""
    from types import SimpleNamespace

    from afford.sim import demos
    from afford.sim.subtasks import t1_rotate_grasp_cup as t1

    X_WE = demos.homed_over(np.eye(4) + np.array([[0, 0, 0, 0.3], [0] * 4, [0] * 4, [0] * 4]), z=0.38)
    obs = SimpleNamespace(q=np.radians([0, -45, 0, -150, 0, 105, 45]), X_WE=X_WE, X_WB=np.eye(4))
    c, r_wall = np.array([0.5, 0.0]), 0.04  # the cup 20 cm beyond the homed hand
    long_way, in_range, cases = [], 0, 0
    for phi0 in np.radians(np.arange(-180, 180, 10)):
        for turn in np.radians(np.arange(-175, 180, 10)):  # every turn alike, as the layouts draw them
            delta, off, s = t1.pinch_grip(obs, c, r_wall, phi0, phi0 + turn, yaw_bias=0.6)
            assert off * delta < 0 and abs(off) in (t1.PINCH_FROM_HANDLE, t1.PINCH_NEAR_HANDLE)
            short_by = abs((delta - turn + np.pi) % (2 * np.pi) - np.pi)
            assert short_by <= t1.PINCH_SHORTFALL + 1e-9, (phi0, turn)
            assert short_by < 1e-9 or abs(turn) > np.pi / 2  # only half turns fall short
            long_way.append(abs(delta) > np.pi)
            assert not long_way[-1] or abs(turn) > np.pi - t1.PINCH_LONG_WAY
            q7 = t1.pinch_sweep(obs, c, r_wall, phi0, off, s, delta)
            in_range += max(map(abs, q7)) <= t1.PINCH_Q7_RANGE + 1e-9
            cases += 1
    assert any(long_way) and not all(long_way)
    assert in_range >= 0.95 * cases, f"{in_range}/{cases}"


def test_the_teapot_is_always_grasped_the_same_way_round():
    """T3's drag takes the handle's bar with whichever hand orientation keeps joint 7 in
    range; the grasp that follows is always the same one (the hand re-grasps where the
    drag needed the other), so T4 and T5, which see the spout's pose but not the hand's,
    start from one hand pose per spout pose."""
    import math

    from afford.sim import demos

    env = TeaWorld(layout="ind")
    sides, grips, actors = set(), [], []

    def make_actor(name, rng):
        actors.append(make_demonstrator(name, rng))
        return actors[-1]

    for seed in range(4):
        r = run_episode(env, ("T3",), seed, make_actor=make_actor)
        assert r.success
        last = env.observe()
        XE, XT = last.X_WE, last.tools["teapot_spout"]
        grips.append(math.degrees(demos.wrap(demos._yaw(XE) - demos._yaw(XT))))
        sides.add(actors[-1].ctx["regrasp"])
    assert sides == {True, False}  # both kinds of drag are in these four seeds
    assert max(map(abs, grips)) < 10, grips


@pytest.mark.parametrize("task", TASK_ORDER)
def test_demonstrations_stay_within_the_runners_gripper_changes(task):
    """The runner latches the binarised gripper command and lets through at most
    ``gripper_changes`` changes a sub-task; a demonstration making more could not be
    replayed by its own policy."""
    closed = []  # the gripper before the first command, then every binarised command

    def watch(_name, prev, _X, g, _obs):
        if not closed:
            closed.append(prev.gripper > 0.5)
        closed.append(g >= 0.5)

    r = run_episode(TeaWorld(layout="ind"), (task,), seed=1, on_step=watch)
    assert r.success
    changes = sum(a != b for a, b in pairwise(closed))
    assert changes <= SUBTASKS[task].gripper_changes


def test_sim_demo_json_reports_every_episode(capsys):
    import json

    from afford.cli.main import main

    assert main(["sim", "demo", "--task", "T3", "--layout", "ood", "--episodes", "2", "--seed", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["layout"] == "ood" and out["successes"] == 2
    assert [e["outcomes"] for e in out["per_episode"]] == [{"T3": "success"}] * 2


def test_a_cup_that_slips_as_the_pinch_closes_is_turned_the_further_for_it():
    """T1's slip demonstration (``SlipDemonstrator``): the cup turned about its axis as the
    fingers take the wall, and the turn follows the handle, not the hand's plan, so the
    handle ends the turn at its goal either way and the hand turns the farther by what
    the cup slipped back (and the less by what it slipped ahead)."""
    import math

    from afford.sim.demos import SlipDemonstrator, handle_bearing, wrap
    from afford.sim.subtasks import t1_rotate_grasp_cup as t1

    env = TeaWorld(layout="ind")
    hand_past_plan = {}
    for slip in (-30.0, 30.0):
        seen = {}

        def make_actor(name, rng, slip=slip, seen=seen):
            seen["demo"] = SlipDemonstrator(env, make_demonstrator(name, rng), "cup", t1.PINCH_PHASE,
                                            math.radians(slip))
            return seen["demo"]

        def watch(_name, prev, _X, _g, obs, seen=seen):
            d = seen["demo"]
            seen.setdefault("way", np.sign(d.ctx["goal"] - d.ctx["phi"]))  # the planned turn's sense
            if d.slipped and "jump" not in seen:  # the step the slip struck
                seen["jump"] = wrap(handle_bearing(obs, "cup_handle", "cup_base")
                                    - handle_bearing(prev, "cup_handle", "cup_base"))
            if d.i == t1.PINCH_PHASE + 1:  # turning: where the hand and the handle are
                seen["turn"] = (d.ctx["phi"] - d.ctx["goal"],
                                wrap(handle_bearing(obs, "cup_handle", "cup_base") - d.ctx["goal"]))

        r = run_episode(env, ("T1",), 0, make_actor=make_actor, on_step=watch)
        assert r.success, slip
        assert math.degrees(seen["jump"]) == pytest.approx(slip, abs=3)
        hand, handle = seen["turn"]
        assert abs(handle) < math.radians(5)  # the turn ended with the handle at its goal
        hand_past_plan[slip] = hand * seen["way"]
    # the hand's ends, along the turn, differ by about the two slips' 60 deg
    assert math.degrees(hand_past_plan[-30.0] - hand_past_plan[30.0]) == pytest.approx(60, abs=10)


def test_a_recording_slips_t1_only_when_asked_and_draws_the_slip_apart_from_the_plan():
    from afford.sim import Demonstrator, SlipDemonstrator, make_recording_demonstrator, slip_degrees

    assert SUBTASKS["T1"].slip_at == ("cup", 4)
    assert slip_degrees("T1") == 0.0 and slip_degrees("T1", 30) == 30.0 and slip_degrees("T2", 0) == 0.0
    with pytest.raises(ValueError, match="T2 has no slip demonstration; these have: \\['T1'\\]"):
        slip_degrees("T2", 10)
    with pytest.raises(ValueError, match="--slip must be a number of degrees >= 0"):
        slip_degrees("T1", -1)
    env = TeaWorld(layout="ind")
    assert type(make_recording_demonstrator(env, "T1", np.random.default_rng(3))) is Demonstrator  # by default
    slips = [make_recording_demonstrator(env, "T1", np.random.default_rng(s), slip=30).slip for s in range(20)]
    assert all(abs(s) <= np.radians(30) for s in slips) and np.std(slips) > np.radians(10)
    plain = make_recording_demonstrator(env, "T1", np.random.default_rng(3))
    slipping = make_recording_demonstrator(env, "T1", np.random.default_rng(3), slip=30)
    assert isinstance(slipping, SlipDemonstrator)
    # the slip is drawn apart from the plan: the same seed plans the same demonstration
    assert plain.rng.uniform() == slipping.rng.uniform()
